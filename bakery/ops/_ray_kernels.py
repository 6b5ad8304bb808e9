"""numba kernels of the mesh-to-mesh bakes (:mod:`bakery.ops.transfer`), cached on disk.

Each kernel handles one block of rays or sample points and writes only that block's slice
of its outputs; :func:`bakery.ops.parallel.run_blocks` runs the blocks on the cores. A ray
depends only on its sample's index, never on the block it falls in, so results are the
same at any block size and thread count.

The kernels call Embree themselves (:mod:`bakery.ops.raycast` gives the scene and the
addresses of ``rtcIntersect8`` / ``rtcOccluded8``), eight rays to a packet: a packet holds
consecutive rays of a block (projection rays of neighbouring texels) or eight of one
sample's hemisphere rays (one origin), so its rays travel together. A packet is Embree's
``RTCRayHit8`` / ``RTCRay8`` (structure of arrays, float32 slots; see :data:`_RAYHIT8`)
in a 32-byte aligned buffer of the kernel's own, with its ``valid`` mask after it.

The arithmetic is float32 in the order of the module docstring of
:mod:`bakery.ops.transfer` (hash shift, Hammersley point, cosine mapping, Duff et al.'s
frame); ray origins go into Embree's frame in float64 and are stored as float32.
"""

from __future__ import annotations

import math

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

_F0 = np.float32(0.0)
_F1 = np.float32(1.0)
_TWO_PI = np.float32(2.0 * np.pi)
_INVALID = np.uint32(0xFFFFFFFF)
#: Float32 slots of an ``RTCRayHit8`` (Embree 4): the ray's org x/y/z, tnear, dir x/y/z,
#: time, tfar, mask, id, flags (8 each), then the hit's Ng x/y/z, u, v, primID, geomID,
#: instID and instPrimID.
_ORG, _TNEAR, _DIR, _TIME, _TFAR, _MASK, _ID, _FLAGS = 0, 24, 32, 56, 64, 72, 80, 88
_U, _V, _PRIM, _GEOM, _INST, _INST_PRIM = 120, 128, 136, 144, 152, 160
_RAYHIT8 = 168


@intrinsic
def _call_packet(typingctx, function, valid, scene, packet):
    """``function(valid, scene, packet, NULL)`` for a C function at the address
    ``function`` (Embree's ``rtcIntersect8`` or ``rtcOccluded8``; all addresses as ints)."""
    sig = types.void(types.intp, types.intp, types.intp, types.intp)

    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [pointer] * 4)
        fn = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(fn, [builder.inttoptr(a, pointer) for a in args[1:]]
                     + [ir.Constant(pointer, None)])
        return context.get_dummy_value()

    return sig, codegen


@njit(cache=True, nogil=True, inline="always")
def _packet():
    """A zeroed ``RTCRayHit8`` and its ``valid`` mask, 32-byte aligned: (float32 slots,
    the same as uint32, the mask)."""
    buf = np.zeros(_RAYHIT8 + 8 + 8, np.float32)
    base = ((32 - (buf.ctypes.data & 31)) & 31) // 4
    ray = buf[base:base + _RAYHIT8]
    valid = buf[base + _RAYHIT8:base + _RAYHIT8 + 8].view(np.int32)
    return ray, ray.view(np.uint32), valid


@njit(cache=True, nogil=True, inline="always")
def _set_ray(ray, bits, j, ox, oy, oz, dx, dy, dz, tfar):
    ray[_ORG + j] = ox
    ray[_ORG + 8 + j] = oy
    ray[_ORG + 16 + j] = oz
    ray[_TNEAR + j] = _F0
    ray[_DIR + j] = dx
    ray[_DIR + 8 + j] = dy
    ray[_DIR + 16 + j] = dz
    ray[_TIME + j] = _F0
    ray[_TFAR + j] = tfar
    bits[_MASK + j] = _INVALID
    bits[_ID + j] = 0
    bits[_FLAGS + j] = 0
    bits[_PRIM + j] = _INVALID
    bits[_GEOM + j] = _INVALID
    bits[_INST + j] = _INVALID
    bits[_INST_PRIM + j] = _INVALID


