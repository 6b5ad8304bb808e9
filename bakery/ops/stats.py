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


def percentile(values: np.ndarray, q: float) -> float:
    """The ``q``-th percentile of ``values`` (flattened), linearly interpolated between
    closest ranks as ``np.percentile``'s default is, from one partition: the same figure
    without ``np.percentile``'s set-up, which cost 20 ms in a fresh process (a report's
    error figures come once per command)."""
    flat = np.asarray(values).reshape(-1)
    if flat.size == 0:
        raise ValueError("the percentile of no values")
    index = (q / 100.0) * (flat.size - 1)
    lo = int(np.floor(index))
    hi = min(lo + 1, flat.size - 1)
    part = np.partition(flat, [lo, hi] if hi != lo else [lo])
    a, b = float(part[lo]), float(part[hi])
    t = index - lo
    return a + (b - a) * t if t < 0.5 else b - (b - a) * (1.0 - t)
