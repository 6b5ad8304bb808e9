"""sRGB transfer functions (IEC 61966-2-1), float32 in and out."""

from __future__ import annotations

import numpy as np


def srgb_to_linear(x: np.ndarray) -> np.ndarray:
    """Decode sRGB-encoded values in [0, 1] to linear light (values outside are clipped)."""
    x = np.clip(np.asarray(x, np.float32), 0.0, 1.0)
    lo = x / np.float32(12.92)
    hi = ((x + np.float32(0.055)) / np.float32(1.055)) ** np.float32(2.4)
    return np.where(x <= np.float32(0.04045), lo, hi).astype(np.float32, copy=False)


def linear_to_srgb(x: np.ndarray) -> np.ndarray:
    """Encode linear light to sRGB in [0, 1] (values outside [0, 1] are clipped first)."""
    x = np.clip(np.asarray(x, np.float32), 0.0, 1.0)
    lo = x * np.float32(12.92)
    hi = np.float32(1.055) * x ** np.float32(1.0 / 2.4) - np.float32(0.055)
    return np.where(x <= np.float32(0.0031308), lo, hi).astype(np.float32, copy=False)
