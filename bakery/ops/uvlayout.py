"""A picture of a UV layout: charts coloured by object-space normal, over a checker."""

from __future__ import annotations

import numpy as np

#: Checker squares across the unit UV square.
CHECKER_SQUARES = 32
#: Grey level of texels no chart covers.
BACKGROUND = 0.08


def uv_layout_picture(positions: np.ndarray, faces: np.ndarray, uvs: np.ndarray,
                      normals: np.ndarray | None, size: int) -> np.ndarray:
    """An RGB float32 ``(size, size, 3)`` picture of the UV layout (v up, row 0 at v = 1).

    Each covered texel shows ``0.5 + 0.5 n`` of the interpolated object-space
    normal, darkened on alternate checker squares; background is grey.
    """
    from bakery.ops import raster
    from bakery.ops.meshgeom import vertex_normals

    r = raster.rasterize(uvs, faces, size, size)
    if normals is None:
        normals = vertex_normals(positions, faces)
    n = raster.interpolate(r, normals[faces])
    uv = raster.interpolate(r, uvs[faces])
    checker = ((np.floor(uv[..., 0] * CHECKER_SQUARES)
                + np.floor(uv[..., 1] * CHECKER_SQUARES)) % 2)[..., None]
    img = (0.5 + 0.5 * n) * (0.75 + 0.25 * checker)
    img[~r.coverage] = BACKGROUND
    return img.astype(np.float32)
