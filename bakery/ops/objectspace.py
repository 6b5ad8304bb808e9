"""Object-space normal maps through per-texel tangent frames of a mesh.

Conventions (docs/conventions.md section 4): at a texel covered by a triangle,
T, B = w (N x T) and N are interpolated from the triangle's corner frames
with the texel's barycentrics, and a tangent-space normal n maps to
``n_obj = normalize(nx T + ny B + nz N)``. The object-space map stores the
mesh file's own axes as (R, G, B) unless an ``axes`` swizzle (for example
``("x", "z", "-y")``) says otherwise. Background texels are (0, 0, 0) and
marked in the coverage mask.
"""

from __future__ import annotations

import numpy as np

from bakery.ops.raster import Raster, interpolate, texel_values
from bakery.ops.tangents import TangentFrames
from bakery.ops.vectors import unit_vectors


def swizzle(n: np.ndarray, axes) -> np.ndarray:
    """Channels (R, G, B) = the named (signed) axes of ``n`` (..., 3)."""
    out = np.empty_like(n)
    for i, a in enumerate(axes):
        k = "xyz".index(a.lstrip("-"))
        out[..., i] = -n[..., k] if a.startswith("-") else n[..., k]
    return out


def unswizzle(channels: np.ndarray, axes) -> np.ndarray:
    """The inverse of :func:`swizzle`: the mesh-axis vector ``(..., 3)`` from the channels."""
    out = np.empty_like(channels)
    for i, a in enumerate(axes):
        k = "xyz".index(a.lstrip("-"))
        out[..., k] = -channels[..., i] if a.startswith("-") else channels[..., i]
    return out


def _corner_frames(frames: TangentFrames, bitangent: str) -> np.ndarray:
    """The corner values the texel kernel interpolates: (T, B, N) ``(F, 3, 9)`` for the
    ``vertex`` bitangent, (T, N, w) ``(F, 3, 7)`` for ``pixel``; float32."""
    if bitangent == "vertex":
        parts = (frames.tangent, frames.bitangent, frames.normal)
    else:
        parts = (frames.tangent, frames.normal, frames.sign[..., None])
    return np.concatenate(parts, axis=-1).astype(np.float32)


