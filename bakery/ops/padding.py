"""Edge padding (dilation) of baked maps, so mips and bilinear filtering do not bleed
background into charts."""

from __future__ import annotations

import numpy as np

#: Side of the tiles padding works in (texels); wider paddings transform the whole map.
TILE = 256


def pad(image: np.ndarray, coverage: np.ndarray, texels: int, *,
        in_place: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Fill background texels within ``texels`` of a chart with their nearest covered texel.

    Distances are Euclidean in texels (scipy's exact distance transform, on
    :data:`TILE`-sized tiles grown by the padding; ties broken in its
    deterministic order). ``texels`` < 0 means fill every
    background texel. Returns the padded image (a copy, or ``image`` itself with
    ``in_place``: only background texels are written, from covered ones) and the
    mask of texels that now hold a value.
    """
    out = image if in_place else image.copy()
    if texels == 0 or coverage.all() or not coverage.any():
        return out, coverage.copy()
    from scipy import ndimage

    if texels < 0 or texels > TILE:
        dist, (iy, ix) = ndimage.distance_transform_edt(~coverage, return_indices=True)
        fill = ~coverage if texels < 0 else (~coverage & (dist <= texels))
        out[fill] = image[iy[fill], ix[fill]]
        return out, coverage | fill
    # tile by tile: a background texel's nearest covered texel within ``texels`` lies in its
    # tile grown by ``texels``, so each tile needs the transform of that window only, and
    # tiles a chart covers whole (most of a well-packed atlas) or that no chart comes near
    # need none
    h, w = coverage.shape
    filled = coverage.copy()
    for ty in range(0, h, TILE):
        for tx in range(0, w, TILE):
            core = coverage[ty:ty + TILE, tx:tx + TILE]
            if core.all():
                continue
            y0, x0 = max(0, ty - texels), max(0, tx - texels)
            y1, x1 = min(h, ty + TILE + texels), min(w, tx + TILE + texels)
            window = coverage[y0:y1, x0:x1]
            if not window.any():
                continue
            dist, (iy, ix) = ndimage.distance_transform_edt(~window, return_indices=True)
            cy, cx = ty - y0, tx - x0
            th, tw = core.shape
            sel = ~core & (dist[cy:cy + th, cx:cx + tw] <= texels)
            if not sel.any():
                continue
            sy = iy[cy:cy + th, cx:cx + tw][sel] + y0
            sx = ix[cy:cy + th, cx:cx + tw][sel] + x0
            out[ty:ty + th, tx:tx + tw][sel] = image[sy, sx]
            filled[ty:ty + th, tx:tx + tw] |= sel
    return out, filled
