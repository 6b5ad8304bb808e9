"""Object-space normal maps through per-texel tangent frames of a mesh.

Conventions (CONVENTIONS.md section 4): at a texel covered by a triangle,
T, B = w (N x T) and N are interpolated from the triangle's corner frames
with the texel's barycentrics, and a tangent-space normal n maps to
``n_obj = normalize(nx T + ny B + nz N)``. The object-space map stores the
mesh file's own axes as (R, G, B) unless an ``axes`` swizzle (for example
``("x", "z", "-y")``) says otherwise. Background texels are (0, 0, 0) and
marked in the coverage mask.
"""

from __future__ import annotations

import numpy as np

from bakery.errors import UsageError
from bakery.ops.normals import renormalise
from bakery.ops.raster import Raster, interpolate
from bakery.ops.tangents import TangentFrames

AXES = ("x", "y", "z", "-x", "-y", "-z")


def parse_axes(text) -> tuple[str, str, str]:
    """``"x,z,-y"`` or a sequence -> a validated swizzle using each axis once."""
    parts = tuple(p.strip().lower() for p in (text.split(",") if isinstance(text, str) else text))
    if len(parts) != 3 or any(p not in AXES for p in parts) or \
            len({p.lstrip("-") for p in parts}) != 3:
        raise UsageError(f"axes must name x, y and z once each (with optional -), not {text!r}",
                         hint="for example x,y,z (the default) or x,z,-y")
    return parts


def swizzle(n: np.ndarray, axes) -> np.ndarray:
    """Channels (R, G, B) = the named (signed) axes of ``n`` (..., 3)."""
    out = np.empty_like(n)
    for i, a in enumerate(axes):
        k = "xyz".index(a.lstrip("-"))
        out[..., i] = -n[..., k] if a.startswith("-") else n[..., k]
    return out


def texel_frames(raster: Raster, frames: TangentFrames) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Interpolated (T, B, N) ``(H, W, 3)`` float32 at every covered texel (not renormalised)."""
    stacked = np.concatenate([frames.tangent, frames.bitangent, frames.normal], axis=-1)
    tbn = interpolate(raster, stacked)                   # one gather for all three
    return tbn[..., 0:3], tbn[..., 3:6], tbn[..., 6:9]


def tangent_to_object(tangent_normals: np.ndarray, t, b, n, coverage) -> np.ndarray:
    """``normalize(nx T + ny B + nz N)`` at covered texels; background 0."""
    out = (tangent_normals[..., 0:1] * t + tangent_normals[..., 1:2] * b
           + tangent_normals[..., 2:3] * n)
    out = renormalise(out, fallback=(0.0, 0.0, 1.0))
    out[~coverage] = 0.0
    return out.astype(np.float32, copy=False)


def object_to_tangent(object_normals: np.ndarray, t, b, n, coverage) -> np.ndarray:
    """The inverse of :func:`tangent_to_object`: solve ``[T B N] m = n_obj``, normalise m."""
    out = np.zeros_like(object_normals, dtype=np.float32)
    cov = coverage
    m = np.stack([t[cov], b[cov], n[cov]], axis=-1).astype(np.float32)   # (N, 3, 3) columns
    rhs = object_normals[cov].astype(np.float32)
    det = np.linalg.det(m)
    ok = np.abs(det) > 1e-6
    sol = np.zeros_like(rhs)
    sol[ok] = np.linalg.solve(m[ok], rhs[ok][..., None])[..., 0]
    sol[~ok] = (0.0, 0.0, 1.0)
    out[cov] = renormalise(sol)
    return out


def downsample_normals(n: np.ndarray, coverage: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Average k x k blocks of covered unit normals and renormalise (supersampling)."""
    if k == 1:
        return n, coverage
    h, w, _ = n.shape
    blocks = n.reshape(h // k, k, w // k, k, 3).sum(axis=(1, 3))
    cov = coverage.reshape(h // k, k, w // k, k).any(axis=(1, 3))
    out = renormalise(blocks, fallback=(0.0, 0.0, 1.0))
    out[~cov] = 0.0
    return out.astype(np.float32, copy=False), cov
