"""Per-vertex tangent frames in the manner of MikkTSpace.

Conventions (docs/conventions.md section 4): a unit tangent T orthogonal to the
vertex normal N, a handedness w in {+1, -1}, and the bitangent
``B = w * (N x T)`` (as Blender, Unity, Unreal and glTF use it).

What is computed, following MikkTSpace's steps:

1. Per face, the UV-derivative tangent and bitangent
   ``dP/du``, ``dP/dv`` from the triangle's positions and UVs, and the
   face's handedness ``sign(((dP/du) x (dP/dv)) . n_face)`` (mirrored UVs give -1).
2. Corners are grouped as MikkTSpace groups them: corners of one vertex
   index (vertices are already split at UV seams and hard edges by the
   loader) with the same handedness. A vertex whose faces disagree in
   handedness is split: its corners of each sign get their own frame.
3. Within a group, face tangents are projected onto the plane of the
   vertex normal and summed with the corner angle as weight (MikkTSpace
   weights by angle too), then normalised.
4. T is orthogonalised against N (Gram-Schmidt) and w is the group's sign.

Fallbacks, never NaN: a face with zero UV area contributes no direction; a
zero-area 3D face contributes nothing; a group left without a direction gets
a tangent perpendicular to N built from the axis least aligned with N, and
w = +1.

This is not a bit-exact port of MikkTSpace (whose welding of identical
corners and exact float order differ), but agrees with it on the frames'
directions for the meshes tested: T along +u, B along +v, w from the UV
winding.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bakery.ops.meshgeom import TOL, corner_angles, face_normals_and_areas


@dataclass
class TangentFrames:
    """Per-corner frames ``(F, 3, 3)`` (T, B, N per corner) and per-vertex-group data.

    Frames are stored per face corner because a vertex with corners of both
    handedness has two frames.
    """

    tangent: np.ndarray   # (F, 3, 3) unit, orthogonal to normal
    normal: np.ndarray    # (F, 3, 3) unit
    sign: np.ndarray      # (F, 3) +1 / -1

    @property
    def bitangent(self) -> np.ndarray:
        return self.sign[..., None] * np.cross(self.normal, self.tangent)


def face_uv_derivatives(positions, faces, uvs) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """dP/du, dP/dv ``(F, 3)`` per face and a validity mask (UV area not degenerate)."""
    p = positions[faces]
    t = uvs[faces]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    ok = np.abs(det) > TOL.degenerate_uv_area
    inv = np.zeros_like(det)
    inv[ok] = 1.0 / det[ok]
    dpdu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv[:, None]
    dpdv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv[:, None]
    return dpdu, dpdv, ok


def _perpendicular(n: np.ndarray) -> np.ndarray:
    """A unit vector perpendicular to each unit n, from the axis least aligned with it."""
    axis = np.zeros_like(n)
    axis[np.arange(len(n)), np.argmin(np.abs(n), axis=1)] = 1.0
    t = axis - n * np.einsum("ij,ij->i", axis, n)[:, None]
    return t / np.linalg.norm(t, axis=1, keepdims=True)


def compute_tangents(positions: np.ndarray, faces: np.ndarray, uvs: np.ndarray,
                     normals: np.ndarray) -> TangentFrames:
    """Tangent frames per face corner; see the module docstring for the rules."""
    n_faces = len(faces)
    fn, _ = face_normals_and_areas(positions, faces)
    dpdu, dpdv, uv_ok = face_uv_derivatives(positions, faces, uvs)
    handed = np.einsum("ij,ij->i", np.cross(dpdu, dpdv), fn)
    face_sign = np.where(handed < 0, -1.0, 1.0)
    angles = corner_angles(positions, faces)
    # group = (vertex, sign): index 2 v + (sign < 0)
    group = 2 * faces + (face_sign[:, None] < 0)
    n_groups = 2 * len(positions)
    acc = np.zeros((n_groups, 3))
    vn = normals[faces]                                   # (F, 3, 3)
    for k in range(3):
        n_k = vn[:, k]
        t = dpdu - n_k * np.einsum("ij,ij->i", dpdu, n_k)[:, None]
        length = np.linalg.norm(t, axis=1)
        good = uv_ok & (length > 0)
        t[good] /= length[good, None]
        t[~good] = 0.0
        np.add.at(acc, group[:, k], t * angles[:, k:k + 1])
    tangent = acc[group]                                  # (F, 3, 3)
    # Gram-Schmidt against the corner's normal, fallback where nothing accumulated
    flat_t = tangent.reshape(-1, 3)
    flat_n = vn.reshape(-1, 3)
    flat_t = flat_t - flat_n * np.einsum("ij,ij->i", flat_t, flat_n)[:, None]
    length = np.linalg.norm(flat_t, axis=1)
    bad = ~(length > 1e-12)
    flat_t[~bad] /= length[~bad, None]
    if bad.any():
        flat_t[bad] = _perpendicular(flat_n[bad])
    sign = np.repeat(face_sign[:, None], 3, axis=1)
    sign = np.where(bad.reshape(n_faces, 3), 1.0, sign)
    return TangentFrames(flat_t.reshape(n_faces, 3, 3), vn.copy(), sign)
