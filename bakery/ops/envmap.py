"""Environment lookups in cube maps: seamless sampling, reflection, lat-long from cube, preview.

Conventions: the face table of :mod:`bakery.ops.cubemap` (CONVENTIONS.md
section 6). Reflection: ``r = 2 (v . n) n - v`` with ``v`` the unit vector
from the surface towards the viewer; the face is the component of ``r`` of
largest magnitude.

:func:`sample_cube` is bilinear within a face and seamless across face
edges: each face is padded by one texel ring whose values are taken from the
neighbouring faces (the texel of the neighbour the ring texel's direction
falls in), so the four taps of a lookup near an edge straddle the edge as
a graphics API's seamless cube filtering does.
"""

from __future__ import annotations

import math

import numpy as np

from bakery.errors import BakeError, UsageError
from bakery.ops import cubemap as cm
from bakery.ops.normals import renormalise
from bakery.ops.sampling import bilinear_uv


def reflect(v: np.ndarray, n: np.ndarray) -> np.ndarray:
    """``r = 2 (v . n) n - v`` for ``(..., 3)`` arrays (v towards the viewer, n unit)."""
    dot = np.einsum("...i,...i->...", v, n)[..., None]
    return (np.float32(2.0) * dot * n - v).astype(np.float32, copy=False)


class CubeSampler:
    """Seamless bilinear lookups in six faces ``(6, N, N, C)`` float32."""

    def __init__(self, faces: np.ndarray):
        faces = np.asarray(faces, np.float32)
        if faces.ndim != 4 or faces.shape[0] != 6 or faces.shape[1] != faces.shape[2]:
            raise BakeError(f"a cube map is six square faces, not an array of shape {faces.shape}")
        _, n, _, c = faces.shape
        self.n, self.c = n, c
        padded = np.empty((6, n + 2, n + 2, c), np.float32)
        padded[:, 1:-1, 1:-1] = faces
        # the ring: directions just beyond the face edge, nearest texel on the right face
        idx = np.arange(-1, n + 1, dtype=np.float32)
        coords = (2.0 * (idx + 0.5) / n - 1.0).astype(np.float32)
        ring = np.ones((n + 2, n + 2), bool)
        ring[1:-1, 1:-1] = False
        ry, rx = np.nonzero(ring)
        for f in range(6):
            d = cm.face_directions(f, n, coords[rx], coords[ry])
            face, sc, tc = cm.direction_to_face(d)
            ix = np.clip(((sc + 1.0) * 0.5 * n).astype(np.int64), 0, n - 1)
            iy = np.clip(((tc + 1.0) * 0.5 * n).astype(np.int64), 0, n - 1)
            padded[f, ry, rx] = faces[face, iy, ix]
        self.flat = padded.reshape(-1, c)
        self.stride = n + 2

    def sample(self, directions: np.ndarray) -> np.ndarray:
        """Values ``(..., C)`` along directions ``(..., 3)`` (any non-zero length)."""
        d = np.asarray(directions, np.float32)
        face, sc, tc = cm.direction_to_face(d)
        n = self.n
        x = (sc + np.float32(1.0)) * np.float32(0.5 * n) + np.float32(0.5)  # padded, centred
        y = (tc + np.float32(1.0)) * np.float32(0.5 * n) + np.float32(0.5)
        x0 = np.clip(np.floor(x), 0, n).astype(np.int64)
        y0 = np.clip(np.floor(y), 0, n).astype(np.int64)
        fx = np.clip(x - x0, 0.0, 1.0).astype(np.float32)[..., None]
        fy = np.clip(y - y0, 0.0, 1.0).astype(np.float32)[..., None]
        base = (face.astype(np.int64) * self.stride + y0) * self.stride + x0
        f = self.flat
        a, b = f[base], f[base + 1]
        top = a + fx * (b - a)
        a, b = f[base + self.stride], f[base + self.stride + 1]
        bottom = a + fx * (b - a)
        return top + fy * (bottom - top)


def sample_cube(faces: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Seamless bilinear values of the cube map ``faces`` along ``directions`` ``(..., 3)``."""
    return CubeSampler(faces).sample(directions)


def cube_to_equirect(faces: np.ndarray, width: int, *,
                     convention: cm.Convention = cm.DEFAULT_CONVENTION,
                     rotate: float = 0.0, samples: int = 1) -> np.ndarray:
    """A lat-long image ``(width / 2, width, C)`` from six faces.

    Each texel takes ``samples x samples`` seamless bilinear taps on a regular
    grid inside it, weighted by ``sin(theta)`` (its solid angle).
    """
    if width < 2 or width % 2 or width > 4 * cm.MAX_FACE_SIZE:
        raise UsageError(f"lat-long width {width} must be even, from 2 to {4 * cm.MAX_FACE_SIZE}")
    if not 1 <= samples <= 16:
        raise UsageError(f"samples {samples} per axis is out of range", hint="use 1 to 16")
    sampler = CubeSampler(faces)
    h = width // 2
    out = np.empty((h, width, sampler.c), np.float32)
    offs = (np.arange(samples) + 0.5) / samples
    rows = max(1, (1 << 16) // width)
    for r0 in range(0, h, rows):
        r1 = min(h, r0 + rows)
        if samples == 1:
            u = (np.arange(width) + 0.5) / width
            v = (np.arange(r0, r1) + 0.5) / h
            d = cm.latlong_to_direction(u[None, :], v[:, None], convention, rotate)
            out[r0:r1] = sampler.sample(d)
            continue
        acc = np.zeros((r1 - r0, width, sampler.c), np.float64)
        wsum = np.zeros((r1 - r0, 1, 1), np.float64)
        for oy in offs:
            v = (np.arange(r0, r1) + oy) / h
            wv = np.sin(np.pi * v)[:, None, None]
            for ox in offs:
                u = (np.arange(width) + ox) / width
                d = cm.latlong_to_direction(u[None, :], v[:, None], convention, rotate)
                acc += wv * sampler.sample(d)
                wsum += wv
        out[r0:r1] = acc / np.where(wsum == 0, 1.0, wsum)
    return out


# ----------------------------------------------------------------------------- preview

def _sphere_frames(n: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """UVs and MikkTSpace-style frames of the unit sphere at unit normals ``n``.

    ``u = 0.5 + atan2(x, z) / 2pi`` (longitude, +Z at the centre), ``v = 1 -
    acos(y) / pi`` (v up). T = d p / d u (east), B = N x T (north, handedness +1).
    """
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    u = (0.5 + np.arctan2(x, z) / (2 * math.pi)).astype(np.float32)
    v = (1.0 - np.arccos(np.clip(y, -1, 1)) / math.pi).astype(np.float32)
    t = np.stack([z, np.zeros_like(z), -x], axis=-1)
    t = renormalise(t, fallback=(1.0, 0.0, 0.0))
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
    if size < 8 or size > 8192:
        raise UsageError(f"preview size {size} is out of range", hint="use 8 to 8192")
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
        n = renormalise(p)
        if normal_map is not None:
            u, v, tt, bb = _sphere_frames(n)
            nt = bilinear_uv(normal_map.astype(np.float32), u * tiles, v * (tiles / 2.0),
                             border="wrap")
            nt = renormalise(nt)
            if green == "directx":
                nt[..., 1] *= -1
            n = renormalise(nt[..., :1] * tt + nt[..., 1:2] * bb + nt[..., 2:3] * n)
        view = -ray[hit]
        out[hit] = sampler.sample(reflect(view, n))
    return out
