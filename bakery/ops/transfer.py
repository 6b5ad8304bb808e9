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
* **Cavity** from the curvature ``k`` (next item) at the hit: ``clamp(0.5 + 0.5 scale k, 0, 1)``
  (:func:`cavity`).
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


def intersect(scene: RayScene, origins: np.ndarray, directions: np.ndarray, tfar) -> Hits:
    """The nearest hit in ``scene`` of each ray ``origins + t directions``,
    ``0 <= t <= tfar`` (``tfar`` a scalar or one per ray; directions need not be unit:
    ``t`` is in their units), eight rays to a packet. Blocks of
    :data:`bakery.ops.raycast.CHUNK` rays on :data:`bakery.ops.raycast.THREADS` threads."""
    from bakery.ops import _ray_kernels as kernels
    from bakery.ops.raycast import CHUNK, run_blocks

    n = len(origins)
    t = np.empty(n, np.float32)
    tri = np.empty(n, np.int32)
    u = np.empty(n, np.float32)
    v = np.empty(n, np.float32)
    if n == 0:
        return Hits(t, tri, u, v)
    # writable and contiguous float32: the types the kernel is compiled for
    o = np.require(origins, np.float32, ["C", "W"])
    d = np.require(directions, np.float32, ["C", "W"])
    far = np.empty(n, np.float32)
    far[:] = tfar

    def cast(s: int) -> None:
        sl = slice(s, min(n, s + CHUNK))
        kernels.intersect_rays(scene.intersect8, scene.handle, o[sl], d[sl], far[sl],
                               scene.centre, scene.scale, t[sl], tri[sl], u[sl], v[sl])

    run_blocks(cast, n, CHUNK)
    scene.count(n)
    return Hits(t, tri, u, v)


def _first_accepted(scene: RayScene, origins, dirs, tfar, high_normals, normals,
                    facing_only: bool) -> tuple[Hits, int]:
    """The first hit of each ray taken by :func:`bakery.ops._ray_kernels.accept_hits`
    (one facing ``normals`` when ``facing_only``), passing through the others (up to
    :data:`MAX_PASSES`); ``t`` measured from the original origins."""
    from bakery.ops import _ray_kernels as kernels

    n = len(origins)
    out = Hits(np.full(n, np.inf, np.float32), np.full(n, -1, np.int32),
               np.zeros(n, np.float32), np.zeros(n, np.float32))
    todo = np.arange(n)
    start = np.zeros(n, np.float32)
    tfar = np.broadcast_to(np.asarray(tfar, np.float32), (n,))
    passed = 0
    for _ in range(MAX_PASSES):
        if not len(todo):
            break
        if passed:
            o = origins[todo] + dirs[todo] * start[todo, None]
            h = intersect(scene, o, dirs[todo], np.maximum(tfar[todo] - start[todo], 0.0))
        else:     # the first pass: every ray from its origin
            h = intersect(scene, origins, dirs, tfar)
        again = np.empty(len(todo), np.bool_)
        step = kernels.accept_hits(h.t, h.triangle, h.u, h.v, todo, start, high_normals,
                                   scene.faces, normals, facing_only, np.float32(scene.scale),
                                   out.t, out.triangle, out.u, out.v, again)
        if not step:
            break
        passed += step
        todo = todo[again]
    return out, passed


