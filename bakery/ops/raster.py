"""UV-space rasterisation: for every texel, the covering triangle and its barycentrics.

Conventions (docs/conventions.md section 1): texel (x, y) has its centre at
``u = (x + 0.5) / W``, ``v = 1 - (y + 0.5) / H``; in pixel space a UV maps
to ``X = u W``, ``Y = (1 - v) H``.

Rules:

* A texel whose centre lies inside a triangle (edges included, either UV
  winding) is covered by it; where triangles overlap (overlapping charts),
  the later triangle in the face list wins, deterministically.
* Conservative coverage, so thin charts are not lost: a texel that no
  triangle covers at its centre but whose square a triangle overlaps is
  covered by the first such triangle, with barycentrics clamped to the
  triangle (negative weights set to 0, renormalised).
* Triangles with zero UV area cover nothing.
* Work is bounded: every triangle tests each texel of its bounding box, so UV triangles
  whose boxes add up to more than :data:`TESTS_PER_TEXEL` times the map (plus
  :data:`MAX_EXTRA_TESTS`) -- thousands of faces stacked on one another -- are refused
  (:class:`~bakery.errors.BakeError`) before any is drawn.

The loop over triangles and their bounding boxes runs in numba (imported
only here, only by mesh bakes). The same rules written in numpy, a triangle at
a time (:mod:`bakery.bench.reference_raster`), are the reference the tests
compare the kernel with (bit for bit on triangle ids) and the benchmark's
baseline; no bake uses them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bakery.ops import jit
from bakery.ops.parallel import run_blocks

#: Largest |pixel coordinate| of a triangle corner the kernels take; farther triangles
#: (UVs beyond about 1e7 / size) cover nothing.
MAX_PIXEL_COORD = 1e7
_OUTSIDE = -1e9
#: Centre tests accept barycentrics down to -EDGE_EPS (texel centres exactly on edges).
EDGE_EPS = 1e-7
#: Texel tests (bounding-box texels of all triangles) allowed per texel of the map: a UV
#: layout covers its map about once, overlapping (stacked, mirrored) charts a few times.
TESTS_PER_TEXEL = 64
#: Texel tests allowed beyond that (small maps of dense meshes).
MAX_EXTRA_TESTS = 100_000_000

COVER_NONE, COVER_CONSERVATIVE, COVER_CENTRE = 0, 1, 2


@dataclass
class Raster:
    """The triangle (-1: background) and barycentrics of every texel of a W x H map, or of
    the band of its rows ``row0 .. row0 + H - 1`` of a map ``map_height`` rows high."""

    triangle: np.ndarray      # (H, W) int32
    bary: np.ndarray          # (H, W, 3) float32
    kind: np.ndarray          # (H, W) int8: 0 none, 1 conservative only, 2 centre inside
    #: the map row of this raster's first row (0: the whole map, or its top band)
    row0: int = 0
    #: the rows of the whole map (None: this raster's own)
    map_height: int | None = None

    @property
    def coverage(self) -> np.ndarray:
        return self.triangle >= 0


def _pixel_coords(uvs: np.ndarray, faces: np.ndarray, width: int, height: int) -> np.ndarray:
    t = uvs[faces]                                      # (F, 3, 2)
    p = np.empty(t.shape, np.float64)
    p[..., 0] = t[..., 0] * width
    p[..., 1] = (1.0 - t[..., 1]) * height
    return p


def _warm_raster(kernels) -> None:
    z = np.zeros((1, 3, 2))
    z[0, 1, 0] = z[0, 2, 1] = 1.0
    kernels.raster_kernel(z, 1, 1, True, np.full((1, 1), -1, np.int32),
                          np.zeros((1, 1, 3), np.float32), np.zeros((1, 1), np.int8), 0)


def _warm_texel(kernels) -> None:
    one = np.zeros((1, 1, 3), np.float32)
    kernels.texel_kernel(np.zeros((1, 1), np.int32), one, np.zeros((1, 3, 3), np.float32),
                         one, kernels.UNIT, np.zeros((1, 1, 3), np.float32))


#: The rasteriser's kernel (:func:`rasterize`, :func:`covered_count`).
RASTER_KERNELS = jit.Kernels("bakery.ops._kernels", ("raster_kernel",), _warm_raster)
#: The per-texel kernel (:func:`interpolate`, :func:`texel_values`).
TEXEL_KERNELS = jit.Kernels("bakery.ops._kernels", ("texel_kernel",), _warm_texel)


def kernels_cached() -> bool:
    """Whether the raster and texel kernels are loaded in this process or in numba's disk
    cache (:func:`compile_kernels` then loads rather than compiles them)."""
    return RASTER_KERNELS.kernels_cached() and TEXEL_KERNELS.kernels_cached()


def compile_kernels() -> float:
    """Load the raster and texel kernels from numba's disk cache, or compile them;
    seconds spent (0 if done in this process)."""
    return RASTER_KERNELS.compile_kernels() + TEXEL_KERNELS.compile_kernels()


def _check_work(p: np.ndarray, width: int, height: int, source: str | None) -> None:
    """Refuse triangles (pixel corners ``p`` ``(F, 3, 2)``) whose clipped bounding boxes,
    as the kernels walk them, add up to more texel tests than the work bound allows."""
    lo = np.floor(p.min(axis=1) - 0.5)
    hi = np.ceil(p.max(axis=1) + 0.5)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [width - 1, height - 1])
    span = np.maximum(hi - lo + 1, 0)
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    drawn = np.abs(e1[:, 0] * e2[:, 1] - e2[:, 0] * e1[:, 1]) > 1e-12
    tests = float((span[:, 0] * span[:, 1])[drawn].sum())
    limit = TESTS_PER_TEXEL * float(width) * height + MAX_EXTRA_TESTS
    if tests > limit:
        from bakery.errors import BakeError

        raise BakeError(f"the UV triangles' bounding boxes cover the {width} x {height} map "
                        f"{tests / (width * height):,.0f} times over ({tests:.3g} texel tests; "
                        f"the raster takes at most {limit:.3g}): faces stacked on one another",
                        where=source,
                        hint="remove duplicate faces, or give the stacked parts their own UVs")


def kernel_coords(uvs: np.ndarray, faces: np.ndarray, width: int, height: int) -> np.ndarray:
    """The triangles' corners in pixel space as the kernels take them: non-finite and
    absurdly far corners moved so that their triangles cover nothing."""
    p = _pixel_coords(np.asarray(uvs, np.float64), np.asarray(faces, np.int64), width, height)
    p = np.nan_to_num(p, nan=_OUTSIDE, posinf=_OUTSIDE, neginf=_OUTSIDE)
    # a corner absurdly far outside the map (|uv| ~ 1e34) would overflow the kernels' integer
    # bounding boxes: such triangles cover nothing
    far = (np.abs(p) > MAX_PIXEL_COORD).any(axis=(1, 2))
    if far.any():
        p[far] = _OUTSIDE
    return np.ascontiguousarray(p)


def rasterize(uvs: np.ndarray, faces: np.ndarray, width: int, height: int, *,
              conservative: bool = True, source: str | None = None,
              shift: tuple[float, float] = (0.0, 0.0), rows: range | None = None) -> Raster:
    """Rasterise the UV triangles ``uvs[faces]`` into a ``width x height`` map; a layout
    beyond the work bound is refused first (see the module docstring), naming ``source``.
    With ``rows`` only those rows of the map (a band, for bakes made a band at a time):
    every texel of the band gets what the whole map's raster holds there.

    ``shift`` ``(dx, dy)`` (pixels, x to the right, y down the image, each within half a
    texel) moves the point tested in every texel from its centre to
    ``(x + 0.5 + dx, y + 0.5 + dy)``: a sub-sample of each texel (supersampling); the
    barycentrics are those of that point."""
    rows = range(height) if rows is None else rows
    tri = np.full((len(rows), width), -1, np.int32)
    bary = np.zeros((len(rows), width, 3), np.float32)
    kind = np.zeros((len(rows), width), np.int8)
    p = kernel_coords(uvs, faces, width, height)
    if shift != (0.0, 0.0):
        far = p == _OUTSIDE
        p = np.ascontiguousarray(p - np.asarray(shift, np.float64))
        p[far] = _OUTSIDE
    _check_work(p, width, height, source)
    from bakery.ops._kernels import raster_kernel

    RASTER_KERNELS.compile_kernels()

    def band(block: range) -> None:
        r0, r1 = block.start, block.stop
        raster_kernel(p, width, height, conservative, tri[r0:r1], bary[r0:r1],
                      kind[r0:r1], rows.start + r0)

    run_blocks(band, row_bands(len(rows)))
    return Raster(tri, bary, kind, rows.start, height)


#: Rows per band the raster and texel kernels work on at a time (bands run on the cores).
BAND_ROWS = 64


def row_bands(height: int) -> list[range]:
    """The bands of :data:`BAND_ROWS` rows a map of ``height`` rows is worked in."""
    return [range(r0, min(height, r0 + BAND_ROWS)) for r0 in range(0, height, BAND_ROWS)]


#: Rows per band of :func:`covered_count` (a band holds 17 bytes per texel).
COUNT_ROWS = 256


def covered_count(uvs: np.ndarray, faces: np.ndarray, width: int, height: int, *,
                  conservative: bool = True, source: str | None = None) -> int:
    """How many texels :func:`rasterize` would cover, without holding its map: the same
    kernel runs on bands of :data:`COUNT_ROWS` rows (the same arithmetic per texel, so the
    same count), on the cores; memory is some 17 bytes x width x COUNT_ROWS per thread."""
    from bakery.ops._kernels import raster_kernel as kernel

    RASTER_KERNELS.compile_kernels()
    p = kernel_coords(uvs, faces, width, height)
    _check_work(p, width, height, source)
    starts = range(0, height, COUNT_ROWS)
    counts = dict.fromkeys(starts, 0)

    def band(row0: int) -> None:
        rows = min(COUNT_ROWS, height - row0)
        tri = np.full((rows, width), -1, np.int32)
        kernel(p, width, height, conservative, tri, np.zeros((rows, width, 3), np.float32),
               np.zeros((rows, width), np.int8), row0)
        counts[row0] = int(np.count_nonzero(tri >= 0))

    run_blocks(band, starts)
    return sum(counts.values())


#: Cells per side of the grid :func:`covered_lower_bound` counts on.
BOUND_CELLS = 1024


def covered_lower_bound(uvs: np.ndarray, faces: np.ndarray, width: int, height: int) -> int:
    """A lower bound of the texels :func:`rasterize` covers, from the triangles' areas alone
    (O(faces), no map): a texel centre inside a triangle is covered, so the cells of a grid
    of at most :data:`BOUND_CELLS` per side that lie wholly inside the axis-aligned square
    inscribed in some triangle's incircle each hold at least ``floor(W / cells) x
    floor(H / cells)`` covered texels (cells are disjoint: overlapping triangles count once)."""
    cells_x, cells_y = min(BOUND_CELLS, width), min(BOUND_CELLS, height)
    t = np.asarray(uvs, np.float64)[np.asarray(faces, np.int64)]       # (F, 3, 2)
    # the triangles the kernel takes (finite, not absurdly far outside the map)
    t = t[(kernel_coords(uvs, faces, width, height) != _OUTSIDE).all(axis=(1, 2))]
    if not len(t):
        return 0
    a = np.linalg.norm(t[:, 1] - t[:, 2], axis=1)
    b = np.linalg.norm(t[:, 2] - t[:, 0], axis=1)
    c = np.linalg.norm(t[:, 0] - t[:, 1], axis=1)
    perimeter = a + b + c
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    ok = perimeter > 0
    t, a, b, c, perimeter, area = t[ok], a[ok], b[ok], c[ok], perimeter[ok], area[ok]
    centre = (a[:, None] * t[:, 0] + b[:, None] * t[:, 1] + c[:, None] * t[:, 2]) \
        / perimeter[:, None]
    half = 0.999 * (2.0 * area / perimeter) / np.sqrt(2.0)                # in UV units
    i0 = np.clip(np.ceil((centre[:, 0] - half) * cells_x), 0, cells_x).astype(np.int64)
    i1 = np.clip(np.floor((centre[:, 0] + half) * cells_x), 0, cells_x).astype(np.int64)
    j0 = np.clip(np.ceil((centre[:, 1] - half) * cells_y), 0, cells_y).astype(np.int64)
    j1 = np.clip(np.floor((centre[:, 1] + half) * cells_y), 0, cells_y).astype(np.int64)
    keep = (i1 > i0) & (j1 > j0)
    if not keep.any():
        return 0
    i0, i1, j0, j1 = i0[keep], i1[keep], j0[keep], j1[keep]
    marks = np.zeros((cells_y + 1, cells_x + 1), np.int64)       # a 2D difference array
    np.add.at(marks, (j0, i0), 1)
    np.add.at(marks, (j0, i1), -1)
    np.add.at(marks, (j1, i0), -1)
    np.add.at(marks, (j1, i1), 1)
    inside = np.cumsum(np.cumsum(marks, axis=0), axis=1)[:cells_y, :cells_x] > 0
    return int(np.count_nonzero(inside)) * (width // cells_x) * (height // cells_y)


def interpolate(raster: Raster, corner_values: np.ndarray) -> np.ndarray:
    """Per-texel values ``(H, W, D)`` float32 from per-corner values ``(F, 3, D)``.

    Background texels are 0.
    """
    return texel_values(raster, corner_values, "values", corner_values.shape[-1])


def texel_values(raster: Raster, corner_values: np.ndarray, mode: str, channels: int,
                 tangent_normals: np.ndarray | None = None) -> np.ndarray:
    """The texel kernel (:func:`bakery.ops._kernels.texel_kernel`) in ``mode`` (``values``,
    ``unit``, ``object_vertex``, ``object_pixel`` or ``frames_pixel``, its modes by name)
    over the whole map, a band of rows per core: ``(H, W, channels)`` float32 from the
    corner values ``(F, 3, D)`` (taken as float32) and, for the object-space modes, the
    tangent-space normals ``(H, W, 3)`` float32 texel for texel."""
    from bakery.ops import _kernels
    from bakery.ops._kernels import texel_kernel

    mode = getattr(_kernels, mode.upper())

    TEXEL_KERNELS.compile_kernels()
    tri, bary = raster.triangle, raster.bary
    h, w = tri.shape
    out = np.empty((h, w, channels), np.float32)
    cv = np.ascontiguousarray(corner_values, dtype=np.float32)
    ts = (np.zeros((1, 1, 3), np.float32) if tangent_normals is None
          else np.ascontiguousarray(tangent_normals, dtype=np.float32))

    def band(rows: range) -> None:
        r0, r1 = rows.start, rows.stop
        texel_kernel(tri[r0:r1], bary[r0:r1], cv, ts if tangent_normals is None else ts[r0:r1],
                     mode, out[r0:r1])

    run_blocks(band, row_bands(h))
    return out


def nearest_points(raster: Raster, uvs: np.ndarray, faces: np.ndarray,
                   flat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For the texels ``flat`` (flat indices ``y W + x`` into the raster, ``y`` counted from
    its first row, :attr:`Raster.row0` of the map): the triangle
    ``(M,)`` int32 and barycentrics ``(M, 3)`` float32 of the point nearest (in pixels) to
    the texel's centre among the triangles of the texel and its eight neighbours in
    ``raster`` (-1 and 0 where none has one): the centre itself when it lies inside one,
    else its projection onto the nearest edge. A better stand-in than the conservative
    rule's clamped weights (whose triangle may only graze the texel's square) for a texel
    a chart barely covers: supersampling's texels that no sub-sample falls in."""
    height, width = raster.triangle.shape
    map_height = raster.map_height or height
    y, x = np.divmod(np.asarray(flat, np.int64), width)
    centre = np.stack([x + 0.5, y + raster.row0 + 0.5], 1).astype(np.float64)
    best = np.full(len(flat), np.inf)
    tri_out = np.full(len(flat), -1, np.int32)
    out = np.zeros((len(flat), 3))
    uvs = np.asarray(uvs, np.float64)
    faces = np.asarray(faces, np.int64)
    for dy in (0, -1, 1):
        for dx in (0, -1, 1):
            yy, xx = y + dy, x + dx
            ok = (yy >= 0) & (yy < height) & (xx >= 0) & (xx < width)
            cand = np.full(len(flat), -1, np.int64)
            cand[ok] = raster.triangle[yy[ok], xx[ok]]
            ok &= cand >= 0
            if not ok.any():
                continue
            dist, w = _nearest_on_triangles(
                _pixel_coords(uvs, faces[cand[ok]], width, map_height), centre[ok])
            rows = np.flatnonzero(ok)
            take = dist < best[rows]
            rows = rows[take]
            best[rows] = dist[take]
            tri_out[rows] = cand[ok][take]
            out[rows] = w[take]
    return tri_out, out.astype(np.float32)


