"""Lookups in cube maps: seamless bilinear sampling, and cube maps back to lat-long.

:func:`sample_cube` is bilinear within a face and seamless across face
edges: each face is padded by one texel ring whose values are taken from the
neighbouring faces (the texel of the neighbour the ring texel's direction
falls in), so the four taps of a lookup near an edge straddle the edge as a
graphics API's seamless cube filtering does. The lookups are the compiled kernel
:func:`bakery.ops.cube._lookup_kernels.cube_lookups`, a block per call on the cores.
"""

from __future__ import annotations

import math

import numpy as np

from bakery.errors import BakeError
from bakery.ops.cube.faces import direction_to_face, face_directions
from bakery.ops.cube.latlong import DEFAULT_LONGITUDE, LONGITUDE_CODES
from bakery.ops.parallel import default_threads, run_blocks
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

    def sample(self, directions: np.ndarray, threads: int | None = None) -> np.ndarray:
        """Values ``(..., C)`` float32 along directions ``(..., 3)`` (any non-zero length):
        the face of the largest component, bilinear on its padded texels, float32
        arithmetic (:func:`bakery.ops.cube._lookup_kernels.cube_lookups`)."""
        from bakery.ops.cube._lookup_kernels import cube_lookups

        d = np.ascontiguousarray(directions, np.float32)
        shape = d.shape[:-1]
        d = d.reshape(-1, 3)
        out = np.empty((len(d), 1, self.c), np.float32)
        none = np.empty(0, np.float64)
        step = _LOOKUP_BLOCK

        def work(i0):
            cube_lookups(self.flat, self.n, d[i0:i0 + step], 0, 0, 0, none, 0, 1.0, 0.0,
                         out[i0:i0 + step])

        run_blocks(work, range(0, len(d), step), threads or default_threads())
        return out.reshape(shape + (self.c,))


#: lookups per call of the kernel (a block of work)
_LOOKUP_BLOCK = 1 << 16


def kernels_cached() -> bool:
    """Whether numba's disk cache holds the cube lookups' kernel (else the first lookup of
    the process compiles it)."""
    from bakery.ops import jit
    from bakery.ops.cube import _lookup_kernels

    return jit.cached(_lookup_kernels.cube_lookups)


def sample_cube(faces: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """Seamless bilinear values of the cube map ``faces`` along ``directions`` ``(..., 3)``."""
    return CubeSampler(faces).sample(directions)


def cube_to_latlong(faces: np.ndarray, width: int, *,
                    longitude: Longitude = DEFAULT_LONGITUDE,
                    rotate: float = 0.0, samples: int = 1,
                    threads: int | None = None) -> np.ndarray:
    """A lat-long image ``(width / 2, width, C)`` float32 from six faces.

    Each texel takes ``samples x samples`` seamless bilinear lookups on a regular grid
    inside it, at ``(i + (j + 0.5) / samples)`` texels, weighted by ``sin(theta)`` (its
    solid angle), summed in float64 (1: the lookup at the centre, as it is); a block of
    rows per call of :func:`bakery.ops.cube._lookup_kernels.cube_lookups`, on ``threads``
    threads (None: every core). ``width`` is even (the ``latlong`` declaration's rule).
    """
    from bakery.ops.cube._lookup_kernels import cube_lookups

    sampler = CubeSampler(faces)
    h = width // 2
    out = np.empty((h, width, sampler.c), np.float32)
    offsets = (np.arange(samples, dtype=np.float64) + 0.5) / samples
    t = math.radians(float(rotate))
    cos_r, sin_r = (math.cos(t), math.sin(t)) if rotate else (1.0, 0.0)
    none = np.empty((0, 3), np.float32)
    lon = LONGITUDE_CODES[longitude]
    rows = max(1, _LOOKUP_BLOCK // width)

    def work(r0):
        cube_lookups(sampler.flat, sampler.n, none, width, h, r0, offsets, lon, cos_r, sin_r,
                     out[r0:r0 + rows])

    run_blocks(work, range(0, h, rows), threads or default_threads())
    return out
