"""The one rule for non-finite input texels: take the value of the nearest finite texel."""

from __future__ import annotations

import numpy as np

from bakery.errors import BakeError


def fill_nonfinite(pixels: np.ndarray) -> tuple[np.ndarray, int]:
    """Replace texels holding NaN or +-Inf by their nearest fully finite texel.

    ``pixels`` is ``(H, W)`` or ``(H, W, C)``; a texel is non-finite when any
    channel is. Distance is Euclidean in texels and does not wrap; ties are
    broken by scipy's deterministic order. Returns ``(filled, count)``; the
    input is returned unchanged (not copied) when every texel is finite. A map
    with no finite texel is refused with :class:`BakeError`.
    """
    if pixels.size and np.isfinite(pixels.min()) and np.isfinite(pixels.max()):
        return pixels, 0   # two reductions (NaN propagates through min): 10x cheaper
    finite = np.isfinite(pixels)
    if pixels.ndim == 3:
        finite = finite.all(axis=2)
    bad = ~finite
    count = int(np.count_nonzero(bad))
    if not count:
        return pixels, 0
    if count == bad.size:
        raise BakeError("the image has no finite texel (all NaN or Inf)",
                        hint="check the file: bakery needs at least one real value")
    from scipy import ndimage

    _, (iy, ix) = ndimage.distance_transform_edt(bad, return_indices=True)
    filled = pixels.copy()
    filled[bad] = pixels[iy[bad], ix[bad]]
    return filled, count
