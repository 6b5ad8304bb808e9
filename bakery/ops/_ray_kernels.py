"""numba kernels of the mesh-to-mesh bakes (:mod:`bakery.ops.transfer`), cached on disk.

Each kernel handles one block of sample points and writes only that block's slice of its
outputs; :func:`bakery.ops.parallel.run_blocks` runs the blocks on the cores. A ray depends
only on its sample's index, never on the block it falls in, so results are the same at any
block size and thread count.

The arithmetic is float32 in the order of the module docstring of
:mod:`bakery.ops.transfer` (hash shift, Hammersley point, cosine mapping, Duff et al.'s
frame); ray origins go into Embree's frame (:mod:`bakery.ops.raycast`) in float64 and are
stored as float32.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_F0 = np.float32(0.0)
_F1 = np.float32(1.0)
_TWO_PI = np.float32(2.0 * np.pi)


@njit(cache=True, nogil=True, inline="always")
def _hash_uniform(index, salt):
    """splitmix64 of ``index + salt``: a uniform float32 in [0, 1) (as
    :func:`bakery.ops.transfer.hash_uniform`)."""
    z = np.uint64(index) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(salt)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return np.float32(np.float64(z >> np.uint64(11)) * (1.0 / 9007199254740992.0))


@njit(cache=True, nogil=True)
def hemisphere_rays(points, geo, normals, index, pattern, salt1, salt2, offset, centre,
                    scale, origins, dirs, below):
    """Cosine-weighted rays about ``normals[i]`` for the ``c`` points of a block.

    ``points``, ``geo`` (geometric normals the origins move along), ``normals`` ``(c, 3)``
    float32; ``index`` ``(c,)`` the samples' indices (they seed the hash shift);
    ``pattern`` ``(k, 2)`` float32 Hammersley points; ``offset`` in mesh units;
    ``centre`` ``(3,)`` float64 and ``scale`` Embree's frame. Writes ``origins``,
    ``dirs`` ``(c k, 3)`` float32 (ray ``i k + j``; origins in Embree's frame, directions
    unit) and ``below`` ``(c, k)`` (the direction does not leave the surface:
    ``dir . geo <= 0``)."""
    c = points.shape[0]
    k = pattern.shape[0]
    off = np.float32(offset)
    for i in range(c):
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        gx, gy, gz = geo[i, 0], geo[i, 1], geo[i, 2]
        # the origin: moved along the geometric normal (float32), then into Embree's frame
        ox = np.float32((np.float64(points[i, 0] + gx * off) - centre[0]) / scale)
        oy = np.float32((np.float64(points[i, 1] + gy * off) - centre[1]) / scale)
        oz = np.float32((np.float64(points[i, 2] + gz * off) - centre[2]) / scale)
        # the frame about n (Duff et al. 2017)
        s = _F1 if nz >= _F0 else -_F1
        a = -_F1 / (s + nz)
        b = nx * ny * a
        tx, ty, tz = _F1 + s * (nx * nx) * a, s * b, -s * nx
        bx, by, bz = b, s + (ny * ny) * a, -ny
        shift1 = _hash_uniform(index[i], salt1)
        shift2 = _hash_uniform(index[i], salt2)
        for j in range(k):
            u1 = (pattern[j, 0] + shift1) % _F1
            u2 = (pattern[j, 1] + shift2) % _F1
            r = np.float32(math.sqrt(u1))
            phi = _TWO_PI * u2
            x = r * np.float32(math.cos(phi))
            y = r * np.float32(math.sin(phi))
            z = np.float32(math.sqrt(max(_F0, _F1 - u1)))
            dx = x * tx + y * bx + z * nx
            dy = x * ty + y * by + z * ny
            dz = x * tz + y * bz + z * nz
            q = i * k + j
            origins[q, 0] = ox
            origins[q, 1] = oy
            origins[q, 2] = oz
            dirs[q, 0] = dx
            dirs[q, 1] = dy
            dirs[q, 2] = dz
            below[i, j] = dx * gx + dy * gy + dz * gz <= _F0


@njit(cache=True, nogil=True)
def shade_occlusion(occluded, below, dirs, normals, min_length, open_, bent):
    """AO and bent normals of a block from its occlusion rays (:func:`hemisphere_rays`):
    ``occluded`` ``(c k,)`` Embree's answer (0: met the mesh, -1: open). Writes ``open_``
    ``(c,)`` (the open fraction) and ``bent`` ``(c, 3)`` (the unit mean of the open
    directions, summed in float64; ``normals[i]`` where none is open; (0, 0, 1) where
    their sum is not longer than ``min_length``)."""
    c, k = below.shape
    for i in range(c):
        free = 0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        for j in range(k):
            q = i * k + j
            if occluded[q] < 0 and not below[i, j]:
                free += 1
                sx += dirs[q, 0]
                sy += dirs[q, 1]
                sz += dirs[q, 2]
        open_[i] = free / k
        if free == 0:
            bent[i, 0] = normals[i, 0]
            bent[i, 1] = normals[i, 1]
            bent[i, 2] = normals[i, 2]
            continue
        length = math.sqrt(sx * sx + sy * sy + sz * sz)
        if length > min_length and length < math.inf:
            bent[i, 0] = sx / length
            bent[i, 1] = sy / length
            bent[i, 2] = sz / length
        else:
            bent[i, 0] = 0.0
            bent[i, 1] = 0.0
            bent[i, 2] = 1.0


@njit(cache=True, nogil=True)
def shade_distance(t, below, reach, scale, distance, mean):
    """Thickness of a block from its distance rays (:func:`hemisphere_rays`): ``t``
    ``(c k,)`` Embree's distances in its frame (``reach`` where a ray met nothing; all
    three float32, as ``scale`` and ``distance``). Writes ``mean`` ``(c,)``: the mean
    distance in mesh units (``t scale``, ``distance`` for a ray that met nothing, 0 for
    one below the surface), summed in float64."""
    c, k = below.shape
    for i in range(c):
        total = 0.0
        for j in range(k):
            q = i * k + j
            if below[i, j]:
                continue
            if t[q] < reach:
                total += np.float32(t[q] * scale)
            else:
                total += distance
        mean[i] = total / k


@njit(cache=True, nogil=True)
def count_near(occluded, below):
    """Rays of :func:`hemisphere_rays` above the surface, and those of them met (``occluded``
    0) within their ``tfar``: (above, met)."""
    c, k = below.shape
    above = 0
    met = 0
    for i in range(c):
        for j in range(k):
            if not below[i, j]:
                above += 1
                if occluded[i * k + j] >= 0:
                    met += 1
    return above, met


@njit(cache=True, nogil=True)
def accept_hits(t, tri, u, v, todo, start, high_normals, faces, normals, facing_only, scale,
                out_t, out_tri, out_u, out_v, again):
    """One pass of the projection rays ``todo`` (:func:`bakery.ops.transfer.project`):
    Embree's ``t`` (mesh units), ``tri`` (-1: a miss), ``u``, ``v`` per ray of the pass.

    A hit is taken unless ``facing_only`` and the high normal interpolated at it (float32,
    ``(1 - u - v) n_a + u n_b + v n_c``) points away from ``normals[todo[q]]`` (the low
    normal, whichever way the ray goes); a taken hit writes ``out_*[todo[q]]`` (``t``
    counted from the ray's first origin), a passed one sets ``again[q]`` and moves
    ``start[todo[q]]`` just past it (a nudge of 1e-5 of the distance plus ``scale``, the
    scene's size, so that it cannot stall). Returns the hits passed."""
    m = todo.shape[0]
    passed = 0
    nudge = np.float32(1e-5)
    for q in range(m):
        again[q] = False
        f = tri[q]
        if f < 0:
            continue
        i = todo[q]
        ok = True
        if facing_only:
            w0 = (_F1 - u[q]) - v[q]
            w1 = u[q]
            w2 = v[q]
            a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
            hx = w0 * high_normals[a, 0] + w1 * high_normals[b, 0] + w2 * high_normals[c, 0]
            hy = w0 * high_normals[a, 1] + w1 * high_normals[b, 1] + w2 * high_normals[c, 1]
            hz = w0 * high_normals[a, 2] + w1 * high_normals[b, 2] + w2 * high_normals[c, 2]
            ok = hx * normals[i, 0] + hy * normals[i, 1] + hz * normals[i, 2] > _F0
        if ok:
            out_t[i] = t[q] + start[i]
            out_tri[i] = f
            out_u[i] = u[q]
            out_v[i] = v[q]
        else:
            again[q] = True
            passed += 1
            start[i] += t[q] + nudge * (t[q] + scale)
    return passed


@njit(cache=True, nogil=True)
def hit_points(tri, u, v, positions, faces, points, normals, out_pos, out_dist):
    """Where the projection rays met the high mesh: ``out_pos`` the hit point (float32,
    ``(1 - u - v) p_a + u p_b + v p_c``; 0 on a miss) and ``out_dist`` its signed distance
    ``(hit - point) . normal`` from the low sample (0 on a miss)."""
    n = tri.shape[0]
    for i in range(n):
        f = tri[i]
        if f < 0:
            out_pos[i, 0] = 0.0
            out_pos[i, 1] = 0.0
            out_pos[i, 2] = 0.0
            out_dist[i] = 0.0
            continue
        w0 = (_F1 - u[i]) - v[i]
        w1 = u[i]
        w2 = v[i]
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        px = w0 * positions[a, 0] + w1 * positions[b, 0] + w2 * positions[c, 0]
        py = w0 * positions[a, 1] + w1 * positions[b, 1] + w2 * positions[c, 1]
        pz = w0 * positions[a, 2] + w1 * positions[b, 2] + w2 * positions[c, 2]
        out_pos[i, 0] = px
        out_pos[i, 1] = py
        out_pos[i, 2] = pz
        out_dist[i] = ((px - points[i, 0]) * normals[i, 0] + (py - points[i, 1]) * normals[i, 1]
                       + (pz - points[i, 2]) * normals[i, 2])


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel of this module."""
    p = np.zeros((1, 3), np.float32)
    n = np.array([[0.0, 0.0, 1.0]], np.float32)
    pattern = np.full((1, 2), 0.5, np.float32)
    o = np.zeros((1, 3), np.float32)
    d = np.zeros((1, 3), np.float32)
    below = np.zeros((1, 1), np.bool_)
    hemisphere_rays(p, n, n, np.zeros(1, np.int64), pattern, 1, 2, 1e-5,
                    np.zeros(3), 1.0, o, d, below)
    hits = np.full(1, -1, np.int32)
    shade_occlusion(hits, below, d, n, 1e-20, np.zeros(1, np.float32),
                    np.zeros((1, 3), np.float32))
    one = np.float32(1.0)
    shade_distance(np.ones(1, np.float32), below, one, one, one, np.zeros(1, np.float32))
    count_near(hits, below)
    f1 = np.ones(1, np.float32)
    faces = np.zeros((1, 3), np.int32)
    todo = np.zeros(1, np.int64)
    tri = np.zeros(1, np.int32)
    accept_hits(f1, tri, f1, f1, todo, np.zeros(1, np.float32), n, faces, n, True,
                np.float32(1.0), np.zeros(1, np.float32), np.zeros(1, np.int32),
                np.zeros(1, np.float32), np.zeros(1, np.float32), np.zeros(1, np.bool_))
    hit_points(tri, f1, f1, p, faces, p, n, np.zeros((1, 3), np.float32),
               np.zeros(1, np.float32))
