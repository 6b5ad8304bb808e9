"""The UV rasteriser's rules written again in numpy, a triangle at a time: the reference the
tests hold :func:`bakery.ops.raster.rasterize` (a numba kernel on the cores) to, and the
baseline ``bakery bench mesh`` times it against. Never used by a bake (slow)."""

from __future__ import annotations

import numpy as np

from bakery.ops.raster import (
    COVER_CENTRE,
    COVER_CONSERVATIVE,
    EDGE_EPS,
    Raster,
    kernel_coords,
)


def numpy_rasterize(uvs: np.ndarray, faces: np.ndarray, width: int, height: int, *,
                    conservative: bool = True) -> Raster:
    """What :func:`bakery.ops.raster.rasterize` returns, computed in numpy."""
    tri = np.full((height, width), -1, np.int32)
    bary = np.zeros((height, width, 3), np.float32)
    kind = np.zeros((height, width), np.int8)
    _numpy_kernel(kernel_coords(uvs, faces, width, height), width, height, conservative,
                  tri, bary, kind)
    return Raster(tri, bary, kind)


def _numpy_kernel(p, width, height, conservative, tri, bary, kind):
    """The same rules as the numba kernel, vectorised per triangle."""
    for f in range(p.shape[0]):
        (x0, y0), (x1, y1), (x2, y2) = p[f]
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if not abs(area) > 1e-12:
            continue
        s = 1.0 if area > 0 else -1.0
        lo_x = max(int(np.floor(min(x0, x1, x2) - 0.5)), 0)
        hi_x = min(int(np.ceil(max(x0, x1, x2) + 0.5)), width - 1)
        lo_y = max(int(np.floor(min(y0, y1, y2) - 0.5)), 0)
        hi_y = min(int(np.ceil(max(y0, y1, y2) + 0.5)), height - 1)
        if lo_x > hi_x or lo_y > hi_y:
            continue
        cy, cx = np.mgrid[lo_y:hi_y + 1, lo_x:hi_x + 1] + 0.5
        a = [(y1 - y2, x2 - x1, x1, y1), (y2 - y0, x0 - x2, x2, y2), (y0 - y1, x1 - x0, x0, y0)]
        e = [ak * (cx - xk) + bk * (cy - yk) for ak, bk, xk, yk in a]
        w0, w1 = e[0] / area, e[1] / area
        w2 = 1.0 - w0 - w1
        ws = np.stack([w0, w1, w2], -1)
        inside = (ws >= -EDGE_EPS).all(-1)
        win_t = tri[lo_y:hi_y + 1, lo_x:hi_x + 1]
        win_b = bary[lo_y:hi_y + 1, lo_x:hi_x + 1]
        win_k = kind[lo_y:hi_y + 1, lo_x:hi_x + 1]
        if conservative:
            half = [0.5 * (abs(ak) + abs(bk)) for ak, bk, _, _ in a]
            over = ~inside & (win_k == 0)
            for ek, hk in zip(e, half, strict=True):
                over &= s * ek + hk >= 0
            c = np.maximum(ws, 0.0)
            tot = c.sum(-1, keepdims=True)
            c = np.where(tot > 0, c / np.where(tot > 0, tot, 1), 1.0 / 3.0)
            win_t[over] = f
            win_b[over] = c[over]
            win_k[over] = COVER_CONSERVATIVE
        win_t[inside] = f
        win_b[inside] = ws[inside]
        win_k[inside] = COVER_CENTRE