@njit(cache=True, nogil=True, inline="always")
def _hash_uniform(index, salt):
    """splitmix64 of ``index + salt``: a uniform float32 in [0, 1)."""
    z = np.uint64(index) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(salt)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return np.float32(np.float64(z >> np.uint64(11)) * (1.0 / 9007199254740992.0))


@njit(cache=True, nogil=True)
def intersect_rays(intersect8, scene, origins, dirs, tfar, centre, scale, t, tri, u, v):
    """The nearest hit of each ray (``origins`` in mesh units, ``dirs``, ``tfar`` ``(N,)``
    float32), eight to a packet: writes ``t`` (mesh units, ``inf`` on a miss), ``tri``
    (-1 on a miss), ``u``, ``v`` (0 on a miss). ``centre`` ``(3,)`` float64 and ``scale``
    are Embree's frame, ``scene`` and ``intersect8`` addresses."""
    n = origins.shape[0]
    ray, bits, valid = _packet()
    s32 = np.float32(scale)
    for s in range(0, n, 8):
        m = min(8, n - s)
        for j in range(8):
            if j < m:
                i = s + j
                valid[j] = -1
                _set_ray(ray, bits, j,
                         np.float32((np.float64(origins[i, 0]) - centre[0]) / scale),
                         np.float32((np.float64(origins[i, 1]) - centre[1]) / scale),
                         np.float32((np.float64(origins[i, 2]) - centre[2]) / scale),
                         dirs[i, 0], dirs[i, 1], dirs[i, 2], tfar[i] / s32)
            else:
                valid[j] = 0
        _call_packet(intersect8, valid.ctypes.data, scene, ray.ctypes.data)
        for j in range(m):
            i = s + j
            if bits[_GEOM + j] != _INVALID:
                t[i] = ray[_TFAR + j] * s32
                tri[i] = np.int32(bits[_PRIM + j])
                u[i] = ray[_U + j]
                v[i] = ray[_V + j]
            else:
                t[i] = np.inf
                tri[i] = -1
                u[i] = _F0
                v[i] = _F0


@njit(cache=True, nogil=True)
def hemisphere(function, scene, occlusion, points, geo, normals, index, pattern, salt1,
               salt2, offset, centre, scale, reach, distance, min_length, above_out,
               free_out, bent, mean):
    """Cosine-weighted rays about ``normals[i]`` for the ``c`` points of a block, cast and
    summed.

    ``points``, ``geo`` (geometric normals the origins move along ``offset``, mesh units),
    ``normals`` ``(c, 3)`` float32; ``index`` ``(c,)`` the samples' indices (they seed the
    hash shift); ``pattern`` ``(k, 2)`` float32 Hammersley points; ``centre``, ``scale``
    Embree's frame; ``reach`` the rays' ``tfar`` in that frame (float32). A direction that
    does not leave the surface (``dir . geo <= 0``) is not cast.

    ``occlusion`` (``function`` is ``rtcOccluded8``): writes ``above_out`` (rays cast),
    ``free_out`` (of them, those that met nothing) and ``bent`` (the unit mean of the free
    directions, summed in float64; ``normals[i]`` where none is free, (0, 0, 1) where their
    sum is not longer than ``min_length``). Otherwise (``rtcIntersect8``): ``mean`` the
    mean distance in mesh units over the ``k`` rays (``t scale`` for a ray that met the
    mesh before ``reach``, ``distance`` for one that did not, 0 for one not cast), summed
    in float64."""
    c = points.shape[0]
    k = pattern.shape[0]
    off = np.float32(offset)
    s32 = np.float32(scale)
    ray, bits, valid = _packet()
    px = np.empty(8, np.float32)
    py = np.empty(8, np.float32)
    pz = np.empty(8, np.float32)
    for i in range(c):
        nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
        gx, gy, gz = geo[i, 0], geo[i, 1], geo[i, 2]
        ox = np.float32((np.float64(points[i, 0] + gx * off) - centre[0]) / scale)
        oy = np.float32((np.float64(points[i, 1] + gy * off) - centre[1]) / scale)
        oz = np.float32((np.float64(points[i, 2] + gz * off) - centre[2]) / scale)
        # the frame about n (Duff et al. 2017)
        sign = _F1 if nz >= _F0 else -_F1
        a = -_F1 / (sign + nz)
        b = nx * ny * a
        tx, ty, tz = _F1 + sign * (nx * nx) * a, sign * b, -sign * nx
        bx, by, bz = b, sign + (ny * ny) * a, -ny
        shift1 = _hash_uniform(index[i], salt1)
        shift2 = _hash_uniform(index[i], salt2)
        above = 0
        free = 0
        sx = 0.0
        sy = 0.0
        sz = 0.0
        total = 0.0
        for j0 in range(0, k, 8):
            cast = 0
            for jj in range(8):
                valid[jj] = 0
                j = j0 + jj
                if j >= k:
                    continue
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
                if dx * gx + dy * gy + dz * gz <= _F0:
                    continue
                valid[jj] = -1
                px[jj], py[jj], pz[jj] = dx, dy, dz
                _set_ray(ray, bits, jj, ox, oy, oz, dx, dy, dz, reach)
                cast += 1
            if cast == 0:
                continue
            _call_packet(function, valid.ctypes.data, scene, ray.ctypes.data)
            above += cast
            for jj in range(8):
                if valid[jj] == 0:
                    continue
                if occlusion:
                    if ray[_TFAR + jj] >= _F0:       # Embree sets -inf where it met the mesh
                        free += 1
                        sx += px[jj]
                        sy += py[jj]
                        sz += pz[jj]
                elif ray[_TFAR + jj] < reach:
                    total += np.float32(ray[_TFAR + jj] * s32)
                else:
                    total += distance
        if not occlusion:
            mean[i] = total / k
            continue
        above_out[i] = above
        free_out[i] = free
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


