"""What a file of a sample type holds: quantisation to a depth, and signed values stored
unsigned.

Depths are bakery's sample types: ``uint8`` and ``uint16`` (code values ``0 .. 2^n - 1``
for [0, 1], rounded to nearest), ``half`` (IEEE float16) and ``float`` (float32).
Signed values in [-1, 1] (normals) are stored in unsigned formats as ``(v + 1) / 2``
(docs/conventions.md section 3). Everything is computed in float32, as the writers do.
"""

from __future__ import annotations

import numpy as np


def quantise(values: np.ndarray, depth: str) -> np.ndarray:
    """The values a file of ``depth`` will hold for ``values`` (as float32): 8/16-bit
    values clipped to [0, 1] and rounded to the nearest code value, half rounded to
    float16, float kept as float32. For error estimates."""
    if depth in ("uint8", "uint16"):
        top = np.float32(255.0 if depth == "uint8" else 65535.0)
        q = np.clip(values, 0, 1) * top
        np.rint(q, out=q)
        q /= top
        return q
    if depth == "half":
        return values.astype(np.float16).astype(np.float32)
    return values.astype(np.float32, copy=True)


def encode_unsigned(values: np.ndarray) -> np.ndarray:
    """``(v + 1) / 2`` of signed ``values`` in [-1, 1], for unsigned formats (float32;
    quantisation rounds to nearest on write)."""
    enc = values + np.float32(1.0)
    enc *= np.float32(0.5)
    return enc


def decode_unsigned(stored: np.ndarray) -> np.ndarray:
    """Inverse of :func:`encode_unsigned`: ``2 * stored - 1`` (float32)."""
    dec = stored * np.float32(2.0)
    dec -= np.float32(1.0)
    return dec


def quantise_unsigned(values: np.ndarray, depth: str, block: int = 1 << 22) -> np.ndarray:
    """``(v + 1) / 2`` of signed ``values`` ``(H, W, C)`` stored as ``uint8`` or ``uint16``:
    bit for bit what :func:`encode_unsigned` followed by the writer's quantisation gives
    (``(v + 1) * 0.5`` in float32, scaled, clipped, rounded to nearest), ``block`` values
    at a time (a block of rows)."""
    top = np.float32(255.0 if depth == "uint8" else 65535.0)
    out = np.empty(values.shape, np.uint8 if depth == "uint8" else np.uint16)
    rows = max(1, block // max(1, values.shape[1] * values.shape[2]))
    for start in range(0, values.shape[0], rows):
        work = values[start:start + rows] + np.float32(1.0)
        work *= np.float32(0.5)
        work *= top
        np.clip(work, np.float32(0.0), top, out=work)
        np.rint(work, out=work)
        out[start:start + rows] = work
    return out
