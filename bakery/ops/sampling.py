"""Bilinear texture lookups at UVs (texel centres at u = (x + 0.5) / W, v = 1 - (y + 0.5) / H)."""

from __future__ import annotations

import numpy as np


def bilinear_uv(image: np.ndarray, u: np.ndarray, v: np.ndarray, border: str = "clamp"
                ) -> np.ndarray:
    """Values of ``image`` ``(H, W)`` or ``(H, W, C)`` at UVs, bilinear between texel centres.

    ``border``: ``clamp`` (to the outermost texel centres) or ``wrap`` (tiling).
    Returns float64 for 2D images (heights: the taps are widened after the
    gather, never the whole image), float32 otherwise.
    """
    h, w = image.shape[:2]
    x = np.asarray(u, np.float64) * w - 0.5
    y = (1.0 - np.asarray(v, np.float64)) * h - 0.5
    if border == "wrap":
        x0, y0 = np.floor(x), np.floor(y)
        fx, fy = x - x0, y - y0
        x0 = x0.astype(np.int64) % w
        y0 = y0.astype(np.int64) % h
        x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    else:
        x, y = np.clip(x, 0, w - 1), np.clip(y, 0, h - 1)
        x0, y0 = np.floor(x).astype(np.int64), np.floor(y).astype(np.int64)
        fx, fy = x - x0, y - y0
        x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    if image.ndim == 3:
        fx, fy = fx[..., None].astype(np.float32), fy[..., None].astype(np.float32)

        def tap(yy, xx):
            return image[yy, xx]
    else:
        def tap(yy, xx):  # gather first, then widen: no float64 copy of the image
            return image[yy, xx].astype(np.float64)
    a, b = tap(y0, x0), tap(y0, x1)
    top = a + fx * (b - a)
    a, b = tap(y1, x0), tap(y1, x1)
    bot = a + fx * (b - a)
    return top + fy * (bot - top)
