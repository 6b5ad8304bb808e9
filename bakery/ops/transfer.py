"""Mesh-to-mesh bakes: rays from a low mesh's surface onto a high mesh, and rays from the
hits for ambient occlusion, bent normals and thickness. Pure functions on arrays; the rays
go through :class:`bakery.ops.raycast.RayScene`.

Conventions (docs/high-to-low.md, docs/commands/transfer.md):

* **Projection without a cage.** At a low surface point ``p`` with unit normal ``n`` two
  rays look for the high surface: one outwards along ``+n`` up to ``front``, one inwards
  along ``-n`` up to ``rear`` (each started ``offset`` behind ``p``, so that a high surface
  lying on the low one is found). The nearer hit wins; its signed distance along ``n`` is
  the height (positive outwards).
* **With a cage** (a mesh of the low mesh's topology, or the low mesh pushed out along its
  normals by a distance): one ray from the cage point ``c`` towards ``p`` and on past it
  by ``rear``; its first hit wins (as Blender's and Substance's cages do).
* **Back faces.** With ``ignore_backfaces`` a hit on a high face whose normal points away
  from the low normal is passed through (the ray goes on behind it).
* **Ambient occlusion** at a hit: ``rays`` cosine-weighted directions about the high
  surface's normal, each occluded when it meets the high mesh within ``distance``; the
  value is the unoccluded fraction (1 = open), an unbiased estimate of the cosine-weighted
  visibility with standard error ``sqrt(V (1 - V) / rays)``. The **bent normal** is the
  normalised mean of the unoccluded directions (the surface normal where none is open).
* **Thickness** at a hit: ``rays`` cosine-weighted directions about the inward normal,
  each measuring the distance to the high mesh (``distance`` where it meets nothing); the
  value is the mean distance. A slab of thickness ``d`` gives ``2 d - d^2 / distance``.
* **Curvature** per high vertex from its normals: the mean over its edges of
  ``(n_i - n_j) . (p_i - p_j) / |p_i - p_j|^2`` (the normal curvature along each edge;
  their mean estimates the mean curvature; a sphere of radius R gives 1/R, convex
  positive), interpolated at the hits.

Directions are a stratified set (a Hammersley pattern) shifted per texel by a hash of the
texel's index (Cranley-Patterson rotation): deterministic, independent of chunking.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bakery.ops.raycast import Hits, RayScene
from bakery.ops.vectors import unit_vectors

#: How many back faces a projection ray may pass through.
MAX_PASSES = 8
#: Points whose hemisphere rays are cast again to count hits at their start.
SELF_HIT_SAMPLE = 4096
#: The shortest normal (float32, any units) the transfer bakes still give a direction:
#: ``min_length`` of :func:`bakery.ops.vectors.unit_vectors`.
RAY_MIN_LENGTH = 1e-20


def face_normals(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit geometric normals of the triangles (by winding), float32; (0, 0, 1) if degenerate
    (doubled area below :data:`bakery.ops.meshgeom.TOL` of the diagonal squared: a rule
    relative to the mesh's size, so a mesh of size 1e-12 has the normals of one of size 1)."""
    from bakery.ops.meshgeom import face_normals_and_areas

    normals, _ = face_normals_and_areas(np.asarray(positions, np.float64), faces)
    return unit_vectors(normals.astype(np.float32), min_length=RAY_MIN_LENGTH)


# ----------------------------------------------------------------------------- projection

@dataclass
class Projection:
    """Where the rays from the low surface met the high mesh, per texel sample.

    ``hits`` (triangle, barycentrics), ``position`` of the hit ``(N, 3)``, ``distance`` the
    signed distance along the low normal (0 on a miss), ``passed`` back faces passed through.
    """

    hits: Hits
    position: np.ndarray
    distance: np.ndarray
    passed: int


