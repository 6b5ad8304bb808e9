"""Mesh geometry on arrays: welding by position, angle-weighted normals, areas, tolerances.

Positions are float64; all outputs are finite (degenerate faces contribute
nothing, vertices no face supports get a fallback).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bakery.ops.vectors import unit_vectors


@dataclass(frozen=True)
class Tolerances:
    """The tolerances of mesh ops, in one place (relative to the mesh's bounding box)."""

    #: Positions closer than this fraction of the bounding-box diagonal weld together.
    weld: float = 1e-9
    #: Faces whose doubled area is below this fraction of diagonal^2 are degenerate.
    degenerate_area: float = 1e-14
    #: UV triangles whose doubled area is below this are degenerate (UV units^2).
    degenerate_uv_area: float = 1e-14


TOL = Tolerances()


def bbox_diagonal(positions: np.ndarray) -> float:
    d = float(np.linalg.norm(positions.max(axis=0) - positions.min(axis=0)))
    return d if d > 0 else 1.0


def weld_by_position(positions: np.ndarray, tol: float = TOL.weld) -> np.ndarray:
    """Index of the welded vertex of each vertex: equal positions (within ``tol`` x diagonal)
    share one index. Deterministic: groups are numbered by first occurrence."""
    scale = bbox_diagonal(positions) * tol
    origin = positions.min(axis=0)
    keys = np.round((positions - origin) / scale).astype(np.int64)
    if not len(keys):
        return np.zeros(0, np.int64)
    # equal keys are neighbours in lexicographic order (a stable sort: the first of a run
    # is the group's first vertex); np.unique(axis=0) gives the same groups at twice the time
    by_key = np.lexsort(keys.T[::-1])
    sorted_keys = keys[by_key]
    starts = np.empty(len(keys), bool)
    starts[0] = True
    np.any(sorted_keys[1:] != sorted_keys[:-1], axis=1, out=starts[1:])
    first = by_key[starts]
    inverse = np.empty(len(keys), np.int64)
    inverse[by_key] = np.cumsum(starts) - 1
    # renumber groups by their first vertex so the order does not depend on key sorting
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(order.size)
    return rank[inverse.ravel()]


def face_normals_and_areas(positions: np.ndarray, faces: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Unit face normals (zero for degenerate faces) and doubled areas."""
    p = positions[faces]
    cross = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area2 = np.linalg.norm(cross, axis=1)
    ok = area2 > TOL.degenerate_area * bbox_diagonal(positions) ** 2
    n = np.zeros_like(cross)
    n[ok] = cross[ok] / area2[ok, None]
    return n, area2


def corner_angles(positions: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Interior angle (radians) at each corner ``(F, 3)``; 0 for degenerate corners."""
    p = positions[faces]
    out = np.zeros(faces.shape, np.float64)
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        na = np.linalg.norm(a, axis=1)
        nb = np.linalg.norm(b, axis=1)
        cross = np.linalg.norm(np.cross(a, b), axis=1)
        dot = np.einsum("ij,ij->i", a, b)
        ok = (na > 0) & (nb > 0)
        out[ok, k] = np.arctan2(cross[ok], dot[ok])
    return out


def vertex_normals(positions: np.ndarray, faces: np.ndarray, *, weld: bool = True) -> np.ndarray:
    """Angle-weighted unit vertex normals ``(V, 3)``.

    With ``weld`` the normals are accumulated over vertices sharing a position
    (UV seams do not split them), as displacement needs; without it each
    vertex keeps its own (split vertices at hard edges stay hard). Vertices no
    non-degenerate face touches get +Z.
    """
    fn, _ = face_normals_and_areas(positions, faces)
    w = corner_angles(positions, faces)
    groups = weld_by_position(positions) if weld else np.arange(len(positions))
    size = groups.max() + 1 if len(groups) else 0
    acc = np.zeros((size, 3))
    for k in range(3):   # bincount adds in the same order as np.add.at, 20x faster
        contrib = fn * w[:, k:k + 1]
        idx = groups[faces[:, k]]
        for c in range(3):
            acc[:, c] += np.bincount(idx, weights=contrib[:, c], minlength=size)
    # min_length 1e-300: every accumulated normal whose length float64 computes above 0
    # keeps its direction
    return unit_vectors(acc[groups], min_length=1e-300)


def normalise_to_unit_box(positions: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """Positions moved and scaled into the unit box (largest side 1), and (origin, scale)."""
    lo = positions.min(axis=0)
    size = float((positions.max(axis=0) - lo).max())
    scale = size if size > 0 else 1.0
    return (positions - lo) / scale, lo, scale
