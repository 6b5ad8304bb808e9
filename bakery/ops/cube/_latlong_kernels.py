"""The numba kernels of lat-long to cube conversion, compiled once per machine (numba's
disk cache).

Imported only by :mod:`bakery.ops.cube.from_latlong` inside the functions that bake, never
by ``bakery --help``, ``plan`` or ``info``. Two entry points, each a whole block of output
per call (a process loads two compiled functions and runs no chain of small calls):

* :func:`latlong_faces`: rows of one cube face from a lat-long source, ``k x k``
  stratified bilinear taps per texel (``k = 1``: the centre; the bilinear, supersample
  and area filters);
* :func:`box_reduce`: rows of a lat-long image merged ``f x f`` (the area filter's exact
  reduction).

Sources are the padded buffers of :class:`~bakery.ops.cube.latlong.LatLongSampler`:
float32, or a float16 buffer viewed as uint16 and widened exactly through a 65,536-entry
table. Geometry and lerps run in float64 (``a + t (b - a)``, so a constant source gives
exactly constant faces); every result is stored as float32. No kernel depends on how the
output is cut into blocks, so results are the same at any thread count. Longitudes are
given by their code in :data:`bakery.ops.cube.latlong.LONGITUDE_CODES`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

_INV_PI = 1.0 / math.pi
_INV_TWO_PI = 1.0 / (2.0 * math.pi)


def _widen(value, table):
    """A source value as float64: float32 as it is, uint16 (float16 bits) by ``table``."""
    raise NotImplementedError     # compiled through the overload below only


@overload(_widen, inline="always")
def _widen_impl(value, table):
    if isinstance(value, types.Integer):
        return lambda value, table: np.float64(table[value])
    return lambda value, table: np.float64(value)


@njit(nogil=True, inline="always")
def _face_direction(face, sc, tc):
    """The unnormalised direction of face coordinates (sc, tc) (docs/conventions.md 6)."""
    if face == 0:
        return 1.0, -tc, -sc
    if face == 1:
        return -1.0, -tc, sc
    if face == 2:
        return sc, 1.0, tc
    if face == 3:
        return sc, -1.0, -tc
    if face == 4:
        return sc, -tc, 1.0
    return -sc, -tc, -1.0


@njit(nogil=True, inline="always")
def _longitude(x, z, lon, cos_r, sin_r):
    """u in [0, 1) of a direction's (x, z), turned back by the rotation (cos, sin of
    -rotate) first, by the convention of code ``lon`` (unity 0, gltf 1, openexr 2, cmft 3)."""
    if sin_r == 0.0 and cos_r == 1.0:      # no rotation: the direction as it is
        xr, zr = x, z
    else:
        xr = cos_r * x + sin_r * z
        zr = -sin_r * x + cos_r * z
    if lon == 0:
        u = 0.5 - math.atan2(zr, xr) * _INV_TWO_PI
    elif lon == 1:
        u = 0.5 + math.atan2(zr, xr) * _INV_TWO_PI
    elif lon == 2:
        u = 0.5 - math.atan2(xr, zr) * _INV_TWO_PI
    else:
        u = 0.5 + math.atan2(xr, zr) * _INV_TWO_PI
    u = u - math.floor(u)
    return u if u < 1.0 else 0.0


@njit(nogil=True, inline="always")
def _column(u, w):
    """Left column of the pair around u (the right one is +1: the wrap column), weight."""
    x = u * w - 0.5
    x0 = math.floor(x)
    fx = x - x0
    col = int(x0) % w
    return col, fx


@njit(nogil=True, inline="always")
def _rows(v, h, stride):
    """Flat offsets of the padded rows around v_img (row 0 the north pole, H + 1 the
    south pole), and the weight between them."""
    y = v * h - 0.5
    if y < 0.0:                       # between the north pole row and the first row
        fy = 2.0 * (y + 0.5)
        y0, y1 = 0, 1
    elif y > h - 1:                   # between the last row and the south pole row
        fy = 2.0 * (y - (h - 1))
        y0, y1 = h, h + 1
    else:
        f = math.floor(y)
        fy = y - f
        y0 = int(f) + 1
        y1 = min(y0 + 1, h)
    fy = min(max(fy, 0.0), 1.0)
    return y0 * stride, y1 * stride, fy


@njit(nogil=True, inline="always")
def _lerp(flat, table, i0, i1, fx, fy, ch):
    """Bilinear value of channel ``ch`` between the texels i0, i0 + 1 (upper row) and
    i1, i1 + 1 (lower row) of a padded buffer."""
    a = _widen(flat[i0, ch], table)
    b = _widen(flat[i0 + 1, ch], table)
    c = _widen(flat[i1, ch], table)
    d = _widen(flat[i1 + 1, ch], table)
    top = a + fx * (b - a)
    bottom = c + fx * (d - c)
    return top + fy * (bottom - top)


@njit(nogil=True, inline="always")
def _face_tap(face, sc, tc, col, fx, side, h, w, lon, cos_r, sin_r):
    """The taps of face coordinates (sc, tc): upper and lower flat offsets, weights fx
    and fy, and ``1 + sc^2 + tc^2``. On a side face (``side``) the column taps ``col``,
    ``fx`` are given (they depend on the column only); elsewhere they are computed."""
    dx, dy, dz = _face_direction(face, sc, tc)
    rr = 1.0 + sc * sc + tc * tc
    cy = min(max(dy / math.sqrt(rr), -1.0), 1.0)
    stride = w + 1
    row0, row1, fy = _rows(math.acos(cy) * _INV_PI, h, stride)
    if not side:
        col, fx = _column(_longitude(dx, dz, lon, cos_r, sin_r), w)
    return row0 + col, row1 + col, fx, fy, rr


@njit(cache=True, nogil=True)
def latlong_faces(flat, table, h, w, face, n, r0, offsets, lon, cos_r, sin_r, out):
    """Rows ``r0 .. r0 + len(out) - 1`` of cube face ``face`` (``n x n``) into ``out``
    ``(rows, n, C)`` float32, from the padded lat-long buffer ``flat`` of an ``h x w``
    source (see :class:`~bakery.ops.cube.latlong.LatLongSampler`).

    Each texel takes ``k x k`` bilinear taps at the face coordinates
    ``2 (i + offsets[j]) / n - 1``, weighted by the solid angle each stands for,
    ``(1 + sc^2 + tc^2)^(-3/2)``: the result is the first tap plus the weighted mean
    of the others' deviations from it (float64), so a constant source gives exactly
    constant faces. ``k = 1``: the one tap at the centre, as it is.
    """
    k = offsets.shape[0]
    c = out.shape[2]
    first = np.empty(c, np.float64)
    acc = np.empty(c, np.float64)
    side = face == 0 or face == 1 or face == 4 or face == 5
    # on the side faces the longitude depends on the column only (y does not enter
    # atan2, and the rotation is about +Y): one atan2 per column tap
    cols = np.zeros(n * k, np.int64)
    fxs = np.zeros(n * k, np.float64)
    if side:
        for x in range(n):
            for j in range(k):
                sc = 2.0 * (x + offsets[j]) / n - 1.0
                dx, _, dz = _face_direction(face, sc, 0.0)
                cols[x * k + j], fxs[x * k + j] = _column(_longitude(dx, dz, lon, cos_r, sin_r),
                                                          w)
    for r in range(out.shape[0]):
        y = r0 + r
        if k == 1:
            tc = 2.0 * (y + offsets[0]) / n - 1.0
            for x in range(n):
                sc = 2.0 * (x + offsets[0]) / n - 1.0
                i0, i1, fx, fy, _ = _face_tap(face, sc, tc, cols[x], fxs[x], side, h, w, lon,
                                              cos_r, sin_r)
                if c == 3:      # the common case, unrolled
                    out[r, x, 0] = _lerp(flat, table, i0, i1, fx, fy, 0)
                    out[r, x, 1] = _lerp(flat, table, i0, i1, fx, fy, 1)
                    out[r, x, 2] = _lerp(flat, table, i0, i1, fx, fy, 2)
                    continue
                for ch in range(c):
                    out[r, x, ch] = _lerp(flat, table, i0, i1, fx, fy, ch)
            continue
        for x in range(n):
            wsum = 0.0
            for ch in range(c):
                acc[ch] = 0.0
            for jy in range(k):
                tc = 2.0 * (y + offsets[jy]) / n - 1.0
                for jx in range(k):
                    sc = 2.0 * (x + offsets[jx]) / n - 1.0
                    i0, i1, fx, fy, rr = _face_tap(face, sc, tc, cols[x * k + jx],
                                                   fxs[x * k + jx], side, h, w, lon, cos_r,
                                                   sin_r)
                    wgt = 1.0 / (rr * math.sqrt(rr))
                    wsum += wgt
                    if jx == 0 and jy == 0:
                        for ch in range(c):
                            first[ch] = _lerp(flat, table, i0, i1, fx, fy, ch)
                        continue
                    for ch in range(c):
                        acc[ch] += wgt * (_lerp(flat, table, i0, i1, fx, fy, ch) - first[ch])
            for ch in range(c):
                out[r, x, ch] = first[ch] + acc[ch] / wsum


@njit(cache=True, nogil=True)
def box_reduce(flat, table, stride, first_row, w, f, wrow, r0, r1, dst):
    """Rows ``r0 .. r1 - 1`` of the ``f x f`` reduction of a ``w`` wide lat-long image into
    the padded buffer ``dst`` of the reduced ``(h / f) x (w / f)`` image (see
    :class:`~bakery.ops.cube.latlong.LatLongSampler`). Source row ``y`` starts at
    ``flat[(y + first_row) * stride]`` (a sampler's padded buffer: ``first_row`` 1,
    ``stride`` w + 1; a plain image: 0 and w). Each reduced texel is the mean of its
    ``f x f`` source texels weighted by the rows' solid angles ``wrow`` (float64), as
    its first texel plus the weighted mean of the deviations from it (constants stay
    exact)."""
    wr = w // f
    dstride = wr + 1
    c = dst.shape[1]
    acc = np.empty(c, np.float64)
    for r in range(r0, r1):
        wts = 0.0
        for i in range(f):
            wts += wrow[r * f + i]
        scale = 1.0 / (wts * f)
        for X in range(wr):
            ref = (r * f + first_row) * stride + X * f
            for ch in range(c):
                acc[ch] = 0.0
            for i in range(f):
                base = (r * f + i + first_row) * stride + X * f
                wi = wrow[r * f + i]
                for j in range(f):
                    for ch in range(c):
                        acc[ch] += wi * (_widen(flat[base + j, ch], table)
                                         - _widen(flat[ref, ch], table))
            o = (r + 1) * dstride + X
            for ch in range(c):
                dst[o, ch] = _widen(flat[ref, ch], table) + acc[ch] * scale
