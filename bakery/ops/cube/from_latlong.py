"""Lat-long panoramas to cube maps: the bilinear, supersample, area and auto filters.

The faces are sampled from a :class:`~bakery.ops.cube.latlong.LatLongSampler`'s padded
buffer (bilinear, seamless in longitude, pole-safe) by the compiled kernel
:func:`bakery.ops.cube._latlong_kernels.latlong_faces`, a block of face rows per call on the
cores (:func:`bakery.ops.parallel.run_blocks`); ``area`` integrates the source over
each cube texel's solid angle after an exact box reduction
(:func:`~bakery.ops.cube._latlong_kernels.box_reduce`). Geometry and lerps run in float64 with
lerps of the form ``a + t (b - a)``, so a constant environment gives exactly constant
faces; the faces are stored as float32.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np

from bakery.errors import UsageError
from bakery.ops.cube.latlong import (
    DEFAULT_LONGITUDE,
    LONGITUDE_CODES,
    LatLongSampler,
    check_latlong_shape,
    latlong_row_weights,
)
from bakery.ops.parallel import default_threads, run_blocks
from bakery.values import Filter, Longitude

#: face texels per block of work (a call of the kernel): 65,536 is 64 rows of a 1024^2
#: face, 96 blocks for a cube of that size, enough to balance the threads
_BLOCK_TEXELS = 1 << 16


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
    rows = max(1, _BLOCK_TEXELS // n)
    return [(slot, f, r0, min(n, r0 + rows)) for slot, f in enumerate(faces)
            for r0 in range(0, n, rows)]


def _rotation(rotate: float) -> tuple[float, float]:
    """cos and sin of ``-rotate`` (degrees): a direction is turned back before the lookup."""
    if not rotate:
        return 1.0, 0.0
    t = math.radians(-float(rotate))
    return math.cos(t), math.sin(t)


def _bilinear_faces(sampler: LatLongSampler, n: int, samples: int, out: np.ndarray,
                    threads: int | None, faces: tuple[int, ...]) -> None:
    """Each face texel from ``samples x samples`` stratified bilinear taps (1: the centre),
    into ``out[slot]`` for each face of ``faces``.

    Taps sit on a regular grid inside the texel, at ``(i + (j + 0.5) / samples)`` texels,
    and are weighted by the solid angle they stand for, ``(1 + sc^2 + tc^2)^(-3/2)``; the
    weighted mean is the first tap plus the weighted mean of the others' deviations from
    it, so a constant environment stays exactly constant. ``threads`` None: every core.
    """
    from bakery.ops.cube._latlong_kernels import latlong_faces

    flat, table = sampler.kernel_buffer()
    offsets = (np.arange(samples, dtype=np.float64) + 0.5) / samples
    lon = LONGITUDE_CODES[sampler.longitude]
    cos_r, sin_r = _rotation(sampler.rotate)
    h, w = sampler.h, sampler.w

    def work(block):
        slot, face, r0, r1 = block
        latlong_faces(flat, table, h, w, face, n, r0, offsets, lon, cos_r, sin_r,
                      out[slot, r0:r1])

    run_blocks(work, _face_blocks(n, faces), threads or default_threads())


def _box_reduce_latlong(image, f: int, threads: int | None) -> LatLongSampler:
    """A float32 sampler of the lat-long source (an ``(H, W, C)`` image or a
    :class:`LatLongSampler`) with f x f texels merged into one, rows weighted by solid
    angle: exact integration, each merged texel the solid-angle weighted mean of the
    source over it (float64 sums per texel)."""
    from bakery.ops.cube._latlong_kernels import box_reduce

    if isinstance(image, LatLongSampler):
        (flat, table), stride, first_row = image.kernel_buffer(), image.w + 1, 1
        h, w, c = image.h, image.w, image.c
    else:
        h, w, c = image.shape
        flat, table = np.ascontiguousarray(image).reshape(-1, c), np.empty(0, np.float32)
        stride, first_row = w, 0
    reduced = LatLongSampler.allocate(h // f, w // f, c)
    wrow = latlong_row_weights(h)
    rows = max(1, _BLOCK_TEXELS // max(1, w // f))
    blocks = [(r0, min(h // f, r0 + rows)) for r0 in range(0, h // f, rows)]

    def work(block):
        box_reduce(flat, table, stride, first_row, w, f, wrow, block[0], block[1],
                   reduced.flat)

    run_blocks(work, blocks, threads or default_threads())
    reduced.finish()
    return reduced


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


def _area_source(image, n: int, longitude: str, rotate: float, threads: int | None
                 ) -> tuple[LatLongSampler, dict]:
    """The sampler the area filter taps (``image``: an ``(H, W, C)`` float32 image or a
    :class:`LatLongSampler`), and what it ran.

    The source is first box-reduced by an integer factor ``f`` (an exact
    solid-angle weighted mean over each merged block), then each face texel
    is integrated by ``k x k`` stratified bilinear taps of the reduced source,
    weighted by the solid angle each tap stands for, with taps no further
    apart than a reduced source texel (see :func:`area_plan`). Downsampling
    thus neither aliases (the reduction averages everything) nor misses
    source texels (the taps are dense enough).
    """
    h, w = (image.h, image.w) if isinstance(image, LatLongSampler) else image.shape[:2]
    f, k = area_plan(w, h, n)
    if f > 1:
        src = _box_reduce_latlong(image, f, threads)
        src.longitude, src.rotate = longitude, rotate
    elif isinstance(image, LatLongSampler):
        src = image
    else:
        src = LatLongSampler(image, longitude, rotate)
    return src, {"area_reduce": f, "samples": k}


def _plan(image, size: int, longitude: str, rotate: float, filter: str,
          samples: int | None, threads: int | None) -> tuple[LatLongSampler, dict]:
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
        sampler, more = _area_source(sampler if sampler is not None else image, size,
                                     longitude, rotate, threads)
        ran.update(more)
    elif sampler is None:
        sampler = LatLongSampler(image, longitude, rotate)
    return sampler, ran


def kernels_cached() -> bool:
    """Whether numba's disk cache holds the lat-long to cube kernels (else the first
    :func:`load_kernels` of the process, or the first conversion, compiles them)."""
    from bakery.ops import jit
    from bakery.ops.cube import _latlong_kernels

    return jit.cached(_latlong_kernels.latlong_faces, _latlong_kernels.box_reduce)


def load_kernels(h: int, w: int, dtype, size: int, filter: Filter = "auto") -> float:
    """Load from numba's disk cache (the first time on a machine: compile) the kernels that
    :func:`latlong_to_cube` runs for an ``h x w`` source held as ``dtype`` (float32 or
    float16) to faces of ``size`` with ``filter``, by running them once on a 2 x 1 source
    of the same types; seconds spent. A bake calls it on a thread of its own while the
    source is read (importing numba and loading the code are then paid during the read)."""
    start = time.perf_counter()
    chosen = auto_filter(w, size)[0] if filter == "auto" else filter
    tiny = LatLongSampler.allocate(1, 2, 1, dtype)
    tiny.image[...] = 0
    tiny.finish()
    if chosen == "area" and area_plan(w, h, size)[0] > 1:
        tiny = _box_reduce_latlong(tiny, 1, 1)
    _bilinear_faces(tiny, 1, 1, np.empty((1, 1, 1, 1), np.float32), 1, (0,))
    return time.perf_counter() - start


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
    sampler, ran = _plan(image, size, longitude, rotate, filter, samples, threads)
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
    sampler, ran = _plan(image, size, longitude, rotate, filter, samples, threads)
    def faces() -> Iterator[np.ndarray]:
        for face in range(6):
            out = np.empty((1, size, size, sampler.c), np.float32)
            _bilinear_faces(sampler, size, ran["samples"], out, threads, (face,))
            yield out[0]

    return ran, faces()
