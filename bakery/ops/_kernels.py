"""The numba kernels of the UV rasteriser and of per-texel interpolation, compiled once
per machine.

Each runs on one band of rows of a map (:func:`bakery.ops.parallel.run_blocks` runs the
bands on the cores; a texel's arithmetic is the same whichever band holds it). Imported
only by mesh bakes (through :mod:`bakery.ops.raster`), never by texture bakes or
``bakery --help``. ``cache=True`` keeps the compiled machine code on disk (numba's cache
beside this file, or its user-wide cache where this folder is not writable), so a fresh
process does not recompile: numba checks the source's time stamp and recompiles when
it changes.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def raster_kernel(p, width, height, conservative, tri, bary, kind, row0):
    # tri, bary and kind hold the rows row0 .. row0 + tri.shape[0] - 1 of the map (all of it
    # with row0 = 0); each texel's arithmetic is the same whichever band holds it
    n = p.shape[0]
    last = min(height, row0 + tri.shape[0]) - 1
    for f in range(n):
        x0, y0 = p[f, 0, 0], p[f, 0, 1]
        x1, y1 = p[f, 1, 0], p[f, 1, 1]
        x2, y2 = p[f, 2, 0], p[f, 2, 1]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if not (abs(area) > 1e-12):
            continue
        s = 1.0 if area > 0 else -1.0
        inv = 1.0 / area
        lo_x = int(np.floor(min(x0, x1, x2) - 0.5))
        hi_x = int(np.ceil(max(x0, x1, x2) + 0.5))
        lo_y = int(np.floor(min(y0, y1, y2) - 0.5))
        hi_y = int(np.ceil(max(y0, y1, y2) + 0.5))
        lo_x = max(lo_x, 0)
        lo_y = max(lo_y, row0)
        hi_x = min(hi_x, width - 1)
        hi_y = min(hi_y, last)
        if lo_x > hi_x or lo_y > hi_y:
            continue
        # edge functions e_k(c) = a_k cx + b_k cy + c_k, positive inside for s > 0
        a0, b0 = y1 - y2, x2 - x1
        a1, b1 = y2 - y0, x0 - x2
        h0 = 0.5 * (abs(a0) + abs(b0))
        h1 = 0.5 * (abs(a1) + abs(b1))
        a2, b2 = y0 - y1, x1 - x0
        h2 = 0.5 * (abs(a2) + abs(b2))
        for py in range(lo_y, hi_y + 1):
            cy = py + 0.5
            for px in range(lo_x, hi_x + 1):
                cx = px + 0.5
                e0 = a0 * (cx - x1) + b0 * (cy - y1)
                e1 = a1 * (cx - x2) + b1 * (cy - y2)
                e2 = a2 * (cx - x0) + b2 * (cy - y0)
                w0 = e0 * inv
                w1 = e1 * inv
                w2 = 1.0 - w0 - w1
                if w0 >= -1e-7 and w1 >= -1e-7 and w2 >= -1e-7:
                    tri[py - row0, px] = f
                    bary[py - row0, px, 0] = w0
                    bary[py - row0, px, 1] = w1
                    bary[py - row0, px, 2] = w2
                    kind[py - row0, px] = 2
                elif (conservative and kind[py - row0, px] == 0 and s * e0 + h0 >= 0
                      and s * e1 + h1 >= 0 and s * e2 + h2 >= 0):
                    c0 = max(w0, 0.0)
                    c1 = max(w1, 0.0)
                    c2 = max(w2, 0.0)
                    tot = c0 + c1 + c2
                    if tot <= 0:
                        c0 = c1 = c2 = 1.0 / 3.0
                        tot = 1.0
                    tri[py - row0, px] = f
                    bary[py - row0, px, 0] = c0 / tot
                    bary[py - row0, px, 1] = c1 / tot
                    bary[py - row0, px, 2] = c2 / tot
                    kind[py - row0, px] = 1


#: Modes of :func:`texel_kernel`.
VALUES, UNIT, OBJECT_VERTEX, OBJECT_PIXEL, FRAMES_PIXEL = 0, 1, 2, 3, 4


@njit(cache=True, nogil=True)
def texel_kernel(tri, bary, cv, ts, mode, out):
    """Per texel of a band of rows, from its triangle ``tri`` and barycentrics ``bary``
    and the corner values ``cv`` ``(F, 3, D)`` float32 interpolated as
    ``(b0 c0 + b1 c1) + b2 c2`` in float32; background texels (``tri < 0``) get 0.

    ``mode`` VALUES: the D interpolated values. UNIT: the interpolated vector (D = 3)
    normalised (below). OBJECT_VERTEX (D = 9: T, B, N) and OBJECT_PIXEL (D = 7: T, N and
    the handedness w; B = sign(w) (N x T) from the interpolated N and T): the tangent-space
    normal ``ts[y, x]`` taken to object space, ``(nx T + ny B) + nz N``, normalised.
    FRAMES_PIXEL (D = 7): T, B, N as OBJECT_PIXEL builds them, 9 values.

    Normalised: ``v / sqrt((x x + y y) + z z)`` in float32, and (0, 0, 1) where that
    length is not above 1e-12 or not finite (``bakery.ops.vectors.unit_vectors``' rule).
    """
    h, w = tri.shape
    d = cv.shape[2]
    limit = np.float32(1e-12)
    big = np.float32(np.inf)
    v = np.empty(9, np.float32)
    for y in range(h):
        for x in range(w):
            t = tri[y, x]
            if t < 0:
                for k in range(out.shape[2]):
                    out[y, x, k] = 0.0
                continue
            b0, b1, b2 = bary[y, x, 0], bary[y, x, 1], bary[y, x, 2]
            for k in range(d):
                v[k] = b0 * cv[t, 0, k] + b1 * cv[t, 1, k] + b2 * cv[t, 2, k]
            if mode == VALUES:
                for k in range(d):
                    out[y, x, k] = v[k]
                continue
            if mode == OBJECT_PIXEL or mode == FRAMES_PIXEL:
                # T in v[0:3], N in v[3:6], w in v[6]: B = w (N x T) into v[3:6], N to v[6:9]
                sgn = np.float32(-1.0) if v[6] < 0 else np.float32(1.0)
                n0, n1, n2 = v[3], v[4], v[5]
                c0 = n1 * v[2] - n2 * v[1]
                c1 = n2 * v[0] - n0 * v[2]
                c2 = n0 * v[1] - n1 * v[0]
                v[3], v[4], v[5] = sgn * c0, sgn * c1, sgn * c2
                v[6], v[7], v[8] = n0, n1, n2
                if mode == FRAMES_PIXEL:
                    for k in range(9):
                        out[y, x, k] = v[k]
                    continue
            if mode == UNIT:
                o0, o1, o2 = v[0], v[1], v[2]
            else:
                s0, s1, s2 = ts[y, x, 0], ts[y, x, 1], ts[y, x, 2]
                o0 = s0 * v[0] + s1 * v[3] + s2 * v[6]
                o1 = s0 * v[1] + s1 * v[4] + s2 * v[7]
                o2 = s0 * v[2] + s1 * v[5] + s2 * v[8]
            length = np.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
            if length > limit and length < big:
                out[y, x, 0] = o0 / length
                out[y, x, 1] = o1 / length
                out[y, x, 2] = o2 / length
            else:
                out[y, x, 0] = 0.0
                out[y, x, 1] = 0.0
                out[y, x, 2] = 1.0
