"""Lat-long (equirectangular) geometry and the bilinear lat-long sampler.

A ``W x H`` image: ``u = (x + 0.5) / W``, ``v_img = (y + 0.5) / H`` from the
top; the top row looks to +Y (``v_img = acos(d.y) / pi``); longitude by the
named ``longitude`` (:data:`bakery.values.LONGITUDES`, docs/conventions.md
section 7); ``rotate`` turns the environment about +Y. Sampling wraps in longitude and blends towards the
row mean at the poles (see :mod:`bakery.ops.cube`); the taps are compiled kernels
(the kernels) reading the sampler's padded buffer.
"""

from __future__ import annotations

import math

import numpy as np

from bakery.errors import BakeError
from bakery.values import LONGITUDES, Longitude

DEFAULT_LONGITUDE: Longitude = "unity"
#: each longitude convention's code in the compiled kernels
LONGITUDE_CODES = {"unity": 0, "gltf": 1, "openexr": 2, "cmft": 3}
#: Aspect ratio tolerance for a lat-long source (W / H == 2).
ASPECT_TOLERANCE = 0.01


def _rotate_y(d: np.ndarray, degrees: float) -> np.ndarray:
    """Directions turned by ``degrees`` about +Y (counter-clockwise from above: +X -> -Z)."""
    if not degrees:
        return d
    t = math.radians(degrees)
    c, s = np.float32(math.cos(t)), np.float32(math.sin(t))
    out = np.empty_like(d)
    out[..., 0] = c * d[..., 0] + s * d[..., 2]
    out[..., 1] = d[..., 1]
    out[..., 2] = -s * d[..., 0] + c * d[..., 2]
    return out


