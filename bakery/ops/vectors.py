"""Unit vectors and the angles between them: the one normaliser of bakery's ops.

Vectors are the last axis of an array ``(..., 3)`` (a normal, a direction, a tangent), in
whatever units they come (only their direction is kept). Angles are in degrees.

Float64 vectors are normalised in float64 (mesh geometry); every other type is
normalised in float32 (texels, rays), the sample type of bakery's maps.
"""

from __future__ import annotations

import math

import numpy as np

#: The default shortest length (in the vectors' own units) that still has a direction.
MIN_LENGTH = 1e-12
#: Vectors normalised at a time: bounds the temporaries of :func:`unit_vectors` (some 20
#: bytes a float32 vector, 40 a float64 one).
_BLOCK_VECTORS = 1 << 20


def unit_vectors(vectors, fallback=(0.0, 0.0, 1.0), *, min_length: float = MIN_LENGTH,
                 in_place: bool = False) -> np.ndarray:
    """``v / |v|`` along the last axis of ``vectors`` ``(..., 3)``; a vector whose length is
    not above ``min_length``, or is not finite (NaN or Inf components, or a sum of squares
    beyond the type's range), becomes ``fallback``.

    The length is ``sqrt(x^2 + y^2 + z^2)``, summed in that order, in float64 for float64
    input (and the result is float64) and in float32 for anything else (the input is
    converted first; the result is float32). ``min_length`` is in the vectors' units:
    :data:`MIN_LENGTH` by default; mesh geometry in float64 passes 1e-300 (any length
    float64 can represent) and the ray bakes 1e-20.

    ``in_place`` (float32 or float64 input of that type): the result overwrites
    ``vectors`` and is returned. Work goes a block of vectors along the first axis at a
    time, so temporaries stay small whatever the array's size.
    """
    v = np.asarray(vectors)
    dtype = np.float64 if v.dtype == np.float64 else np.float32
    if in_place and v.dtype == dtype and v is vectors:
        out = v
    else:
        v = v.astype(dtype, copy=False)
        out = np.empty(v.shape, dtype)
    fill = np.asarray(fallback, dtype)
    limit = dtype(min_length)
    if v.ndim < 2:                          # one vector
        _normalise_block(v[None], out[None], fill, limit)
        return out
    per_row = math.prod(v.shape[1:-1])         # vectors in one step along the first axis
    rows = max(1, _BLOCK_VECTORS // per_row)
    for r0 in range(0, v.shape[0], rows):
        _normalise_block(v[r0:r0 + rows], out[r0:r0 + rows], fill, limit)
    return out


def _normalise_block(v: np.ndarray, out: np.ndarray, fill: np.ndarray, limit) -> None:
    with np.errstate(over="ignore"):         # a length beyond the type's range: the fallback
        length = np.sqrt(np.add.reduce(v * v, axis=-1))
    ok = (length > limit) & (length < np.inf)
    length[~ok] = 1
    np.divide(v, length[..., None], out=out)
    if not ok.all():
        out[~ok] = fill


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees, in [0, 180], between corresponding vectors of ``(..., 3)`` arrays
    of any length (float32).

    Uses atan2(|a x b|, a . b), accurate for tiny angles, unlike acos.
    """
    a = np.asarray(a, np.float32)
    b = np.asarray(b, np.float32)
    cross = np.cross(a, b)
    dot = np.einsum("...i,...i->...", a, b)
    return np.degrees(np.arctan2(np.linalg.norm(cross, axis=-1), dot)).astype(np.float32)


def unit_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in degrees, in [0, 180], between corresponding *unit* vectors of ``(..., 3)``
    arrays: 2 asin(|a - b| / 2) (float32).

    Cheaper than :func:`angle_deg` and as accurate for small angles; vectors off unit
    length give a wrong angle.
    """
    d = np.asarray(a, np.float32) - np.asarray(b, np.float32)
    chord = np.sqrt(np.einsum("...i,...i->...", d, d))
    chord *= np.float32(0.5)
    np.minimum(chord, np.float32(1.0), out=chord)
    return np.degrees(np.float32(2.0) * np.arcsin(chord))
