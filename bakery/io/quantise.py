"""The values a file stores for float32 pixels: integer codes, half floats, RGBE.

* Unsigned samples (``uint8``, ``uint16``) are ``round(clip(x, 0, 1) * (2**bits - 1))``,
  rounding half to even (the nearest code value); values outside [0, 1] are clipped and
  counted.
* Half floats clamp finite values beyond +-:data:`HALF_MAX` to +-65504 and count them;
  ``float`` is float32 as given. Non-finite values never reach here: the writers refuse
  them first.
* A Radiance HDR file holds Ward's RGBE (:func:`rgbe_values`).

Counts and warnings go into the caller's :class:`~bakery.io.images.WriteReport`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from bakery.io.images import WriteReport

#: Largest finite half-float value.
HALF_MAX = 65504.0

#: values quantised at a time (a block of rows): bounds the float temporary to 16 MiB
QUANTISE_BLOCK = 1 << 22


def to_stored(pixels: np.ndarray, depth: str, report: WriteReport) -> np.ndarray:
    """Float32 ``pixels`` ``(H, W, C)`` as the sample type a file of ``depth`` stores
    (uint8, uint16, float16, float32), values outside its range clamped and counted in
    ``report`` (no float64 copies). The writers quantise with it; a caller that keeps its
    outputs in that type until it writes them uses it too (the writers take such arrays as
    they are)."""
    if depth == "half" and pixels.dtype == np.float16:   # already the stored halves
        return pixels
    if depth in ("uint8", "uint16"):
        top = np.float32(255.0 if depth == "uint8" else 65535.0)
        # two reductions decide whether anything is outside (the usual case: nothing)
        if pixels.size and (pixels.min() < 0.0 or pixels.max() > 1.0):
            outside = int(np.count_nonzero((pixels < 0.0) | (pixels > 1.0)))
            report.clamped += outside
            report.warnings.append(f"{outside} values outside [0, 1] clipped for {depth}")
        out = np.empty(pixels.shape, np.uint8 if depth == "uint8" else np.uint16)
        rows = max(1, QUANTISE_BLOCK // max(1, pixels.shape[1] * pixels.shape[2]))
        for start in range(0, pixels.shape[0], rows):
            # scale, clip, round a block of rows at a time: the same values as clipping to
            # [0, 1] first, without a full-size float copy
            work = pixels[start:start + rows] * top
            np.clip(work, np.float32(0.0), top, out=work)
            np.rint(work, out=work)
            out[start:start + rows] = work
        return out
    if depth == "half":
        # two reductions decide whether anything is outside (the usual case: nothing)
        outside = pixels.size and (pixels.min() < -HALF_MAX or pixels.max() > HALF_MAX)
        over = int(np.count_nonzero(np.abs(pixels) > HALF_MAX)) if outside else 0
        if over:
            report.clamped += over
            report.warnings.append(f"{over} values beyond +-65504 clamped to the half range")
            pixels = np.clip(pixels, -HALF_MAX, HALF_MAX, dtype=np.float32)
        return pixels.astype(np.float16)
    return np.ascontiguousarray(pixels, dtype=np.float32)


def rgbe_values(pixels: np.ndarray) -> np.ndarray:
    """The values a Radiance HDR file holds for RGB ``pixels`` (float32, ``(..., 3)``):
    Ward's RGBE, one shared exponent per texel from the largest channel, mantissas
    truncated to 8 bits, decoded as ``m * 2^(e - 136)``; exactly what OpenImageIO writes
    and reads back (tested). Channels beyond three are dropped by the format."""
    rgb = np.asarray(pixels, np.float32)[..., :3].astype(np.float64)
    top = rgb.max(axis=-1)
    mantissa, exponent = np.frexp(top)
    shown = top > 1e-32
    scale = np.where(shown, mantissa * 256.0 / np.where(shown, top, 1.0), 0.0)
    codes = np.floor(rgb * scale[..., None])
    step = np.ldexp(1.0, np.where(shown, exponent - 8, 0).astype(np.int32))
    return np.where(shown[..., None], codes * step[..., None], 0.0).astype(np.float32)