def direction_to_latlong(d: np.ndarray, longitude: Longitude = DEFAULT_LONGITUDE,
                         rotate: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(u, v_img)`` in [0, 1) x [0, 1] (float32) of directions ``(..., 3)`` (any length).

    ``rotate`` turns the *environment* by that many degrees about +Y, so the
    direction is turned back by ``-rotate`` before the lookup.
    """
    d = _rotate_y(np.asarray(d, np.float32), -rotate)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    r = np.sqrt(x * x + y * y + z * z)
    r = np.where(r == 0, np.float32(1.0), r)
    v = np.arccos(np.clip(y / r, -1.0, 1.0)) * np.float32(1.0 / math.pi)
    two_pi = np.float32(1.0 / (2.0 * math.pi))
    if longitude == "unity":
        u = 0.5 - np.arctan2(z, x) * two_pi
    elif longitude == "gltf":
        u = 0.5 + np.arctan2(z, x) * two_pi
    elif longitude == "openexr":
        u = 0.5 - np.arctan2(x, z) * two_pi
    elif longitude == "cmft":
        u = 0.5 + np.arctan2(x, z) * two_pi
    else:
        raise ValueError(f"unknown longitude {longitude!r}: one of {', '.join(LONGITUDES)}")
    u = np.mod(u, np.float32(1.0)).astype(np.float32, copy=False)
    return u, v.astype(np.float32, copy=False)


def latlong_to_direction(u: np.ndarray, v_img: np.ndarray,
                         longitude: Longitude = DEFAULT_LONGITUDE,
                         rotate: float = 0.0) -> np.ndarray:
    """Unit directions ``(..., 3)`` float32 at lat-long coordinates: the inverse of the above."""
    u = np.asarray(u, np.float64)
    theta = np.pi * np.asarray(v_img, np.float64)
    st, ct = np.sin(theta), np.cos(theta)
    if longitude == "unity":       # atan2(z, x) = 2 pi (0.5 - u)
        phi = 2 * np.pi * (0.5 - u)
        x, z = st * np.cos(phi), st * np.sin(phi)
    elif longitude == "gltf":      # atan2(z, x) = 2 pi (u - 0.5)
        phi = 2 * np.pi * (u - 0.5)
        x, z = st * np.cos(phi), st * np.sin(phi)
    elif longitude == "openexr":   # atan2(x, z) = 2 pi (0.5 - u)
        phi = 2 * np.pi * (0.5 - u)
        z, x = st * np.cos(phi), st * np.sin(phi)
    elif longitude == "cmft":      # atan2(x, z) = 2 pi (u - 0.5)
        phi = 2 * np.pi * (u - 0.5)
        z, x = st * np.cos(phi), st * np.sin(phi)
    else:
        raise ValueError(f"unknown longitude {longitude!r}: one of {', '.join(LONGITUDES)}")
    x, y, z = np.broadcast_arrays(x, ct, z)
    d = np.stack([x, y, z], axis=-1).astype(np.float32)
    return _rotate_y(d, rotate)


def latlong_texel_directions(w: int, h: int, longitude: Longitude = DEFAULT_LONGITUDE,
                             rotate: float = 0.0) -> np.ndarray:
    """Unit directions ``(H, W, 3)`` of the texel centres of a lat-long image."""
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    return latlong_to_direction(u[None, :], v[:, None], longitude, rotate)


def check_latlong_shape(h: int, w: int) -> None:
    """Refuse a source whose width is not twice its height (within 1 percent)."""
    if h < 1 or w < 2:
        raise BakeError(f"a lat-long image needs at least 2 x 1 texels, not {w} x {h}")
    if abs(w / h - 2.0) > 2.0 * ASPECT_TOLERANCE:
        raise BakeError(f"a lat-long image is twice as wide as high; this one is {w} x {h}",
                        hint="resample it to 2:1 first; bakery does not guess the "
                             "projection of other aspect ratios")


class LatLongSampler:
    """A lat-long image ``(H, W, C)`` float32 (or float16, see below) padded for bilinear lookups.

    Longitude wraps; latitude is padded with one virtual row above the first
    and one below the last, each the mean of its neighbouring row, placed at
    the poles (half a texel beyond the row centres). This is exact at the
    poles (one value, whatever the longitude) and finite everywhere.

    The sampler holds its own padded copy of the image: a caller that drops its
    image afterwards keeps one copy in memory, not two (:attr:`image` views it).
    :meth:`allocate` makes a sampler whose image is filled afterwards (a reader
    writes straight into :attr:`image`, then calls :meth:`finish`): no copy at all.
    A float16 sampler holds a half source's values exactly in half the memory;
    taps are widened exactly before any arithmetic, so it samples the same
    values as a float32 copy would (the pole rows, row means, are rounded to half).
    The taps themselves are the kernels' (:mod:`bakery.ops.cube.from_latlong`), which
    read :meth:`kernel_buffer`.
    """

    def __init__(self, image: np.ndarray, longitude: Longitude = DEFAULT_LONGITUDE,
                 rotate: float = 0.0):
        h, w, c = image.shape
        self._setup(h, w, c, np.float32, longitude, rotate)
        self.image[...] = image
        self.finish()

    @classmethod
    def allocate(cls, h: int, w: int, c: int, dtype=np.float32,
                 longitude: Longitude = DEFAULT_LONGITUDE,
                 rotate: float = 0.0) -> LatLongSampler:
        """A sampler of an ``(h, w, c)`` image of ``dtype`` (float32 or float16) not yet
        filled: write the image into :attr:`image`, then call :meth:`finish`."""
        sampler = cls.__new__(cls)
        sampler._setup(h, w, c, np.dtype(dtype), longitude, rotate)
        return sampler

    def _setup(self, h, w, c, dtype, longitude, rotate) -> None:
        if np.dtype(dtype) not in (np.float32, np.float16):
            raise ValueError(f"a lat-long sampler holds float32 or float16, not {dtype}")
        self.h, self.w, self.c = h, w, c
        self.longitude, self.rotate = longitude, rotate
        self.flat = np.empty(((h + 2) * (w + 1), c), dtype)
        self.stride = w + 1

    def finish(self) -> None:
        """Fill the pole rows (each the mean of its neighbouring row) and the wrap column
        from :attr:`image`."""
        pad = self.flat.reshape(self.h + 2, self.w + 1, self.c)
        w = self.w
        pad[0, :w] = pad[1, :w].mean(axis=0, dtype=np.float64)
        pad[-1, :w] = pad[-2, :w].mean(axis=0, dtype=np.float64)
        pad[:, w] = pad[:, 0]  # longitude wrap column

    @property
    def image(self) -> np.ndarray:
        """The source image ``(H, W, C)`` (a view into the padded copy the sampler holds)."""
        return self.flat.reshape(self.h + 2, self.w + 1, self.c)[1:-1, :self.w]

    def kernel_buffer(self) -> tuple[np.ndarray, np.ndarray]:
        """The padded buffer as the compiled kernels read it, and
        its widening table: float32 as it is (an empty table), float16 as its bits (uint16)
        with the 65,536 float32 values of those bits."""
        if self.flat.dtype == np.float32:
            return self.flat, np.empty(0, np.float32)
        table = np.arange(1 << 16, dtype=np.uint32).astype(np.uint16).view(np.float16)
        return self.flat.view(np.uint16), table.astype(np.float32)


def latlong_row_weights(h: int) -> np.ndarray:
    """Relative solid angle of each lat-long row: cos(theta0) - cos(theta1) (float64)."""
    edges = np.cos(np.pi * np.arange(h + 1, dtype=np.float64) / h)
    return edges[:-1] - edges[1:]
