"""The numba kernels of the cube maps' taps, compiled once per machine (numba's disk cache).

Imported only by the functions that bake cube maps (through :func:`kernels`), never by
``bakery --help``, ``plan`` or ``info``. Three entry points, each a whole block of output
per call (so a process loads three compiled functions and runs no chain of small calls):

* :func:`latlong_faces`: rows of one cube face from a lat-long source, ``k x k``
  stratified bilinear taps per texel (``k = 1``: the centre; the bilinear, supersample
  and area filters);
* :func:`box_reduce`: rows of a lat-long image merged ``f x f`` (the area filter's exact
  reduction);
* :func:`cube_lookups`: seamless bilinear cube lookups, at given directions or at the
  texel grid of rows of a lat-long image (cube to lat-long, ``k x k`` taps per texel).

Sources are the padded buffers of :class:`~bakery.ops.cube.latlong.LatLongSampler` and
:class:`~bakery.ops.cube.sampler.CubeSampler`: float32, or a float16 buffer viewed as
uint16 and widened exactly through a 65,536-entry table. Geometry and lerps run in
float64 (``a + t (b - a)``, so a constant source gives exactly constant results); every
result is stored as float32. No kernel depends on how the output is cut into blocks, so
results are the same at any thread count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, types
from numba.extending import overload

#: longitude conventions by code (the order of :data:`bakery.values.LONGITUDES`'s names):
#: unity, gltf, openexr, cmft
LONGITUDE_CODES = {"unity": 0, "gltf": 1, "openexr": 2, "cmft": 3}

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
    -rotate) first, by the convention ``lon`` (:data:`LONGITUDE_CODES`)."""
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


@njit(nogil=True, inline="always")
def _cube_tap(flat, n, dx, dy, dz, val):
    """Seamless bilinear value of the padded cube ``flat`` (six ``(n + 2)^2`` faces, see
    :class:`~bakery.ops.cube.sampler.CubeSampler`) along (dx, dy, dz), into ``val``.

    float32 arithmetic in the order of docs/conventions.md 6 (the face of the largest
    component, ties to X then Y then Z; a zero vector looks at the centre of +Z)."""
    one = np.float32(1.0)
    x, y, z = np.float32(dx), np.float32(dy), np.float32(dz)
    ax, ay, az = abs(x), abs(y), abs(z)
    if ax >= ay and ax >= az:
        major = ax
        if x >= 0:
            face, s_num, t_num = 0, -z, -y
        else:
            face, s_num, t_num = 1, z, -y
    elif ay >= az:
        major = ay
        if y >= 0:
            face, s_num, t_num = 2, x, z
        else:
            face, s_num, t_num = 3, x, -z
    else:
        major = az
        if z >= 0:
            face, s_num, t_num = 4, x, -y
        else:
            face, s_num, t_num = 5, -x, -y
    if major == 0:
        face, sc, tc = 4, np.float32(0.0), np.float32(0.0)
    else:
        inv = one / major
        sc = min(max(s_num * inv, -one), one)
        tc = min(max(t_num * inv, -one), one)
    half = np.float32(0.5 * n)
    px = (sc + one) * half + np.float32(0.5)      # padded texel coordinates, centred
    py = (tc + one) * half + np.float32(0.5)
    x0 = min(max(math.floor(px), 0), n)
    y0 = min(max(math.floor(py), 0), n)
    fx = min(max(px - np.float32(x0), np.float32(0.0)), one)
    fy = min(max(py - np.float32(y0), np.float32(0.0)), one)
    stride = n + 2
    base = (face * stride + int(y0)) * stride + int(x0)
    for ch in range(val.shape[0]):
        a, b = flat[base, ch], flat[base + 1, ch]
        top = a + fx * (b - a)
        a, b = flat[base + stride, ch], flat[base + stride + 1, ch]
        bottom = a + fx * (b - a)
        val[ch] = top + fy * (bottom - top)


@njit(cache=True, nogil=True)
def cube_lookups(flat, n, directions, width, height, r0, offsets, lon, cos_r, sin_r, out):
    """Seamless bilinear lookups in the padded cube ``flat`` of ``n x n`` faces, into
    ``out`` float32.

    ``directions`` ``(M, 3)`` float32 not empty: one lookup along each, ``out`` ``(M, 1,
    C)``. Empty: rows ``r0 .. r0 + len(out) - 1`` of a ``width x height`` lat-long image
    (longitude ``lon``, turned by the rotation whose cos and sin are ``cos_r``,
    ``sin_r``), ``out`` ``(rows, width, C)``; each texel the ``sin(theta)`` weighted mean
    of ``k x k`` lookups at ``(i + offsets[j])`` texels (float64 sums; ``k = 1``: the
    lookup at the centre, as it is).
    """
    c = out.shape[2]
    val = np.empty(c, np.float32)
    if directions.shape[0]:
        for i in range(directions.shape[0]):
            _cube_tap(flat, n, directions[i, 0], directions[i, 1], directions[i, 2], val)
            for ch in range(c):
                out[i, 0, ch] = val[ch]
        return
    k = offsets.shape[0]
    acc = np.empty(c, np.float64)
    for r in range(out.shape[0]):
        y = r0 + r
        for x in range(width):
            for ch in range(c):
                acc[ch] = 0.0
            wsum = 0.0
            for jy in range(k):
                theta = math.pi * ((y + offsets[jy]) / height)
                st, ct = math.sin(theta), math.cos(theta)
                for jx in range(k):
                    u = (x + offsets[jx]) / width
                    if lon == 0 or lon == 2:
                        phi = 2.0 * math.pi * (0.5 - u)
                    else:
                        phi = 2.0 * math.pi * (u - 0.5)
                    if lon < 2:            # atan2(z, x) = phi
                        px, pz = st * math.cos(phi), st * math.sin(phi)
                    else:                  # atan2(x, z) = phi
                        pz, px = st * math.cos(phi), st * math.sin(phi)
                    # the environment turned by the rotation: +X towards -Z
                    if sin_r == 0.0 and cos_r == 1.0:
                        dx, dz = px, pz
                    else:
                        dx = cos_r * px + sin_r * pz
                        dz = -sin_r * px + cos_r * pz
                    _cube_tap(flat, n, dx, ct, dz, val)
                    if k == 1:
                        continue
                    wsum += st
                    for ch in range(c):
                        acc[ch] += st * val[ch]
            if k == 1:
                for ch in range(c):
                    out[r, x, ch] = val[ch]
            else:
                for ch in range(c):
                    out[r, x, ch] = acc[ch] / wsum if wsum != 0.0 else 0.0
