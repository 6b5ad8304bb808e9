"""Lookups in cube maps: seamless bilinear sampling, and cube maps back to lat-long.

:func:`sample_cube` is bilinear within a face and seamless across face
edges: each face is padded by one texel ring whose values are taken from the
neighbouring faces (the texel of the neighbour the ring texel's direction
falls in), so the four taps of a lookup near an edge straddle the edge as a
graphics API's seamless cube filtering does.
"""

from __future__ import annotations

import numpy as np

from bakery.errors import BakeError
from bakery.ops.cube.faces import direction_to_face, face_directions
from bakery.ops.cube.latlong import DEFAULT_LONGITUDE, latlong_to_direction
from bakery.values import Longitude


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
            d = face_directions(f, n, coords[rx], coords[ry])
            face, sc, tc = direction_to_face(d)
            ix = np.clip(((sc + 1.0) * 0.5 * n).astype(np.int64), 0, n - 1)
            iy = np.clip(((tc + 1.0) * 0.5 * n).astype(np.int64), 0, n - 1)
            padded[f, ry, rx] = faces[face, iy, ix]
        self.flat = padded.reshape(-1, c)
        self.stride = n + 2

    def sample(self, directions: np.ndarray) -> np.ndarray:
        """Values ``(..., C)`` along directions ``(..., 3)`` (any non-zero length)."""
        d = np.asarray(directions, np.float32)
        face, sc, tc = direction_to_face(d)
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


def cube_to_latlong(faces: np.ndarray, width: int, *,
                    longitude: Longitude = DEFAULT_LONGITUDE,
                    rotate: float = 0.0, samples: int = 1) -> np.ndarray:
    """A lat-long image ``(width / 2, width, C)`` from six faces.

    Each texel takes ``samples x samples`` seamless bilinear taps on a regular
    grid inside it, weighted by ``sin(theta)`` (its solid angle); ``width`` is even (the
    ``latlong`` declaration's rule).
    """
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
            d = latlong_to_direction(u[None, :], v[:, None], longitude, rotate)
            out[r0:r1] = sampler.sample(d)
            continue
        acc = np.zeros((r1 - r0, width, sampler.c), np.float64)
        wsum = np.zeros((r1 - r0, 1, 1), np.float64)
        for oy in offs:
            v = (np.arange(r0, r1) + oy) / h
            wv = np.sin(np.pi * v)[:, None, None]
            for ox in offs:
                u = (np.arange(width) + ox) / width
                d = latlong_to_direction(u[None, :], v[:, None], longitude, rotate)
                acc += wv * sampler.sample(d)
                wsum += wv
        out[r0:r1] = acc / np.where(wsum == 0, 1.0, wsum)
    return out
