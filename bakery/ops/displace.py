"""Displacement of meshes along their normals: p' = p + s (h(uv) - midlevel) n.

Conventions (docs/conventions.md section 5): n is the unit vertex normal of the
welded mesh (vertices at one position share it, so UV seams do not split
it); h is sampled bilinearly at each vertex's UV (texel centres at
``u = (x + 0.5) / W``, ``v = 1 - (y + 0.5) / H``; u and v clamp to the
border, or wrap with ``border="wrap"``). Vertices that share a position
(the two sides of a UV seam) move by the mean of their heights, so seams
cannot open even where the height map is not continuous across them.
"""

from __future__ import annotations

import numpy as np

from bakery.errors import BakeError, named
from bakery.ops.meshgeom import vertex_normals, weld_by_position
from bakery.ops.sampling import bilinear_uv

#: Largest number of faces subdivision may produce.
MAX_SUBDIVIDED_FACES = 4_000_000


def sample_height(height: np.ndarray, uvs: np.ndarray, border: str = "clamp") -> np.ndarray:
    """Bilinear height (float64) at UVs ``(N, 2)`` of a ``(H, W)`` map."""
    return bilinear_uv(height, uvs[:, 0], uvs[:, 1], border)


def subdivide_to_edge(positions, faces, uvs, max_edge: float, max_iterations: int = 12):
    """Split every triangle in four until no edge is longer than ``max_edge``.

    UVs are interpolated at the new vertices (trimesh's subdivide with vertex
    attributes). Refuses results beyond :data:`MAX_SUBDIVIDED_FACES`.
    """
    from trimesh import remesh

    for _ in range(max_iterations):
        edges = positions[faces[:, [1, 2, 0]]] - positions[faces]
        if np.linalg.norm(edges, axis=2).max() <= max_edge:
            break
        if 4 * len(faces) > MAX_SUBDIVIDED_FACES:
            raise BakeError(f"subdividing to edges of {max_edge:g} would exceed "
                            f"{MAX_SUBDIVIDED_FACES:,} faces",
                            hint=f"use a longer {named('subdivide')} edge length")
        attrs = {"uv": uvs} if uvs is not None else None
        result = remesh.subdivide(positions, faces, vertex_attributes=attrs)
        positions, faces = result[0], result[1]
        if uvs is not None:
            uvs = result[2]["uv"]
    return positions, faces, uvs


def displace(positions, faces, uvs, height: np.ndarray, *, scale: float, midlevel: float = 0.0,
             border: str = "clamp") -> tuple[np.ndarray, np.ndarray, dict]:
    """Displaced positions and their recomputed welded normals, plus statistics."""
    groups = weld_by_position(positions)
    n = vertex_normals(positions, faces, weld=True)
    h = sample_height(height, uvs, border)
    count = np.bincount(groups)
    h_mean = np.bincount(groups, weights=h) / count
    offset = scale * (h_mean[groups] - midlevel)
    moved = positions + offset[:, None] * n
    if not np.isfinite(moved).all():
        raise BakeError("displacement produced non-finite positions",
                        hint="the scale is too large for float64 positions")
    normals = vertex_normals(moved, faces, weld=True)
    return moved, normals, {"offset_min": float(offset.min()), "offset_max": float(offset.max()),
                            "welded_vertices": int(groups.max() + 1)}
