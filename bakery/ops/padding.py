"""Edge padding (dilation) of baked maps, so mips and bilinear filtering do not bleed
background into charts."""

from __future__ import annotations

import numpy as np


def pad(image: np.ndarray, coverage: np.ndarray, texels: int) -> tuple[np.ndarray, np.ndarray]:
    """Fill background texels within ``texels`` of a chart with their nearest covered texel.

    Distances are Euclidean in texels (scipy's exact distance transform; ties
    broken in its deterministic order). ``texels`` < 0 means fill every
    background texel. Returns the padded image (a copy) and the mask of texels
    that now hold a value.
    """
    out = image.copy()
    if texels == 0 or coverage.all() or not coverage.any():
        return out, coverage.copy()
    from scipy import ndimage

    dist, (iy, ix) = ndimage.distance_transform_edt(~coverage, return_indices=True)
    fill = ~coverage if texels < 0 else (~coverage & (dist <= texels))
    out[fill] = image[iy[fill], ix[fill]]
    return out, coverage | fill
