"""Lat-long panoramas to cube maps: the bilinear, supersample, area and auto filters.

The faces are sampled through :class:`~bakery.ops.cube.latlong.LatLongSampler`
(bilinear, seamless in longitude, pole-safe); ``area`` integrates the source
over each cube texel's solid angle after an exact box reduction. Arithmetic
is float32 with lerps of the form ``a + t (b - a)``, so a constant
environment gives exactly constant faces; weighted sums accumulate in
float64 per block only.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from functools import lru_cache

import numpy as np

from bakery.errors import UsageError
from bakery.ops.cube.faces import face_directions
from bakery.ops.cube.latlong import (
    DEFAULT_LONGITUDE,
    LatLongSampler,
    check_latlong_shape,
    col_taps,
    direction_to_latlong,
    latlong_row_weights,
    row_taps,
)
from bakery.ops.parallel import default_threads, run_blocks
from bakery.values import Filter, Longitude

#: face texels per block of work: 16,384 keeps a block's float32 temporaries (~200 KB each)
#: in cache; measured at 4096x2048 -> 6 x 1024^2, 0.29 s against 0.36 s with 65,536
_ROWS_PER_BLOCK_TEXELS = 1 << 14
#: threads that make the faces by default: measured on 2 cores, a second thread gave no
#: gain (the gathers are bound by memory and the interpreter lock), so the faces take one
#: core and a caller that writes them as they come (``bakery cubemap``) has the other
DEFAULT_THREADS = 1


def auto_filter(src_w: int, face: int) -> tuple[str, int]:
    """The filter (and supersampling count per axis) for a source and face size.

    Source texels per face texel at the equator is ``(W / 4) / N``. At 2 or
    more, ``area`` (integrate the source over each cube texel); above 1,
    ``supersample`` with ``ceil`` of that ratio per axis; else ``bilinear``.
    """
    ratio = (src_w / 4.0) / face
    if ratio >= 2.0:
        return "area", 0
    if ratio > 1.0:
        return "supersample", math.ceil(ratio)
    return "bilinear", 0


def _face_blocks(n: int, faces: tuple[int, ...]) -> list[tuple[int, int, int, int]]:
    """Blocks of rows ``(slot in out, face, first row, end row)`` of the faces made."""
    rows = max(1, _ROWS_PER_BLOCK_TEXELS // n)
    return [(slot, f, r0, min(n, r0 + rows)) for slot, f in enumerate(faces)
            for r0 in range(0, n, rows)]


@lru_cache(maxsize=2)
def _centre_taps(n: int, h: int, w: int, longitude: str, rotate: float) -> dict:
    """Bilinear taps of every face texel centre into an H x W source (cached, read-only).

    On the four side faces the longitude depends only on the column (y does
    not enter atan2, and rotation is about +Y) and the latitude
    ``acos(-tc / |d|)`` is the same on all four: the latitude taps are
    computed once and the longitude taps once per face and column. -Y is +Y
    mirrored top to bottom. Like py360convert's grids, the taps are cached
    for the last two geometries (a batch of same-sized bakes pays once).
    """
    t = (2.0 * (np.arange(n, dtype=np.float64) + 0.5) / n - 1.0).astype(np.float32)
    sc, tc = t[None, :], t[:, None]
    side_v = np.arccos(np.clip(-tc / np.sqrt(np.float32(1.0) + sc * sc + tc * tc), -1.0, 1.0))
    side_v = (side_v * np.float32(1.0 / math.pi)).astype(np.float32)
    side_rows = row_taps(side_v, h, w)
    taps = {}
    for face in (0, 1, 4, 5):
        d = face_directions(face, n, t, np.zeros_like(t))  # the centre row: u by column
        u, _ = direction_to_latlong(d, longitude, rotate)
        taps[face] = side_rows + col_taps(u[None, :], w)
    # -Y is +Y mirrored top to bottom: the same (x, z) with y negated, so the same
    # longitude and the complementary latitude on the mirrored row
    u, v = direction_to_latlong(face_directions(2, n), longitude, rotate)
    taps[2] = row_taps(v, h, w) + col_taps(u, w)
    taps[3] = row_taps(np.float32(1.0) - v[::-1], h, w) + col_taps(np.ascontiguousarray(u[::-1]), w)
    for arrays in taps.values():
        for arr in arrays:
            arr.setflags(write=False)
    return taps


#: faces above this many texels (6 n^2) compute their taps block by block instead of
#: caching them: the cache of a 1024^2 cube holds ~200 MB of taps, more than the source
CACHED_TAPS_TEXELS = 6 * 512 * 512


def _side_columns(sampler: LatLongSampler, n: int, xs: np.ndarray) -> dict:
    """Longitude taps of the four side faces at face coordinates ``xs`` (by column only:
    y does not enter atan2, and rotation is about +Y)."""
    columns = {}
    for face in (0, 1, 4, 5):
        d = face_directions(face, n, xs, np.zeros_like(xs))
        u, _ = direction_to_latlong(d, sampler.longitude, float(sampler.rotate))
        columns[face] = col_taps(u[None, :], sampler.w)
    return columns


def _grid_gather(sampler: LatLongSampler, n: int, face: int, sc: np.ndarray, tc: np.ndarray,
                 columns: dict, out: np.ndarray | None = None) -> np.ndarray:
    """Bilinear values of ``face`` at the face coordinates ``sc`` ``(1, W)`` x ``tc``
    ``(R, 1)`` (``columns``: :func:`_side_columns` at ``sc``)."""
    if face in columns:     # the latitude of a side-face texel, as _centre_taps has it
        v = np.arccos(np.clip(-tc / np.sqrt(np.float32(1.0) + sc * sc + tc * tc), -1.0, 1.0))
        v = (v * np.float32(1.0 / math.pi)).astype(np.float32)
        row0, row1, fy = row_taps(v, sampler.h, sampler.w)
        x0, fx = columns[face]
    else:
        d = face_directions(face, n, sc, tc)
        u, v = direction_to_latlong(d, sampler.longitude, float(sampler.rotate))
        row0, row1, fy = row_taps(v, sampler.h, sampler.w)
        x0, fx = col_taps(u, sampler.w)
    return sampler.gather(row0, row1, fy, x0, fx, out=out)


def _coordinates(n: int, offset: float) -> np.ndarray:
    """Face coordinates ``2 (i + offset) / n - 1`` of the ``n`` texels (float32)."""
    return (2.0 * (np.arange(n, dtype=np.float64) + offset) / n - 1.0).astype(np.float32)


def _bilinear_centres(sampler: LatLongSampler, n: int, out: np.ndarray, threads: int,
                      faces: tuple[int, ...]) -> None:
    """One bilinear tap at every face texel centre (taps from :func:`_centre_taps` for small
    cubes; computed per block of rows for large ones, so memory stays near the output)."""
    if 6 * n * n > CACHED_TAPS_TEXELS:
        t = _coordinates(n, 0.5)
        columns = _side_columns(sampler, n, t)

        def work_block(block):
            slot, face, r0, r1 = block
            _grid_gather(sampler, n, face, t[None, :], t[r0:r1, None], columns,
                         out=out[slot, r0:r1])

        run_blocks(work_block, _face_blocks(n, faces), threads)
        return
    taps = _centre_taps(n, sampler.h, sampler.w, sampler.longitude, float(sampler.rotate))

    def work(block):
        slot, face, r0, r1 = block
        row0, row1, fy, x0, fx = taps[face]
        rows = slice(r0, r1)
        sampler.gather(row0[rows], row1[rows], fy[rows], x0[rows] if x0.shape[0] > 1 else x0,
                       fx[rows] if fx.shape[0] > 1 else fx, out=out[slot, r0:r1])

    run_blocks(work, _face_blocks(n, faces), threads)


def _bilinear_faces(sampler: LatLongSampler, n: int, samples: int, out: np.ndarray,
                    threads: int | None, faces: tuple[int, ...]) -> None:
    """Each face texel from ``samples x samples`` stratified bilinear taps (1: the centre).

    Taps sit on a regular grid inside the texel and are weighted by the solid
    angle they stand for, ``(1 + sc^2 + tc^2)^(-3/2)``. The weighted mean is taken
    in float32 as the first tap plus the weighted mean of the others' deviations
    from it, so a constant environment stays exactly constant.
    ``threads`` None: one for centre taps (see :data:`DEFAULT_THREADS`), every core
    for supersampling (heavier blocks, where a second thread pays: 0.85 -> 0.58 s).
    """
    if samples == 1:
        _bilinear_centres(sampler, n, out, threads or DEFAULT_THREADS, faces)
        return
    coords = [_coordinates(n, (k + 0.5) / samples) for k in range(samples)]
    columns = [_side_columns(sampler, n, xs) for xs in coords]

    def work(block):
        slot, face, r0, r1 = block
        first = acc = wsum = None
        for ys in coords:
            tc = ys[r0:r1, None]
            for xs, cols in zip(coords, columns, strict=True):
                sc = xs[None, :]
                wgt = (np.float32(1.0) + sc * sc + tc * tc) ** np.float32(-1.5)
                val = _grid_gather(sampler, n, face, sc, tc, cols)
                if first is None:
                    first, acc, wsum = val, np.zeros_like(val), wgt
                    continue
                val -= first
                val *= wgt[..., None]
                acc += val
                wsum = wsum + wgt
        acc /= wsum[..., None]
        np.add(first, acc, out=out[slot, r0:r1])

    run_blocks(work, _face_blocks(n, faces), threads or default_threads())


def _box_reduce_latlong(image: np.ndarray, f: int) -> np.ndarray:
    """Merge f x f texels of a lat-long image into one, weighting rows by solid angle.

    Exact integration: the result is the solid-angle weighted mean of the source
    over each merged texel. Works through row blocks (float64 only per block).
    """
    h, w, c = image.shape
    hr, wr = h // f, w // f
    wrow = latlong_row_weights(h)
    out = np.empty((hr, wr, c), np.float32)
    for r in range(hr):
        block = image[r * f:(r + 1) * f].reshape(f, wr, f, c).astype(np.float64)
        wts = wrow[r * f:(r + 1) * f]
        ref = block[:1, :, :1]
        dev = ((block - ref) * wts[:, None, None, None]).sum(axis=(0, 2)) / (wts.sum() * f)
        out[r] = ref[0, :, 0] + dev
    return out


def area_plan(src_w: int, src_h: int, n: int) -> tuple[int, int]:
    """(reduction factor f, taps per axis k) of the area filter for a source and face size.

    ``f`` is the largest divisor of both source sizes not above ``ratio / 8``
    (ratio = source texels per face texel at the equator, ``W / 4 / N``), so
    that 8 to 16 reduced texels span a face texel; ``k = ceil(ratio / f)``
    taps per axis then sample the reduced source at least once per texel.
    """
    ratio = (src_w / 4.0) / n
    f = max(1, int(ratio // 8))
    while f > 1 and (src_h % f or src_w % f):
        f -= 1
    k = int(min(16, max(2, math.ceil(ratio / f))))
    return f, k


def _area_source(image: np.ndarray, n: int, longitude: str, rotate: float
                 ) -> tuple[LatLongSampler, dict]:
    """The sampler the area filter taps, and what it ran.

    The source is first box-reduced by an integer factor ``f`` (an exact
    solid-angle weighted mean over each merged block), then each face texel
    is integrated by ``k x k`` stratified bilinear taps of the reduced source,
    weighted by the solid angle each tap stands for, with taps no further
    apart than a reduced source texel (see :func:`area_plan`). Downsampling
    thus neither aliases (the reduction averages everything) nor misses
    source texels (the taps are dense enough).
    """
    h, w, _ = image.shape
    f, k = area_plan(w, h, n)
    src = _box_reduce_latlong(image, f) if f > 1 else image
    return LatLongSampler(src, longitude, rotate), {"area_reduce": f, "samples": k}


def _plan(image, size: int, longitude: str, rotate: float, filter: str,
          samples: int | None) -> tuple[LatLongSampler, dict]:
    """Checks, the filter chosen, and the sampler its taps read (see :func:`latlong_to_cube`)."""
    sampler = None
    if isinstance(image, LatLongSampler):   # handed over: its padded copy is the source
        sampler, image = image, None
        if (sampler.longitude, sampler.rotate) != (longitude, rotate):
            raise UsageError("the sampler was made for another longitude or rotation")
        h, w = sampler.h, sampler.w
    else:
        image = np.asarray(image, np.float32)
        if image.ndim == 2:
            image = image[:, :, None]
        h, w, _ = image.shape
    check_latlong_shape(h, w)
    chosen, auto_samples = auto_filter(w, size) if filter == "auto" else (filter, 0)
    if chosen == "supersample":
        samples = samples or auto_samples or 4
    ran = {"filter": chosen, "samples": samples if chosen == "supersample" else 1}
    if chosen == "area":
        f, k = area_plan(w, h, size)
        if f == 1 and sampler is not None:    # no reduction: tap the handed-over source
            ran.update({"area_reduce": 1, "samples": k})
        else:
            sampler, more = _area_source(image if image is not None else sampler.image, size,
                                         longitude, rotate)
            ran.update(more)
    elif sampler is None:
        sampler = LatLongSampler(image, longitude, rotate)
    return sampler, ran


def latlong_to_cube(image: np.ndarray, size: int, *, longitude: Longitude = DEFAULT_LONGITUDE,
                    rotate: float = 0.0, filter: Filter = "auto", samples: int | None = None,
                    threads: int | None = None) -> tuple[np.ndarray, dict]:
    """Six faces ``(6, N, N, C)`` float32 from a lat-long image ``(H, W, C)`` float32 (or a
    :class:`LatLongSampler` made from one with the same longitude and rotation: a caller
    that hands over a sampler and drops its image holds one copy of the source, not two).

    ``filter``: ``bilinear`` (one tap at each texel centre), ``supersample``
    (``samples x samples`` stratified taps per texel, default 4),
    ``area`` (the source integrated over each texel's solid angle; meant for
    sources finer than the faces) or ``auto`` (see :func:`auto_filter`).
    The input must be finite (see :func:`bakery.ops.fill.fill_nonfinite`).
    Returns the faces and what ran: ``{"filter", "samples"}`` (taps per axis)
    and for ``area`` the source reduction factor ``area_reduce``.
    """
    sampler, ran = _plan(image, size, longitude, rotate, filter, samples)
    out = np.empty((6, size, size, sampler.c), np.float32)
    _bilinear_faces(sampler, size, ran["samples"], out, threads, tuple(range(6)))
    return out, ran


def latlong_to_cube_faces(image: np.ndarray, size: int, *,
                          longitude: Longitude = DEFAULT_LONGITUDE, rotate: float = 0.0,
                          filter: Filter = "auto", samples: int | None = None,
                          threads: int | None = None
                          ) -> tuple[dict, Iterator[np.ndarray]]:
    """:func:`latlong_to_cube` a face at a time: what runs, and the six faces ``(N, N, C)``
    float32 in the face table's order, each made when asked for and identical to that face
    of the whole cube. A caller that stores each face as it comes (say in the file's sample
    type) never holds six float32 faces at once."""
    sampler, ran = _plan(image, size, longitude, rotate, filter, samples)
    def faces() -> Iterator[np.ndarray]:
        for face in range(6):
            out = np.empty((1, size, size, sampler.c), np.float32)
            _bilinear_faces(sampler, size, ran["samples"], out, threads, (face,))
            yield out[0]

    return ran, faces()
