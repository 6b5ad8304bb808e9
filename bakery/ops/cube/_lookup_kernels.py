"""The numba kernel of seamless cube lookups, compiled once per machine (numba's disk
cache).

Imported only by :mod:`bakery.ops.cube.sampler` inside the functions that sample, never by
``bakery --help``, ``plan`` or ``info``. One entry point, :func:`cube_lookups`, a whole
block of output per call: lookups at given directions, or at the texel grid of rows of a
lat-long image (cube to lat-long, ``k x k`` lookups per texel). The source is the padded
float32 buffer of :class:`~bakery.ops.cube.sampler.CubeSampler`; a lookup is float32
arithmetic, a lat-long texel's weighted mean float64. Results do not depend on how the
output is cut into blocks, so they are the same at any thread count.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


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