def texel_frames(raster: Raster, frames: TangentFrames, bitangent: str = "vertex"
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interpolated (T, B, N) ``(H, W, 3)`` float32 at every covered texel (not renormalised).

    ``bitangent`` ``vertex`` (docs/conventions.md section 4: T, B and N interpolated; what
    Unity's and Unreal's vertex shaders and glTF viewers do): B = w (N x T) built at the
    corners and interpolated; ``pixel`` (Blender's Cycles normal map node, an option in
    Substance and Marmoset): B = w (N x T) from the interpolated N and T, w the sign of the
    interpolated handedness.
    """
    mode = "values" if bitangent == "vertex" else "frames_pixel"
    tbn = texel_values(raster, _corner_frames(frames, bitangent), mode, 9)
    return tbn[..., 0:3], tbn[..., 3:6], tbn[..., 6:9]


def texel_frames_at(raster: Raster, frames: TangentFrames, flat: np.ndarray,
                    bitangent: str = "vertex") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`texel_frames` at the texels ``flat`` (flat indices into the raster) only:
    (T, B, N), each ``(M, 3)`` float32."""
    mode = "values" if bitangent == "vertex" else "frames_pixel"
    tbn = texel_values(raster, _corner_frames(frames, bitangent), mode, 9).reshape(-1, 9)[flat]
    return tbn[:, 0:3], tbn[:, 3:6], tbn[:, 6:9]


def tangent_to_object(tangent_normals: np.ndarray, raster: Raster, frames: TangentFrames,
                      bitangent: str = "vertex") -> np.ndarray:
    """Object-space unit normals ``(H, W, 3)`` float32: at each covered texel
    ``normalize(nx T + ny B + nz N)`` of the tangent-space normal ``tangent_normals[y, x]``
    (``(H, W, 3)``, the raster's size) through the interpolated frame of
    :func:`texel_frames` (``(0, 0, 1)`` where that sum has no length); background 0.
    One pass of the texel kernel: the frames are never held per texel."""
    mode = "object_vertex" if bitangent == "vertex" else "object_pixel"
    return texel_values(raster, _corner_frames(frames, bitangent), mode, 3, tangent_normals)


def unit_normals(raster: Raster, corner_normals: np.ndarray) -> np.ndarray:
    """The interpolated corner normals ``(F, 3, 3)`` normalised at each covered texel
    (``(0, 0, 1)`` where they cancel out); background 0; ``(H, W, 3)`` float32."""
    return texel_values(raster, corner_normals, "unit", 3)


def object_to_tangent(object_normals: np.ndarray, t, b, n, coverage) -> np.ndarray:
    """The inverse of :func:`tangent_to_object`: solve ``[T B N] m = n_obj``, normalise m,
    at the ``coverage`` texels (:func:`object_to_tangent_vectors`); 0 elsewhere."""
    out = np.zeros_like(object_normals, dtype=np.float32)
    out[coverage] = object_to_tangent_vectors(*(a[coverage] for a in (object_normals, t, b, n)))
    return out


def object_to_tangent_vectors(object_normals: np.ndarray, t, b, n) -> np.ndarray:
    """The tangent-space unit normals ``(M, 3)`` float32 of the object-space normals
    ``(M, 3)`` through the frames ``t``, ``b``, ``n`` ``(M, 3)`` (not necessarily
    orthonormal): ``[T B N] m = n_obj`` solved and m normalised; ``(0, 0, 1)`` where the
    frame is degenerate (``|det| <= 1e-6``)."""
    tc, bc, nc, rhs = (np.asarray(a, np.float32).T for a in (t, b, n, object_normals))
    # Cramer's rule with triple products, component by component (np.linalg.solve on
    # (N, 3, 3) stacks was 10x slower): x_i = det(M with column i = rhs) / det(M)
    bxn = _cross(bc, nc)
    det = _dot(tc, bxn)
    ok = np.abs(det) > 1e-6
    safe = np.where(ok, det, np.float32(1.0))
    sol = np.stack([_dot(rhs, bxn), _dot(tc, _cross(rhs, nc)), _dot(tc, _cross(bc, rhs))],
                   axis=1) / safe[:, None]
    sol[~ok] = (0.0, 0.0, 1.0)
    return unit_vectors(sol)


def _cross(a, b):
    """Cross products of component rows ``(3, N)``."""
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def downsample_normals(n: np.ndarray, coverage: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Average k x k blocks of covered unit normals and renormalise (supersampling)."""
    if k == 1:
        return n, coverage
    h, w, _ = n.shape
    blocks = n.reshape(h // k, k, w // k, k, 3).sum(axis=(1, 3))
    cov = coverage.reshape(h // k, k, w // k, k).any(axis=(1, 3))
    out = unit_vectors(blocks, fallback=(0.0, 0.0, 1.0))
    out[~cov] = 0.0
    return out.astype(np.float32, copy=False), cov


def tangent_normals_at_texels(tangent_normals: np.ndarray, raster: Raster, face_uvs: np.ndarray,
                              border: str) -> np.ndarray:
    """A tangent-space map ``(h, w, 3)`` looked up at each covered texel's interpolated UV.

    Where the map already has the raster's size, texel for texel, it is used
    as it is; otherwise it is sampled bilinearly (``border`` ``clamp`` or
    ``wrap``) and renormalised. ``face_uvs`` ``(F, 3, 2)`` are the UVs of each
    triangle's corners. Background texels are 0.
    """
    from bakery.ops.sampling import bilinear_uv

    cov = raster.coverage
    if tangent_normals.shape[:2] == cov.shape:
        return tangent_normals
    uv = interpolate(raster, face_uvs)
    out = np.zeros(cov.shape + (3,), np.float32)
    out[cov] = unit_vectors(bilinear_uv(tangent_normals, uv[cov][:, 0], uv[cov][:, 1], border))
    return out