def _first_accepted(scene: RayScene, origins, dirs, tfar, accept) -> tuple[Hits, int]:
    """The first hit of each ray that ``accept(hits, index)`` takes, passing through the
    others (up to :data:`MAX_PASSES`); ``t`` measured from the original origins."""
    n = len(origins)
    out = Hits(np.full(n, np.inf, np.float32), np.full(n, -1, np.int32),
               np.zeros(n, np.float32), np.zeros(n, np.float32))
    todo = np.arange(n)
    start = np.zeros(n, np.float32)
    tfar = np.broadcast_to(np.asarray(tfar, np.float32), (n,)).copy()
    passed = 0
    for _ in range(MAX_PASSES):
        if not len(todo):
            break
        o = origins[todo] + dirs[todo] * start[todo, None]
        h = scene.intersect(o, dirs[todo], np.maximum(tfar[todo] - start[todo], 0.0))
        got = h.hit
        ok = np.zeros(len(todo), bool)
        ok[got] = accept(h, todo, got)
        take = todo[ok]
        out.t[take] = h.t[ok] + start[take]
        out.triangle[take] = h.triangle[ok]
        out.u[take] = h.u[ok]
        out.v[take] = h.v[ok]
        again = got & ~ok
        passed += int(again.sum())
        nxt = todo[again]
        # step just past the rejected hit: a nudge relative to the distance and to the
        # scene's size (float32 positions are good to some 1e-7 of it), so it cannot stall
        start[nxt] += h.t[again] + np.float32(1e-5) * (h.t[again] + np.float32(scene.scale))
        todo = nxt
    return out, passed


def project(scene: RayScene, high_normals: np.ndarray, points: np.ndarray,
            normals: np.ndarray, *, front: float, rear: float, offset: float,
            cage: np.ndarray | None = None, ignore_backfaces: bool = True) -> Projection:
    """Rays from the low samples ``points`` (unit ``normals``) onto the high mesh of
    ``scene`` (``high_normals``: its unit vertex normals); see the module docstring.
    Distances (``front``, ``rear``, ``offset``) are in mesh units; ``offset`` is a small
    fraction of the meshes' size, not zero."""
    points = np.asarray(points, np.float32)
    normals = np.asarray(normals, np.float32)
    hn = np.asarray(high_normals, np.float32)
    faces = scene.faces

    def facing():
        def accept(h: Hits, index: np.ndarray, got: np.ndarray) -> np.ndarray:
            if not ignore_backfaces:
                return np.ones(int(got.sum()), bool)
            tri = h.triangle[got]
            w = h.weights()[got]
            nh = (w[:, 0:1] * hn[faces[tri, 0]] + w[:, 1:2] * hn[faces[tri, 1]]
                  + w[:, 2:3] * hn[faces[tri, 2]])
            return np.einsum("ij,ij->i", nh, normals[index[got]]) > 0.0
        return accept

    passed = 0
    if cage is None:
        o = points - normals * offset
        fwd, p1 = _first_accepted(scene, o, normals, front + offset, facing())
        o = points + normals * offset
        back, p2 = _first_accepted(scene, o, -normals, rear + offset, facing())
        passed = p1 + p2
        tf = np.where(fwd.hit, fwd.t - offset, np.inf)
        tb = np.where(back.hit, back.t - offset, np.inf)
        use_back = np.abs(tb) < np.abs(tf)
        hits = Hits(np.where(use_back, -tb, tf).astype(np.float32),
                    np.where(use_back, back.triangle, fwd.triangle),
                    np.where(use_back, back.u, fwd.u), np.where(use_back, back.v, fwd.v))
    else:
        cage = np.asarray(cage, np.float32)
        d = points - cage
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        flat = ~(length > offset)          # cage point on the surface: cast along -n
        dirs = np.where(flat[:, None], -normals,
                        d / np.where(flat, 1.0, length)[:, None])
        origins = np.where(flat[:, None], points + normals * offset, cage)
        reach = np.where(flat, offset, length) + rear
        hits, passed = _first_accepted(scene, origins, dirs.astype(np.float32), reach,
                                       facing())
    pos = scene.interpolate(hits, scene.positions)
    dist = np.einsum("ij,ij->i", pos - points, normals).astype(np.float32)
    dist[~hits.hit] = 0.0
    return Projection(hits, pos, dist, passed)