def project(scene: RayScene, high_normals: np.ndarray, points: np.ndarray,
            normals: np.ndarray, *, front: float, rear: float, offset: float,
            cage: np.ndarray | None = None, ignore_backfaces: bool = True) -> Projection:
    """Rays from the low samples ``points`` (unit ``normals``) onto the high mesh of
    ``scene`` (``high_normals``: its unit vertex normals); see the module docstring.
    Distances (``front``, ``rear``, ``offset``) are in mesh units; ``offset`` is a small
    fraction of the meshes' size, not zero.

    Blocks of :data:`bakery.ops.raycast.CHUNK` samples run on
    :data:`bakery.ops.raycast.THREADS` threads, each writing its slice of the results (a
    sample's rays depend on it alone)."""
    from bakery.ops import _ray_kernels as kernels
    from bakery.ops.raycast import CHUNK, run_blocks

    points = np.require(points, np.float32, ["C", "W"])      # the kernels' types
    normals = np.require(normals, np.float32, ["C", "W"])
    hn = np.require(high_normals, np.float32, ["C", "W"])
    faces = scene.faces
    facing = bool(ignore_backfaces)
    if cage is not None:
        cage = np.asarray(cage, np.float32)
    n = len(points)
    out = Hits(np.empty(n, np.float32), np.empty(n, np.int32), np.empty(n, np.float32),
               np.empty(n, np.float32))
    pos = np.empty((n, 3), np.float32)
    dist = np.empty(n, np.float32)
    passed = np.zeros(max(1, -(-n // CHUNK)), np.int64)

    def block(s: int) -> None:
        sl = slice(s, min(n, s + CHUNK))
        p, nrm = points[sl], normals[sl]
        if cage is None:
            (o, d, far), (o2, d2, far2) = _ray_sets(p, nrm, None, front, rear, offset)
            fwd, p1 = _first_accepted(scene, o, d, far, hn, nrm, facing)
            back, p2 = _first_accepted(scene, o2, d2, far2, hn, nrm, facing)
            count = p1 + p2
            tf = np.where(fwd.hit, fwd.t - offset, np.inf)
            tb = np.where(back.hit, back.t - offset, np.inf)
            use_back = np.abs(tb) < np.abs(tf)
            hits = Hits(np.where(use_back, -tb, tf).astype(np.float32),
                        np.where(use_back, back.triangle, fwd.triangle),
                        np.where(use_back, back.u, fwd.u), np.where(use_back, back.v, fwd.v))
        else:
            ((origins, dirs, reach),) = _ray_sets(p, nrm, cage[sl], front, rear, offset)
            hits, count = _first_accepted(scene, origins, dirs, reach, hn, nrm, facing)
        out.t[sl], out.triangle[sl], out.u[sl], out.v[sl] = (hits.t, hits.triangle, hits.u,
                                                             hits.v)
        kernels.hit_points(hits.triangle, hits.u, hits.v, scene.positions, faces, p, nrm,
                           pos[sl], dist[sl])
        passed[s // CHUNK] = count

    run_blocks(block, n, CHUNK)
    return Projection(out, pos, dist, int(passed.sum()))


def _ray_sets(p, nrm, cage, front: float, rear: float, offset: float) -> list:
    """The projection rays of the samples ``p`` (unit normals ``nrm``, float32): a list of
    ``(origins, directions, reach)``, each ``reach`` counted from its origin along unit
    directions. Without a ``cage`` two sets, out along ``+n`` and in along ``-n``; with
    cage points one set from the cage through ``p`` (along ``-n`` where the cage point
    lies on the surface, within ``offset``). See the module docstring."""
    if cage is None:
        return [(p - nrm * offset, nrm, front + offset), (p + nrm * offset, -nrm, rear + offset)]
    d = p - cage
    length = np.sqrt(np.einsum("ij,ij->i", d, d))
    flat = ~(length > offset)          # cage point on the surface: cast along -n
    dirs = np.where(flat[:, None], -nrm, d / np.where(flat, 1.0, length)[:, None])
    origins = np.where(flat[:, None], p + nrm * offset, cage)
    reach = np.where(flat, offset, length) + rear
    return [(origins, dirs.astype(np.float32), reach)]


#: Codes of the ray-fail map (:func:`fail_codes`), each stored as ``code / RAY_FAIL_SCALE``.
RAY_HIT, RAY_MISSED, RAY_BEYOND, RAY_BACKFACE, RAY_BACKGROUND = 0, 1, 2, 3, 4
RAY_FAIL_SCALE = 4.0
#: The failure codes a covered sample can have, in the order ties between them are broken.
RAY_FAILURES = (RAY_MISSED, RAY_BEYOND, RAY_BACKFACE)


def fail_codes(scene: RayScene, high_normals: np.ndarray, points: np.ndarray,
               normals: np.ndarray, hits: Hits, *, front: float, rear: float, offset: float,
               cage: np.ndarray | None = None, ignore_backfaces: bool = True) -> np.ndarray:
    """Why each sample of :func:`project` (the same arguments, and its ``hits``) found or
    did not find the high mesh: ``uint8`` codes per sample.

    * :data:`RAY_HIT` (0): a hit was taken, facing the low surface (the interpolated high
      normal's dot product with the low normal is positive).
    * :data:`RAY_BACKFACE` (3): with ``ignore_backfaces`` off, the hit taken faces away
      from the low surface; with it on, no hit was taken and the rays met only back faces
      within their reach.
    * :data:`RAY_BEYOND` (2): no hit within reach (``max_front`` / ``max_rear``, or the
      cage's reach), but the same rays cast without a limit meet a face they would take.
    * :data:`RAY_MISSED` (1): the rays meet nothing they would take at any distance.

    Only the samples that took no hit (and, without ``ignore_backfaces``, the hits to
    test) cast more rays."""
    points = np.require(points, np.float32, ["C", "W"])
    normals = np.require(normals, np.float32, ["C", "W"])
    hn = np.require(high_normals, np.float32, ["C", "W"])
    codes = np.zeros(len(points), np.uint8)
    hit = hits.hit
    if not ignore_backfaces and hit.any():
        h = Hits(hits.t[hit], hits.triangle[hit], hits.u[hit], hits.v[hit])
        facing = np.einsum("ij,ij->i", scene.interpolate(h, hn), normals[hit]) > 0
        codes[np.flatnonzero(hit)[~facing]] = RAY_BACKFACE
    failed = np.flatnonzero(~hit)
    if not len(failed):
        return codes
    p, nrm = points[failed], normals[failed]
    c = None if cage is None else np.asarray(cage, np.float32)[failed]
    backface = np.zeros(len(failed), bool)
    beyond = np.zeros(len(failed), bool)
    for origins, dirs, reach in _ray_sets(p, nrm, c, front, rear, offset):
        origins = np.require(origins, np.float32, ["C", "W"])
        dirs = np.require(dirs, np.float32, ["C", "W"])
        if ignore_backfaces:      # within reach every face met is one facing away
            backface |= intersect(scene, origins, dirs, reach).hit
        far, _ = _first_accepted(scene, origins, dirs, np.float32(np.inf), hn, nrm,
                                 ignore_backfaces)
        beyond |= far.hit
    codes[failed] = np.where(backface, RAY_BACKFACE,
                             np.where(beyond, RAY_BEYOND, RAY_MISSED))
    return codes


# ----------------------------------------------------------------------------- hemispheres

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


def kernels_cached() -> bool:
    """Whether the ray kernels are in numba's disk cache (:func:`compile_kernels` then
    loads rather than compiles them)."""
    from bakery.ops import _ray_kernels as kernels
    from bakery.ops import jit

    return jit.cached(kernels.hemisphere, kernels.intersect_rays, kernels.accept_hits,
                      kernels.hit_points, kernels.interpolate_hits)


def compile_kernels() -> float:
    """Compile the ray kernels now, or load them from numba's disk cache (no Embree scene is
    made); seconds spent."""
    import time

    from bakery.ops import _ray_kernels

    start = time.perf_counter()
    _ray_kernels.warm_up()
    return time.perf_counter() - start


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
    ``distance`` (thickness). Directions below the surface count as met at distance 0 (and
    are not cast).

    A sample's rays depend only on its ``index`` (module docstring). Blocks of
    :data:`bakery.ops.raycast.CHUNK` rays (whole samples, in their order: neighbouring rays
    are coherent) run on :data:`bakery.ops.raycast.THREADS` threads, each block's rays made,
    cast and summed in one kernel (:func:`bakery.ops._ray_kernels.hemisphere`); ``on_rays(k)``,
    when given, is called (from those threads) as each block of ``k`` rays is done."""
    from bakery.ops import _ray_kernels as kernels
    from bakery.ops.raycast import CHUNK, run_blocks

    n = len(points)
    points = np.require(points, np.float32, ["C", "W"])      # the kernel's types
    normals = np.require(normals, np.float32, ["C", "W"])
    geo = np.require(surface_normals, np.float32, ["C", "W"])
    index = np.require(index, np.int64, ["C", "W"])
    above = np.zeros(n, np.int32)
    free = np.zeros(n, np.int32)
    bent = np.zeros((n, 3), np.float32)
    mean = np.zeros(n, np.float32)
    pattern = hammersley(rays).astype(np.float32)
    step = max(1, CHUNK // rays)
    occlusion = measure == "occlusion"

    def cast(sl, tfar: float, occlude: bool, above, free, bent, mean) -> None:
        kernels.hemisphere(scene.occluded8 if occlude else scene.intersect8, scene.handle,
                           occlude, points[sl], geo[sl], normals[sl], index[sl], pattern,
                           2 * seed + 1, 2 * seed + 2, offset, scene.centre, scene.scale,
                           np.float32(np.float32(tfar) / np.float32(scene.scale)),
                           np.float32(distance), RAY_MIN_LENGTH, above, free, bent, mean)
        scene.count(len(index[sl]) * rays)

    def batch(s: int) -> None:
        sl = slice(s, min(n, s + step))
        cast(sl, distance, occlusion, above[sl], free[sl], bent[sl], mean[sl])
        if on_rays:
            on_rays((sl.stop - s) * rays)

    run_blocks(batch, n, step)
    # rays that hit at their start: the same rays of an even subset of the points, cast
    # again only as far as twice the offset
    pick = np.unique(np.linspace(0, n - 1, min(n, SELF_HIT_SAMPLE)).astype(np.int64))
    m = len(pick)
    near_above, near_free = np.zeros(m, np.int32), np.zeros(m, np.int32)
    cast(pick, 2.0 * offset, True, near_above, near_free, np.zeros((m, 3), np.float32),
         np.zeros(m, np.float32))
    cast_near = int(near_above.sum())
    fraction = float(cast_near - int(near_free.sum())) / max(cast_near, 1)
    open_ = (free / rays).astype(np.float32)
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


def cavity(curvature: np.ndarray, scale: float) -> np.ndarray:
    """The cavity map from mean curvature ``k`` (1 / mesh unit, convex positive:
    :func:`vertex_curvature`): ``clamp(0.5 + 0.5 * scale * k, 0, 1)``, float32. Flat is 0.5,
    convex edges whiten and concave creases darken (as xNormal's and Substance's cavity
    maps); ``scale`` (mesh units) is the radius of curvature that reaches 1 (convex) or 0
    (concave): a sphere of radius R gives ``0.5 + 0.5 * scale / R``."""
    k = np.asarray(curvature, np.float32)
    return np.clip(np.float32(0.5) + np.float32(0.5 * scale) * k, 0.0, 1.0).astype(np.float32)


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


# ----------------------------------------------------------------------------- id colours

def id_colour(name: str) -> tuple[int, int, int]:
    """The 8-bit sRGB colour of the id map for the part ``name``: its hue ``h`` the first
    two bytes of ``sha256(name as UTF-8)`` as a big-endian integer over 65536, the colour
    HSV ``(h, 1, 1)`` (one channel 255, one 0, a saturated hue; never black, which marks
    texels no ray hit), each channel rounded to the nearest code. The same name gives the
    same colour in every run and every file."""
    import colorsys
    import hashlib

    digest = hashlib.sha256(name.encode("utf-8")).digest()
    hue = int.from_bytes(digest[:2], "big") / 65536.0
    return tuple(round(c * 255.0) for c in colorsys.hsv_to_rgb(hue, 1.0, 1.0))


def face_id_colours(faces_part: np.ndarray, names: list[str]) -> np.ndarray:
    """Linear colours ``(F, 3)`` float32 of the triangles from their part indices
    ``faces_part`` into ``names``: :func:`id_colour` decoded from sRGB."""
    from bakery.ops.color import srgb_to_linear

    table = np.array([id_colour(n) for n in names], np.float32).reshape(-1, 3) / 255.0
    return srgb_to_linear(table)[np.asarray(faces_part)]
