"""Per-channel statistics of float images, counting non-finite values."""

from __future__ import annotations

import numpy as np


def channel_stats(pixels: np.ndarray, names: tuple[str, ...] | None = None) -> dict:
    """Min, max and mean of the finite values of each channel of ``(H, W, C)`` pixels.

    Returns ``{"channel_stats": [{name, min, max, mean, nan, inf}], "nan_texels",
    "inf_texels"}``; a texel counts as NaN (Inf) when any channel is NaN (Inf).
    Means accumulate in float64 without a float64 copy of the image.
    """
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    h, w, c = pixels.shape
    names = names or tuple(f"ch{i}" for i in range(c))
    channels = []
    nan_any = np.zeros((h, w), bool)
    inf_any = np.zeros((h, w), bool)
    for i in range(c):
        ch = pixels[:, :, i]
        nan = np.isnan(ch)
        inf = np.isinf(ch)
        nan_any |= nan
        inf_any |= inf
        finite = ch[~(nan | inf)]
        if finite.size:
            lo, hi = float(finite.min()), float(finite.max())
            mean = float(finite.mean(dtype=np.float64))
        else:
            lo = hi = mean = None
        channels.append({"name": names[i], "min": lo, "max": hi, "mean": mean,
                         "nan": int(nan.sum()), "inf": int(inf.sum())})
    return {"channel_stats": channels, "nan_texels": int(nan_any.sum()),
            "inf_texels": int(inf_any.sum())}