# ----------------------------------------------------------------------------- hemispheres

def _hash_uniform(index: np.ndarray, salt: int) -> np.ndarray:
    """A deterministic uniform number in [0, 1) per integer ``index`` (splitmix64)."""
    with np.errstate(over="ignore"):
        z = index.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(salt)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return ((z >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))).astype(np.float32)


def hammersley(k: int) -> np.ndarray:
    """``(k, 2)`` stratified points in the unit square: ((i + 0.5) / k, radical inverse)."""
    i = np.arange(k, dtype=np.uint32)
    bits = i.copy()
    bits = ((bits << 16) | (bits >> 16)) & 0xFFFFFFFF
    bits = ((bits & 0x55555555) << 1) | ((bits & 0xAAAAAAAA) >> 1)
    bits = ((bits & 0x33333333) << 2) | ((bits & 0xCCCCCCCC) >> 2)
    bits = ((bits & 0x0F0F0F0F) << 4) | ((bits & 0xF0F0F0F0) >> 4)
    bits = ((bits & 0x00FF00FF) << 8) | ((bits & 0xFF00FF00) >> 8)
    return np.stack([(i + 0.5) / k, bits.astype(np.float64) / 2.0**32], 1)


def basis(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors completing each unit ``n`` to a right-handed orthonormal frame
    (Duff et al. 2017, branch-free)."""
    s = np.where(n[:, 2] >= 0, 1.0, -1.0).astype(np.float32)
    a = -1.0 / (s + n[:, 2])
    b = n[:, 0] * n[:, 1] * a
    t = np.stack([1.0 + s * n[:, 0] ** 2 * a, s * b, -s * n[:, 0]], 1)
    bb = np.stack([b, s + n[:, 1] ** 2 * a, -n[:, 1]], 1)
    return t.astype(np.float32), bb.astype(np.float32)


def cosine_directions(normals: np.ndarray, index: np.ndarray, k: int, seed: int) -> np.ndarray:
    """``(N, k, 3)`` cosine-weighted unit directions about each unit normal: the Hammersley
    pattern shifted per sample by a hash of ``index`` (deterministic)."""
    pattern = hammersley(k).astype(np.float32)
    shift1 = _hash_uniform(index, 2 * seed + 1)[:, None]
    shift2 = _hash_uniform(index, 2 * seed + 2)[:, None]
    u1 = (pattern[None, :, 0] + shift1) % 1.0
    u2 = (pattern[None, :, 1] + shift2) % 1.0
    r = np.sqrt(u1)
    phi = np.float32(2.0 * np.pi) * u2
    x, y, z = r * np.cos(phi), r * np.sin(phi), np.sqrt(np.maximum(0.0, 1.0 - u1))
    t, b = basis(normals)
    return (x[..., None] * t[:, None, :] + y[..., None] * b[:, None, :]
            + z[..., None] * normals[:, None, :]).astype(np.float32)


@dataclass
class Hemisphere:
    """Per sample point: ``open`` fraction (AO) and ``bent`` (unit, or the normal where nothing
    is open) for occlusion rays, or ``mean_distance`` (thickness) for distance rays; and the
    fraction of rays that hit at their start (within twice the offset), measured on the same
    rays of an even subset of :data:`SELF_HIT_SAMPLE` points."""

    open: np.ndarray
    bent: np.ndarray
    mean_distance: np.ndarray
    self_hit_fraction: float
    rays: int


def hemisphere(scene: RayScene, points: np.ndarray, normals: np.ndarray,
               surface_normals: np.ndarray, index: np.ndarray, *, rays: int, distance: float,
               offset: float, seed: int = 0, measure: str = "occlusion",
               on_rays=None) -> Hemisphere:
    """Cosine-weighted rays about ``normals`` from ``points`` (moved ``offset`` along the
    geometric ``surface_normals``, which face the same side), each going at most
    ``distance``: ``measure`` ``occlusion`` (AO, bent normals: Embree's occlusion query) or
    ``distance`` (thickness). Directions below the surface count as met at distance 0.
    Batches of texels run on :data:`bakery.ops.raycast.THREADS` threads, in texel order
    (neighbouring rays are coherent); ``on_rays(k)``, when given, is called (from those
    threads) as each batch of ``k`` rays is done."""
    from bakery.ops.raycast import CHUNK, run_blocks

    n = len(points)
    open_ = np.zeros(n, np.float32)
    bent = np.zeros((n, 3), np.float32)
    mean = np.zeros(n, np.float32)
    step = max(1, CHUNK // rays)

    def batch(s: int) -> None:
        sl = slice(s, min(n, s + step))
        nrm = normals[sl]
        dirs = cosine_directions(nrm, index[sl], rays, seed)             # (c, k, 3)
        geo = surface_normals[sl]
        below = np.einsum("ckj,cj->ck", dirs, geo) <= 0.0
        origins = np.repeat(points[sl] + geo * offset, rays, axis=0)
        flat = dirs.reshape(-1, 3)
        if measure == "occlusion":
            blocked = scene.occluded(origins, flat, distance).reshape(below.shape) | below
            free = ~blocked
            open_[sl] = free.mean(axis=1)
            summed = np.einsum("ckj,ck->cj", dirs, free.astype(np.float32))
            b = unit_vectors(summed, min_length=RAY_MIN_LENGTH)
            none_open = ~free.any(axis=1)
            b[none_open] = nrm[none_open]
            bent[sl] = b
        else:
            t = scene.distance(origins, flat, distance).reshape(below.shape)
            t[below] = 0.0
            mean[sl] = t.mean(axis=1)
        if on_rays:
            on_rays((sl.stop - s) * rays)

    run_blocks(batch, n, step)
    # rays that hit at their start: the same rays of an even subset of the points, cast
    # again only as far as twice the offset
    pick = np.unique(np.linspace(0, n - 1, min(n, SELF_HIT_SAMPLE)).astype(np.int64))
    dirs = cosine_directions(normals[pick], index[pick], rays, seed)
    geo = surface_normals[pick]
    above = np.einsum("ckj,cj->ck", dirs, geo) > 0.0
    origins = np.repeat(points[pick] + geo * offset, rays, axis=0)
    near = scene.occluded(origins, dirs.reshape(-1, 3), 2.0 * offset).reshape(above.shape)
    sampled = int(above.sum())
    fraction = float((near & above).sum()) / max(sampled, 1)
    return Hemisphere(open_, bent, mean, fraction, n * rays)


# ----------------------------------------------------------------------------- curvature

def vertex_curvature(positions: np.ndarray, faces: np.ndarray, normals: np.ndarray,
                     groups: np.ndarray | None = None) -> np.ndarray:
    """Mean curvature per vertex from the vertex normals (module docstring), float32.

    ``groups`` (vertex -> welded position id) joins vertices split at UV seams so that
    seams are no edges of their own; isolated vertices get 0."""
    p = np.asarray(positions, np.float64)
    nn = np.asarray(normals, np.float64)
    g = np.arange(len(p)) if groups is None else np.asarray(groups)
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    a, b = g[e[:, 0]], g[e[:, 1]]
    keep = a != b
    e, a, b = e[keep], a[keep], b[keep]
    key = np.minimum(a, b).astype(np.int64) * (int(g.max()) + 1) + np.maximum(a, b)
    _, first = np.unique(key, return_index=True)
    e = e[first]
    dp = p[e[:, 0]] - p[e[:, 1]]
    dn = nn[e[:, 0]] - nn[e[:, 1]]
    k = np.einsum("ij,ij->i", dn, dp) / np.maximum(np.einsum("ij,ij->i", dp, dp), 1e-300)
    total = np.zeros(int(g.max()) + 1)
    count = np.zeros(int(g.max()) + 1)
    for side in (0, 1):
        np.add.at(total, g[e[:, side]], k)
        np.add.at(count, g[e[:, side]], 1.0)
    out = np.where(count > 0, total / np.maximum(count, 1.0), 0.0)
    return out[g].astype(np.float32)


# ----------------------------------------------------------------------------- seams

def seam_samples(uvs: np.ndarray, faces: np.ndarray, groups: np.ndarray, width: int,
                 height: int) -> tuple[np.ndarray, np.ndarray]:
    """Texel pairs across the low mesh's UV seams: ``(M, 2)`` flat texel indices of side A
    and side B, sampling each seam edge once per texel of its length, half a texel or more
    inside each side's triangle. A seam edge is one whose two triangles meet in 3D (welded
    positions ``groups``) but not in UV."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    f = np.tile(np.arange(len(faces)), 3)
    ga, gb = groups[e[:, 0]], groups[e[:, 1]]
    swap = ga > gb
    lo = np.where(swap, gb, ga).astype(np.int64)
    hi = np.where(swap, ga, gb).astype(np.int64)
    key = lo * (int(groups.max()) + 1) + hi
    order = np.argsort(key, kind="stable")
    key_s = key[order]
    same = key_s[1:] == key_s[:-1]
    single = np.ones(len(key_s), bool)
    single[1:] &= ~same
    single[:-1] &= ~same
    i = np.flatnonzero(same)
    # exactly two triangles on the edge
    two = np.ones(len(i), bool)
    two &= (i + 2 >= len(key_s)) | (key_s[np.minimum(i + 2, len(key_s) - 1)] != key_s[i])
    two &= (i == 0) | (key_s[np.maximum(i - 1, 0)] != key_s[i])
    i = i[two]
    ea, eb = order[i], order[i + 1]
    # the edge's ends in each side's UVs, in the same 3D order
    a0, a1 = e[ea, 0], e[ea, 1]
    b0, b1 = e[eb, 0], e[eb, 1]
    flip = groups[b0] != groups[a0]
    b0, b1 = np.where(flip, b1, b0), np.where(flip, b0, b1)
    size = np.array([width, height], np.float64)
    ua0, ua1 = uvs[a0] * size, uvs[a1] * size
    ub0, ub1 = uvs[b0] * size, uvs[b1] * size
    seam = (np.abs(ua0 - ub0).max(1) > 0.5) | (np.abs(ua1 - ub1).max(1) > 0.5)
    if not seam.any():
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    fa, fb = f[ea][seam], f[eb][seam]
    ua0, ua1, ub0, ub1 = ua0[seam], ua1[seam], ub0[seam], ub1[seam]
    ca = uvs[faces[fa]].mean(1) * size
    cb = uvs[faces[fb]].mean(1) * size
    length = np.maximum(np.linalg.norm(ua1 - ua0, axis=1), np.linalg.norm(ub1 - ub0, axis=1))
    counts = np.clip(np.ceil(length).astype(np.int64), 1, 4096)
    edge = np.repeat(np.arange(len(counts)), counts)
    within = np.concatenate([(np.arange(c) + 0.5) / c for c in counts])[:, None]
    pa = ua0[edge] + (ua1[edge] - ua0[edge]) * within
    pb = ub0[edge] + (ub1[edge] - ub0[edge]) * within

    def inward(pt, centre):
        d = centre - pt
        return pt + d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12) * 0.75

    pa, pb = inward(pa, ca[edge]), inward(pb, cb[edge])

    def texel(pt):
        x = np.clip(np.floor(pt[:, 0]), 0, width - 1).astype(np.int64)
        y = np.clip(np.floor(height - pt[:, 1]), 0, height - 1).astype(np.int64)
        return y * width + x

    return np.stack([texel(pa), texel(pb)], 1), edge
