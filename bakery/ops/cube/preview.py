"""A mirror sphere under a cube map: the preview that shows whether environment and normals
are right. Reflection: ``r = 2 (v . n) n - v`` with ``v`` the unit vector from the
surface towards the viewer; the face is the component of ``r`` of largest magnitude.
"""

from __future__ import annotations

import math

import numpy as np

from bakery.ops.cube.sampler import CubeSampler
from bakery.ops.sampling import bilinear_uv
from bakery.ops.vectors import unit_vectors


def reflect(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``r = 2 (v . n) n - v`` for ``(..., 3)`` arrays (v towards the viewer, n unit)."""
    dot = np.einsum("...i,...i->...", v, n)[..., None]
    return (np.float32(2.0) * dot * n - v).astype(np.float32, copy=False)


def _sphere_frames(n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """UVs and MikkTSpace-style frames of the unit sphere at unit normals ``n``.

    ``u = 0.5 + atan2(x, z) / 2pi`` (longitude, +Z at the centre), ``v = 1 -
    acos(y) / pi`` (v up). T = d p / d u (east), B = N x T (north, handedness +1).
    """
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    u = (0.5 + np.arctan2(x, z) / (2 * math.pi)).astype(np.float32)
    v = (1.0 - np.arccos(np.clip(y, -1, 1)) / math.pi).astype(np.float32)
    t = np.stack([z, np.zeros_like(z), -x], axis=-1)
    t = unit_vectors(t, fallback=(1.0, 0.0, 0.0))
    b = np.cross(n, t).astype(np.float32)
    return u, v, t, b


def render_preview(faces: np.ndarray, size: int = 512, *, normal_map: np.ndarray | None = None,
                   green: str = "opengl", fov_deg: float = 40.0,
                   tiles: int = 4) -> np.ndarray:
    """Linear radiance ``(size, size, C)`` of a mirror sphere under the cube map.

    A pinhole camera at (0, 0, 3.2) looks down -Z (up +Y) at the unit sphere;
    a hit reflects the view ray (``r = 2 (v . n) n - v``) into the cube map,
    a miss shows the environment behind. ``normal_map`` (unit tangent-space
    normals ``(H, W, 3)``, green as ``green``) is wrapped ``tiles`` times
    around the sphere's longitude (``tiles / 2`` times along latitude) and
    perturbs n through the sphere's tangent frames (n = nx T + ny B + nz N);
    the map wraps in both directions.
    """
    sampler = CubeSampler(faces)
    t = (np.arange(size) + 0.5) / size * 2.0 - 1.0
    px, py = np.meshgrid(t, -t)
    tan = math.tan(math.radians(fov_deg) / 2)
    ray = np.stack([px * tan, py * tan, -np.ones_like(px)], axis=-1)
    ray = (ray / np.linalg.norm(ray, axis=-1, keepdims=True)).astype(np.float32)
    eye = np.array([0.0, 0.0, 3.2], np.float32)
    # |eye + s ray|^2 = 1: s^2 + 2 s (eye . ray) + |eye|^2 - 1 = 0
    bq = ray @ eye
    disc = bq * bq - (eye @ eye - 1.0)
    hit = disc > 0
    s = -bq - np.sqrt(np.maximum(disc, 0))
    out = sampler.sample(ray)
    if hit.any():
        p = eye + s[hit][:, None] * ray[hit]
        n = unit_vectors(p)
        if normal_map is not None:
            u, v, tt, bb = _sphere_frames(n)
            nt = bilinear_uv(normal_map.astype(np.float32), u * tiles, v * (tiles / 2.0),
                             border="wrap")
            nt = unit_vectors(nt)
            if green == "directx":
                nt[..., 1] *= -1
            n = unit_vectors(nt[..., :1] * tt + nt[..., 1:2] * bb + nt[..., 2:3] * n)
        view = -ray[hit]
        out[hit] = sampler.sample(reflect(view, n))
    return out
