"""Energy of cube maps: solid-angle means, the filter's energy error, solid-angle mips."""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from bakery.ops.cube.faces import texel_solid_angles
from bakery.ops.cube.latlong import latlong_row_weights


def _row_sums(image: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``sum_x weights[y, x] image[y, x, :]`` per row ``(H, C)``: one batched matrix product
    (BLAS, blocked float32 sums over a row, no temporary image), 15x cheaper than the
    weighted float64 reduction it replaces at the same accuracy (1e-8 relative)."""
    return np.matmul(weights[:, None, :], image)[:, 0, :]


#: rows of a lat-long image summed at a time by :func:`latlong_mean` (float32 temporaries
#: of a block only, whatever the image's own type or layout)
MEAN_BLOCK_VALUES = 1 << 21


def latlong_mean(image: np.ndarray) -> np.ndarray:
    """Solid-angle weighted mean (float64 per channel) of a lat-long image ``(H, W, C)``
    (float32 or float16, contiguous or a view such as a sampler's padded buffer).

    float32 rows that are contiguous in themselves go to one batched matrix product as
    they are (the rows may lie anywhere: a padded view needs no copy); anything else is
    widened a block of rows at a time into one reused buffer."""
    h, w, c = image.shape
    wrow = latlong_row_weights(h)
    item = image.dtype.itemsize
    if image.dtype == np.float32 and image.strides[1:] == (c * item, item):
        ones = np.broadcast_to(np.ones((1, w), np.float32), (h, w))
        row_sums = _row_sums(image, ones).astype(np.float64)
    else:
        rows = max(1, MEAN_BLOCK_VALUES // (w * c))
        ones = np.broadcast_to(np.ones((1, w), np.float32), (min(rows, h), w))
        row_sums = np.empty((h, c), np.float64)
        buffer = np.empty((min(rows, h), w, c), np.float32)
        for y0 in range(0, h, rows):
            block = buffer[:len(image[y0:y0 + rows])]
            np.copyto(block, image[y0:y0 + rows])
            row_sums[y0:y0 + rows] = _row_sums(block, ones[:len(block)])
    return (row_sums / w * wrow[:, None]).sum(axis=0) / wrow.sum()


def face_sum(face: np.ndarray) -> np.ndarray:
    """``sum omega x`` (float64 per channel) over one face ``(N, N, C)``: the solid-angle
    integral :func:`cube_mean` adds up, for callers that make faces one at a time."""
    return _row_sums(np.ascontiguousarray(face, np.float32),
                     _solid_angles32(face.shape[0])).sum(axis=0, dtype=np.float64)


@lru_cache(maxsize=2)
def _solid_angles32(n: int) -> np.ndarray:
    """:func:`texel_solid_angles` as float32, read-only, cached for the faces of a cube."""
    omega = texel_solid_angles(n, np.float32)
    omega.setflags(write=False)
    return omega


def cube_mean(faces: np.ndarray) -> np.ndarray:
    """Solid-angle weighted mean (float64 per channel) of six faces ``(6, N, N, C)``."""
    return sum(face_sum(face) for face in faces) / (4.0 * np.pi)


def energy_error(image: np.ndarray | None, faces: np.ndarray | None, *,
                 source_mean: np.ndarray | None = None,
                 faces_mean: np.ndarray | None = None) -> dict:
    """How far the cube's mean radiance is from the source's (relative, worst channel).

    The solid-angle weighted mean of the faces should equal the sin-weighted
    mean of the lat-long source; the gap estimates the filter's bias.
    ``source_mean`` (:func:`latlong_mean` of the source) stands for ``image``, and
    ``faces_mean`` (:func:`cube_mean`, or the sum of :func:`face_sum` over 4 pi) for ``faces``.
    """
    src = latlong_mean(image) if source_mean is None else source_mean
    cube = cube_mean(faces) if faces_mean is None else faces_mean
    scale = np.maximum(np.abs(src), 1e-300)
    rel = np.abs(cube - src) / scale
    return {"mean_radiance_rel_error": float(rel.max())}


def cube_mips(faces: np.ndarray) -> list[np.ndarray]:
    """Mip levels below ``faces`` ``(6, N, N, C)`` down to 1 x 1, each texel the mean of its
    box footprint on the finer level weighted by exact solid angle.

    Level sizes follow :mod:`bakery.ops.mips` (``max(1, N >> i)``, as KTX2, DDS and
    graphics APIs do). An even ``N`` averages 2 x 2 texels; an odd ``N = 2 m + 1`` covers
    the face with ``m`` texels of ``N / m`` finer texels each, so the texels of the middle
    row and column are shared between two coarser texels by the solid angle of each part.
    The weights are the exact solid angles of the finer texels (or of their parts), so the
    solid-angle weighted mean of every level equals that of level 0.
    """
    levels = []
    level = faces
    while level.shape[1] > 1:
        n = level.shape[1]
        level = _cube_down_even(level) if n % 2 == 0 else _cube_down_odd(level)
        levels.append(level)
    return levels


def _cube_down_even(level: np.ndarray) -> np.ndarray:
    n = level.shape[1]
    m = n // 2
    omega = texel_solid_angles(n)
    wgt = omega.reshape(m, 2, m, 2)
    wsum = wgt.sum(axis=(1, 3))
    nxt = np.empty((6, m, m, level.shape[3]), np.float32)
    for f in range(6):
        block = level[f].reshape(m, 2, m, 2, -1)
        ref = block[:, :1, :, :1]  # deviations from one texel: constants stay exact
        dev = ((block - ref) * wgt[..., None]).sum(axis=(1, 3)) / wsum[..., None]
        nxt[f] = ref[:, 0, :, 0] + dev
    return nxt


#: refined cells (float64 values) summed at a time by :func:`_cube_down_odd`
_ODD_BLOCK_VALUES = 1 << 22


def _cube_down_odd(level: np.ndarray) -> np.ndarray:
    """The next level of an odd face size: the face cut into the cells where finer and
    coarser texels overlap (:func:`bakery.ops.mips.footprint_cells`), each cell weighted by
    its exact solid angle, summed per coarser texel in float64."""
    from bakery.ops.mips import footprint_cells

    n, c = level.shape[1], level.shape[3]
    edges, fine, coarse = footprint_cells(n)
    m = int(coarse[-1]) + 1
    e = 2.0 * edges - 1.0
    corner = np.arctan2(e[:, None] * e[None, :], np.sqrt(e[:, None] ** 2 + e[None, :] ** 2 + 1.0))
    cell = corner[1:, 1:] - corner[1:, :-1] - corner[:-1, 1:] + corner[:-1, :-1]   # (K, K)
    starts = np.flatnonzero(np.diff(coarse, prepend=-1))
    wsum = np.add.reduceat(np.add.reduceat(cell, starts, axis=0), starts, axis=1)
    k = len(fine)
    rows = max(1, _ODD_BLOCK_VALUES // max(1, 3 * k * c))      # coarser rows at a time
    bounds = list(starts) + [k]
    nxt = np.empty((6, m, m, c), np.float32)
    for f in range(6):
        face = level[f]
        for j0 in range(0, m, rows):
            j1 = min(m, j0 + rows)
            p0, p1 = bounds[j0], bounds[j1]
            values = face[fine[p0:p1]][:, fine].astype(np.float64)          # (P, K, C)
            values *= cell[p0:p1, :, None]
            sums = np.add.reduceat(np.add.reduceat(values, starts[j0:j1] - p0, axis=0),
                                   starts, axis=1)
            nxt[f, j0:j1] = sums / wsum[j0:j1, :, None]
    return nxt