def _nearest_on_triangles(p: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point ``c`` ``(M, 2)`` to its triangle ``p`` ``(M, 3, 2)`` and
    the barycentrics ``(M, 3)`` of the triangle's nearest point (float64)."""
    m = len(c)
    best = np.full(m, np.inf)
    out = np.zeros((m, 3))
    a = p[:, 0]
    e1, e2 = p[:, 1] - a, p[:, 2] - a
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    drawn = np.abs(det) > 1e-12
    safe = np.where(drawn, det, 1.0)
    d = c - a
    w1 = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / safe
    w2 = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / safe
    inside = drawn & (w1 >= 0) & (w2 >= 0) & (w1 + w2 <= 1)
    out[inside] = np.stack([1 - w1 - w2, w1, w2], 1)[inside]
    best[inside] = 0.0
    for i, j in ((0, 1), (1, 2), (2, 0)):
        s, t = p[:, i], p[:, j]
        e = t - s
        length2 = np.einsum("ij,ij->i", e, e)
        f = np.clip(np.einsum("ij,ij->i", c - s, e) / np.where(length2 > 0, length2, 1.0),
                    0.0, 1.0)
        dist = np.linalg.norm(s + f[:, None] * e - c, axis=1)
        take = drawn & (dist < best)
        best[take] = dist[take]
        w = np.zeros((m, 3))
        w[:, i] = 1 - f
        w[:, j] = f
        out[take] = w[take]
    return best, out