@njit(cache=True, nogil=True)
def interpolate_hits(tri, u, v, faces, values, out):
    """Per-vertex ``values`` ``(V, D)`` float32 at the hits: ``out[i] = (1 - u - v) values_a
    + u values_b + v values_c`` of triangle ``tri[i]``, summed in that order in float32
    (0 where ``tri[i]`` is -1, a miss)."""
    n = tri.shape[0]
    d = values.shape[1]
    for i in range(n):
        f = tri[i]
        if f < 0:
            for k in range(d):
                out[i, k] = _F0
            continue
        w0 = (_F1 - u[i]) - v[i]
        w1 = u[i]
        w2 = v[i]
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for k in range(d):
            out[i, k] = w0 * values[a, k] + w1 * values[b, k] + w2 * values[c, k]


def warm_up() -> None:
    """Compile (or load from numba's cache) every kernel of this module for the types the
    bakes call them with. The kernels that call Embree are compiled without being run (no
    Embree scene, no Embree threads in this process)."""
    from numba import typeof

    p = np.zeros((1, 3), np.float32)
    n = np.array([[0.0, 0.0, 1.0]], np.float32)
    f1 = np.ones(1, np.float32)
    tri = np.zeros(1, np.int32)
    faces = np.zeros((1, 3), np.int32)
    pattern = np.full((1, 2), 0.5, np.float32)
    counts = np.zeros(1, np.int32)
    address = 1 << 40       # a Python int, as the scene's addresses are
    for args, kernel in [
            ((address, address, True, p, n, n, np.zeros(1, np.int64), pattern, 1, 2, 1e-5,
              np.zeros(3), 1.0, np.float32(1.0), np.float32(1.0), 1e-20, counts, counts, p,
              f1), hemisphere),
            ((address, address, p, n, f1, np.zeros(3), 1.0, f1, tri, f1, f1),
             intersect_rays)]:
        kernel.compile(tuple(typeof(a) for a in args))
    accept_hits(f1, tri, f1, f1, np.zeros(1, np.int64), np.zeros(1, np.float32), n, faces, n,
                True, np.float32(1.0), np.zeros(1, np.float32), np.zeros(1, np.int32),
                np.zeros(1, np.float32), np.zeros(1, np.float32), np.zeros(1, np.bool_))
    hit_points(tri, f1, f1, p, faces, p, n, np.zeros((1, 3), np.float32),
               np.zeros(1, np.float32))
    interpolate_hits(tri, f1, f1, faces, p, np.zeros((1, 3), np.float32))
