"""Lat-long (equirectangular) images to cube maps and back.

Conventions (CONVENTIONS.md sections 6 and 7):

* Faces in the order +X, -X, +Y, -Y, +Z, -Z (index 0 to 5). Face texel
  ``(x, y)`` of an ``N x N`` face has ``sc = 2 (x + 0.5) / N - 1`` and
  ``tc = 2 (y + 0.5) / N - 1`` (row 0 at tc near -1) and looks along

  ====  ==================
  +X    ( 1, -tc, -sc)
  -X    (-1, -tc,  sc)
  +Y    ( sc,  1,  tc)
  -Y    ( sc, -1, -tc)
  +Z    ( sc, -tc,  1)
  -Z    (-sc, -tc, -1)
  ====  ==================

* A lat-long image of ``W x H``: ``u = (x + 0.5) / W``, ``v_img = (y + 0.5) / H``
  from the top; the top row looks to +Y: ``v_img = acos(d.y) / pi``. Longitude
  by convention: ``unity`` ``u = 0.5 - atan2(d.z, d.x) / 2pi`` (the default),
  ``gltf`` ``0.5 + atan2(d.z, d.x) / 2pi``, ``openexr`` ``0.5 - atan2(d.x, d.z) / 2pi``,
  ``cmft`` ``0.5 + atan2(d.x, d.z) / 2pi``; u modulo 1.
* ``rotate`` (degrees) turns the environment about +Y, counter-clockwise seen
  from above (+X towards -Z): the value seen along ``d`` is the source's value
  along ``d`` turned by ``-rotate``.
* Sampling the source is bilinear between texel centres; longitude wraps; above
  the first row centre (and below the last) the sample blends towards the mean
  of that row, the value at the pole, so the poles have neither NaN nor a pinch.
* Arithmetic is float32 with lerps of the form ``a + t (b - a)``, so a
  constant environment gives exactly constant faces; weighted sums accumulate
  in float64 per block only.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from bakery.errors import BakeError, UsageError
from bakery.ops.parallel import default_threads, run_blocks
from bakery.validate import check_choice
from bakery.values import CONVENTIONS, FACE_SUFFIXES, FILTERS, LAYOUTS, Convention, Filter, Layout  # noqa: F401 -- the allowed values live in bakery.values

FACES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")
DEFAULT_CONVENTION: Convention = "unity"
#: Largest face accepted (6 x 16384^2 float32 RGB is 19 GB: beyond this machine).
MAX_FACE_SIZE = 16384
#: Aspect ratio tolerance for a lat-long source (W / H == 2).
ASPECT_TOLERANCE = 0.01
_ROWS_PER_BLOCK_TEXELS = 1 << 16




# ----------------------------------------------------------------------------- face table

def face_directions(face: int, n: int, sc: np.ndarray | None = None,
                    tc: np.ndarray | None = None) -> np.ndarray:
    """Unnormalised directions ``(..., 3)`` float32 of face ``face``.

    Without ``sc``/``tc``, the ``N x N`` texel centres; otherwise the given
    face coordinates (any shape, broadcast together).
    """
    if sc is None or tc is None:
        t = (2.0 * (np.arange(n, dtype=np.float32) + 0.5) / n - 1.0).astype(np.float32)
        sc, tc = t[None, :], t[:, None]
    sc, tc = np.broadcast_arrays(np.asarray(sc, np.float32), np.asarray(tc, np.float32))
    one = np.ones_like(sc)
    table = {
        0: (one, -tc, -sc),
        1: (-one, -tc, sc),
        2: (sc, one, tc),
        3: (sc, -one, -tc),
        4: (sc, -tc, one),
        5: (-sc, -tc, -one),
    }
    return np.stack(table[face], axis=-1).astype(np.float32, copy=False)


def direction_to_face(d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Face index (int8), sc and tc (float32) of directions ``(..., 3)``: the inverse table.

    The face is the component of largest magnitude; ties go to X before Y
    before Z, positive before negative being decided by the sign. A zero
    vector maps to the centre of +Z.
    """
    d = np.asarray(d, np.float32)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    is_x = (ax >= ay) & (ax >= az)
    is_y = ~is_x & (ay >= az)
    face = np.where(is_x, np.where(x >= 0, 0, 1),
                    np.where(is_y, np.where(y >= 0, 2, 3), np.where(z >= 0, 4, 5))).astype(np.int8)
    major = np.where(is_x, ax, np.where(is_y, ay, az))
    zero = major == 0
    face[zero] = 4
    inv = np.float32(1.0) / np.where(zero, np.float32(1.0), major)
    # numerators from the table (sc, tc): +X (-z, -y), -X (z, -y), +Y (x, z), -Y (x, -z),
    # +Z (x, -y), -Z (-x, -y); |major| is divided out below
    pos = np.where(is_x, x, np.where(is_y, y, z)) >= 0
    sc_num = np.where(is_x, np.where(pos, -z, z), np.where(is_y | pos, x, -x))
    tc_num = np.where(is_y, np.where(pos, z, -z), -y)
    sc = np.clip(sc_num * inv, -1.0, 1.0).astype(np.float32, copy=False)
    tc = np.clip(tc_num * inv, -1.0, 1.0).astype(np.float32, copy=False)
    sc[zero] = 0.0
    tc[zero] = 0.0
    return face, sc, tc


def texel_solid_angles(n: int) -> np.ndarray:
    """Solid angle (steradians, float64 ``(N, N)``) of each texel of an ``N x N`` face.

    Exact: the area on the unit sphere of the projected square, from
    ``f(a, b) = atan2(a b, sqrt(a^2 + b^2 + 1))``. The six faces sum to 4 pi.
    """
    e = 2.0 * np.arange(n + 1, dtype=np.float64) / n - 1.0
    a, b = e[None, :], e[:, None]
    f = np.arctan2(a * b, np.sqrt(a * a + b * b + 1.0))
    return f[1:, 1:] - f[1:, :-1] - f[:-1, 1:] + f[:-1, :-1]


# ----------------------------------------------------------------------------- lat-long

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


def direction_to_latlong(d: np.ndarray, convention: Convention = DEFAULT_CONVENTION,
                         rotate: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(u, v_img)`` in [0, 1) x [0, 1] (float32) of directions ``(..., 3)`` (any length).

    ``rotate`` turns the *environment* by that many degrees about +Y, so the
    direction is turned back by ``-rotate`` before the lookup.
    """
    check_choice("convention", convention, CONVENTIONS)
    d = _rotate_y(np.asarray(d, np.float32), -rotate)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    r = np.sqrt(x * x + y * y + z * z)
    r = np.where(r == 0, np.float32(1.0), r)
    v = np.arccos(np.clip(y / r, -1.0, 1.0)) * np.float32(1.0 / math.pi)
    two_pi = np.float32(1.0 / (2.0 * math.pi))
    if convention == "unity":
        u = 0.5 - np.arctan2(z, x) * two_pi
    elif convention == "gltf":
        u = 0.5 + np.arctan2(z, x) * two_pi
    elif convention == "openexr":
        u = 0.5 - np.arctan2(x, z) * two_pi
    else:
        u = 0.5 + np.arctan2(x, z) * two_pi
    u = np.mod(u, np.float32(1.0)).astype(np.float32, copy=False)
    return u, v.astype(np.float32, copy=False)


def latlong_to_direction(u: np.ndarray, v_img: np.ndarray,
                         convention: Convention = DEFAULT_CONVENTION,
                         rotate: float = 0.0) -> np.ndarray:
    """Unit directions ``(..., 3)`` float32 at lat-long coordinates: the inverse of the above."""
    check_choice("convention", convention, CONVENTIONS)
    u = np.asarray(u, np.float64)
    theta = np.pi * np.asarray(v_img, np.float64)
    st, ct = np.sin(theta), np.cos(theta)
    if convention == "unity":       # atan2(z, x) = 2 pi (0.5 - u)
        phi = 2 * np.pi * (0.5 - u)
        x, z = st * np.cos(phi), st * np.sin(phi)
    elif convention == "gltf":      # atan2(z, x) = 2 pi (u - 0.5)
        phi = 2 * np.pi * (u - 0.5)
        x, z = st * np.cos(phi), st * np.sin(phi)
    elif convention == "openexr":   # atan2(x, z) = 2 pi (0.5 - u)
        phi = 2 * np.pi * (0.5 - u)
        z, x = st * np.cos(phi), st * np.sin(phi)
    else:                           # atan2(x, z) = 2 pi (u - 0.5)
        phi = 2 * np.pi * (u - 0.5)
        z, x = st * np.cos(phi), st * np.sin(phi)
    x, y, z = np.broadcast_arrays(x, ct, z)
    d = np.stack([x, y, z], axis=-1).astype(np.float32)
    return _rotate_y(d, rotate)


def latlong_texel_directions(w: int, h: int, convention: Convention = DEFAULT_CONVENTION,
                             rotate: float = 0.0) -> np.ndarray:
    """Unit directions ``(H, W, 3)`` of the texel centres of a lat-long image."""
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    return latlong_to_direction(u[None, :], v[:, None], convention, rotate)


def check_latlong_shape(h: int, w: int) -> None:
    """Refuse a source whose width is not twice its height (within 1 percent)."""
    if h < 1 or w < 2:
        raise BakeError(f"a lat-long image needs at least 2 x 1 texels, not {w} x {h}")
    if abs(w / h - 2.0) > 2.0 * ASPECT_TOLERANCE:
        raise BakeError(f"a lat-long image is twice as wide as high; this one is {w} x {h}",
                        hint="resample it to 2:1 first; bakery does not guess the "
                             "projection of other aspect ratios")


def _row_taps(v: np.ndarray, h: int, w: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flat offsets of the padded rows around ``v_img`` in an H-row image, and the weight.

    Padded row 0 is the north pole (at y = -0.5), rows 1..H the image, H + 1
    the south pole (at y = H - 0.5); each padded row holds W + 1 texels.
    """
    stride = w + 1
    y = np.asarray(v, np.float32) * np.float32(h) - np.float32(0.5)
    yc = np.clip(y, 0, h - 1)
    y0 = np.floor(yc)
    fy = (yc - y0).astype(np.float32)
    y0 = y0.astype(np.int64) + 1          # padded row index
    y1 = np.minimum(y0 + 1, h)
    top = y < 0                           # between the north pole row (0) and row 1
    if top.any():
        fy = np.where(top, np.float32(2.0) * (y + np.float32(0.5)), fy)
        y0 = np.where(top, 0, y0)
        y1 = np.where(top, 1, y1)
    bottom = y > h - 1                    # between the last row and the south pole row
    if bottom.any():
        fy = np.where(bottom, np.float32(2.0) * (y - np.float32(h - 1)), fy)
        y0 = np.where(bottom, h, y0)
        y1 = np.where(bottom, h + 1, y1)
    fy = np.clip(fy, 0.0, 1.0).astype(np.float32, copy=False)
    return y0 * stride, y1 * stride, fy


def _col_taps(u: np.ndarray, w: int) -> tuple[np.ndarray, np.ndarray]:
    """Left column of the pair around ``u`` (the right is +1: the wrap column) and weight."""
    x = np.asarray(u, np.float32) * np.float32(w) - np.float32(0.5)
    x0 = np.floor(x)
    fx = (x - x0).astype(np.float32)
    return x0.astype(np.int64) % w, fx


class LatLongSampler:
    """Bilinear lookups in a lat-long image ``(H, W, C)`` float32.

    Longitude wraps; latitude is padded with one virtual row above the first
    and one below the last, each the mean of its neighbouring row, placed at
    the poles (half a texel beyond the row centres). This is exact at the
    poles (one value, whatever the longitude) and finite everywhere.
    """

    def __init__(self, image: np.ndarray, convention: Convention = DEFAULT_CONVENTION,
                 rotate: float = 0.0):
        h, w, c = image.shape
        self.h, self.w, self.c = h, w, c
        self.convention, self.rotate = convention, rotate
        pad = np.empty((h + 2, w + 1, c), np.float32)
        pad[1:-1, :w] = image
        pad[0, :w] = image[0].mean(axis=0, dtype=np.float64).astype(np.float32)
        pad[-1, :w] = image[-1].mean(axis=0, dtype=np.float64).astype(np.float32)
        pad[:, w] = pad[:, 0]  # longitude wrap column
        self.flat = pad.reshape(-1, c)
        self.stride = w + 1

    def row_taps(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offsets (into the flat padded image) of the two rows around ``v_img``, and the weight."""
        return _row_taps(v, self.h, self.w)

    def col_taps(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Left column index (the right one is +1 thanks to the wrap column) and weight."""
        return _col_taps(u, self.w)

    def gather(self, row0, row1, fy, x0, fx, out: np.ndarray | None = None) -> np.ndarray:
        """Bilinear values from row and column taps (all broadcast together), into ``out``."""
        flat = self.flat
        i = row0 + x0
        a = flat.take(i, axis=0)
        b = flat.take(i + 1, axis=0)
        b -= a
        b *= fx[..., None]
        a += b                                # a + fx (b - a): exact for constants
        i = row1 + x0
        c = flat.take(i, axis=0)
        d = flat.take(i + 1, axis=0)
        d -= c
        d *= fx[..., None]
        c += d
        c -= a
        c *= fy[..., None]
        return np.add(a, c, out=out)

    def sample_uv(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Values ``(..., C)`` at ``u`` in [0, 1) and ``v_img`` in [0, 1]."""
        row0, row1, fy = self.row_taps(v)
        x0, fx = self.col_taps(u)
        return self.gather(row0, row1, fy, x0, fx)

    def sample(self, d: np.ndarray) -> np.ndarray:
        u, v = direction_to_latlong(d, self.convention, self.rotate)
        return self.sample_uv(u, v)


# ----------------------------------------------------------------------------- e2c

def auto_filter(src_w: int, face: int) -> tuple[str, int]:
    """The filter (and supersampling count per axis) for a source and face size.

    Source texels per face texel at the equator is ``(W / 4) / N``. At 2 or
    more, ``area`` (integrate the source over each cube texel); above 1,
    ``supersample`` with ``ceil`` of that ratio per axis; else ``bilinear``.
    """
    ratio = (src_w / 4.0) / face
    if ratio >= 2.0:
        return "area", 0
    if ratio > 1.0:
        return "supersample", math.ceil(ratio)
    return "bilinear", 0


def _face_blocks(n: int) -> list[tuple[int, int, int]]:
    rows = max(1, _ROWS_PER_BLOCK_TEXELS // n)
    return [(f, r0, min(n, r0 + rows)) for f in range(6) for r0 in range(0, n, rows)]


@lru_cache(maxsize=2)
def _centre_taps(n: int, h: int, w: int, convention: str, rotate: float) -> dict:
    """Bilinear taps of every face texel centre into an H x W source (cached, read-only).

    On the four side faces the longitude depends only on the column (y does
    not enter atan2, and rotation is about +Y) and the latitude
    ``acos(-tc / |d|)`` is the same on all four: the latitude taps are
    computed once and the longitude taps once per face and column. -Y is +Y
    mirrored top to bottom. Like py360convert's grids, the taps are cached
    for the last two geometries (a batch of same-sized bakes pays once).
    """
    t = (2.0 * (np.arange(n, dtype=np.float64) + 0.5) / n - 1.0).astype(np.float32)
    sc, tc = t[None, :], t[:, None]
    side_v = np.arccos(np.clip(-tc / np.sqrt(np.float32(1.0) + sc * sc + tc * tc), -1.0, 1.0))
    side_v = (side_v * np.float32(1.0 / math.pi)).astype(np.float32)
    side_rows = _row_taps(side_v, h, w)
    taps = {}
    for face in (0, 1, 4, 5):
        d = face_directions(face, n, t, np.zeros_like(t))  # the centre row: u by column
        u, _ = direction_to_latlong(d, convention, rotate)
        taps[face] = side_rows + _col_taps(u[None, :], w)
    # -Y is +Y mirrored top to bottom: the same (x, z) with y negated, so the same
    # longitude and the complementary latitude on the mirrored row
    u, v = direction_to_latlong(face_directions(2, n), convention, rotate)
    taps[2] = _row_taps(v, h, w) + _col_taps(u, w)
    taps[3] = _row_taps(np.float32(1.0) - v[::-1], h, w) + _col_taps(np.ascontiguousarray(u[::-1]), w)
    for arrays in taps.values():
        for arr in arrays:
            arr.setflags(write=False)
    return taps


def _bilinear_centres(sampler: LatLongSampler, n: int, out: np.ndarray, threads: int) -> None:
    """One bilinear tap at every face texel centre (taps from :func:`_centre_taps`)."""
    taps = _centre_taps(n, sampler.h, sampler.w, sampler.convention, float(sampler.rotate))

    def work(block):
        face, r0, r1 = block
        row0, row1, fy, x0, fx = taps[face]
        rows = slice(r0, r1)
        sampler.gather(row0[rows], row1[rows], fy[rows], x0[rows] if x0.shape[0] > 1 else x0,
                       fx[rows] if fx.shape[0] > 1 else fx, out=out[face, r0:r1])

    run_blocks(work, _face_blocks(n), threads)


def _bilinear_faces(sampler: LatLongSampler, n: int, samples: int, out: np.ndarray,
                    threads: int) -> None:
    """Each face texel from ``samples x samples`` stratified bilinear taps (1: the centre).

    Taps sit on a regular grid inside the texel and are weighted by the solid
    angle they stand for, ``(1 + sc^2 + tc^2)^(-3/2)``.
    """
    offsets = (np.arange(samples, dtype=np.float64) + 0.5) / samples

    if samples == 1:
        _bilinear_centres(sampler, n, out, threads)
        return

    def work(block):
        face, r0, r1 = block
        x = np.arange(n, dtype=np.float64)
        y = np.arange(r0, r1, dtype=np.float64)
        acc = np.zeros((r1 - r0, n, sampler.c), np.float64)
        wsum = np.zeros((r1 - r0, n, 1), np.float64)
        for oy in offsets:
            tc = (2.0 * (y + oy) / n - 1.0)[:, None]
            for ox in offsets:
                sc = (2.0 * (x + ox) / n - 1.0)[None, :]
                wgt = (1.0 + sc * sc + tc * tc) ** -1.5
                val = sampler.sample(face_directions(face, n, sc.astype(np.float32),
                                                     tc.astype(np.float32)))
                acc += wgt[..., None] * val
                wsum += wgt[..., None]
        out[face, r0:r1] = acc / wsum

    run_blocks(work, _face_blocks(n), threads)


def _latlong_row_weights(h: int) -> np.ndarray:
    """Relative solid angle of each lat-long row: cos(theta0) - cos(theta1) (float64)."""
    edges = np.cos(np.pi * np.arange(h + 1, dtype=np.float64) / h)
    return edges[:-1] - edges[1:]


def _box_reduce_latlong(image: np.ndarray, f: int) -> np.ndarray:
    """Merge f x f texels of a lat-long image into one, weighting rows by solid angle.

    Exact integration: the result is the solid-angle weighted mean of the source
    over each merged texel. Works through row blocks (float64 only per block).
    """
    h, w, c = image.shape
    hr, wr = h // f, w // f
    wrow = _latlong_row_weights(h)
    out = np.empty((hr, wr, c), np.float32)
    for r in range(hr):
        block = image[r * f:(r + 1) * f].reshape(f, wr, f, c).astype(np.float64)
        wts = wrow[r * f:(r + 1) * f]
        ref = block[:1, :, :1]
        dev = ((block - ref) * wts[:, None, None, None]).sum(axis=(0, 2)) / (wts.sum() * f)
        out[r] = ref[0, :, 0] + dev
    return out


def area_plan(src_w: int, src_h: int, n: int) -> tuple[int, int]:
    """(reduction factor f, taps per axis k) of the area filter for a source and face size.

    ``f`` is the largest divisor of both source sizes not above ``ratio / 8``
    (ratio = source texels per face texel at the equator, ``W / 4 / N``), so
    that 8 to 16 reduced texels span a face texel; ``k = ceil(ratio / f)``
    taps per axis then sample the reduced source at least once per texel.
    """
    ratio = (src_w / 4.0) / n
    f = max(1, int(ratio // 8))
    while f > 1 and (src_h % f or src_w % f):
        f -= 1
    k = int(min(16, max(2, math.ceil(ratio / f))))
    return f, k


def _area_faces(image: np.ndarray, n: int, convention: str, rotate: float,
                out: np.ndarray, threads: int) -> dict:
    """Integrate the source over each cube texel's solid angle.

    The source is first box-reduced by an integer factor ``f`` (an exact
    solid-angle weighted mean over each merged block), then each face texel
    is integrated by ``k x k`` stratified bilinear taps of the reduced source,
    weighted by the solid angle each tap stands for, with taps no further
    apart than a reduced source texel (see :func:`area_plan`). Downsampling
    thus neither aliases (the reduction averages everything) nor misses
    source texels (the taps are dense enough).
    """
    h, w, _ = image.shape
    f, k = area_plan(w, h, n)
    src = _box_reduce_latlong(image, f) if f > 1 else image
    sampler = LatLongSampler(src, convention, rotate)
    _bilinear_faces(sampler, n, k, out, threads)
    return {"area_reduce": f, "samples": k}


def equirect_to_cube(image: np.ndarray, size: int, *, convention: Convention = DEFAULT_CONVENTION,
                     rotate: float = 0.0, filter: Filter = "auto", samples: int | None = None,
                     threads: int | None = None) -> tuple[np.ndarray, dict]:
    """Six faces ``(6, N, N, C)`` float32 from a lat-long image ``(H, W, C)`` float32.

    ``filter``: ``bilinear`` (one tap at each texel centre), ``supersample``
    (``samples x samples`` stratified taps per texel, default 4),
    ``area`` (the source integrated over each texel's solid angle; meant for
    sources finer than the faces) or ``auto`` (see :func:`auto_filter`).
    The input must be finite (see :func:`bakery.ops.fill.fill_nonfinite`).
    Returns the faces and what ran: ``{"filter", "samples"}`` (taps per axis)
    and for ``area`` the source reduction factor ``area_reduce``.
    """
    check_choice("filter", filter, FILTERS)
    check_choice("convention", convention, CONVENTIONS)
    if not math.isfinite(rotate):
        raise UsageError(f"rotate must be a finite number of degrees, not {rotate}")
    if not isinstance(size, int) or size < 1 or size > MAX_FACE_SIZE:
        raise UsageError(f"face size {size} is out of range", hint=f"use 1 to {MAX_FACE_SIZE}")
    image = np.asarray(image, np.float32)
    if image.ndim == 2:
        image = image[:, :, None]
    h, w, c = image.shape
    check_latlong_shape(h, w)
    if samples is not None and not 1 <= samples <= 32:
        raise UsageError(f"samples {samples} per axis is out of range", hint="use 1 to 32")
    chosen, auto_samples = auto_filter(w, size) if filter == "auto" else (filter, 0)
    if chosen == "supersample":
        samples = samples or auto_samples or 4
    out = np.empty((6, size, size, c), np.float32)
    threads = threads or default_threads()
    ran = {"filter": chosen, "samples": samples if chosen == "supersample" else 1}
    if chosen == "area":
        ran.update(_area_faces(image, size, convention, rotate, out, threads))
    else:
        _bilinear_faces(LatLongSampler(image, convention, rotate), size, ran["samples"], out,
                        threads)
    return out, ran


# ----------------------------------------------------------------------------- error figures

def latlong_mean(image: np.ndarray) -> np.ndarray:
    """Solid-angle weighted mean (float64 per channel) of a lat-long image ``(H, W, C)``."""
    wrow = _latlong_row_weights(image.shape[0])
    row_means = image.mean(axis=1, dtype=np.float64)
    return (row_means * wrow[:, None]).sum(axis=0) / wrow.sum()


def cube_mean(faces: np.ndarray) -> np.ndarray:
    """Solid-angle weighted mean (float64 per channel) of six faces ``(6, N, N, C)``."""
    omega = texel_solid_angles(faces.shape[1]).astype(np.float32)[..., None]
    total = np.zeros(faces.shape[3], np.float64)
    for f in range(6):
        total += (faces[f] * omega).sum(axis=(0, 1), dtype=np.float64)
    return total / (4.0 * np.pi)


def energy_error(image: np.ndarray, faces: np.ndarray) -> dict:
    """How far the cube's mean radiance is from the source's (relative, worst channel).

    The solid-angle weighted mean of the faces should equal the sin-weighted
    mean of the lat-long source; the gap estimates the filter's bias.
    """
    src = latlong_mean(image)
    cube = cube_mean(faces)
    scale = np.maximum(np.abs(src), 1e-300)
    rel = np.abs(cube - src) / scale
    return {"mean_radiance_rel_error": float(rel.max())}


# ----------------------------------------------------------------------------- mips

def cube_mips(faces: np.ndarray) -> list[np.ndarray]:
    """Mip levels below ``faces`` ``(6, N, N, C)``: 2x2 means weighted by texel solid angle.

    Odd sizes round down (as graphics APIs do: level size ``max(1, N >> i)``);
    the weights are the exact solid angles of the finer level's texels, so the
    solid-angle weighted mean of every level equals that of level 0.
    """
    levels = []
    level = faces
    while level.shape[1] > 1:
        n = level.shape[1]
        m = n // 2
        omega = texel_solid_angles(n)[: 2 * m, : 2 * m]
        wgt = omega.reshape(m, 2, m, 2)
        wsum = wgt.sum(axis=(1, 3))
        nxt = np.empty((6, m, m, level.shape[3]), np.float32)
        for f in range(6):
            block = level[f, : 2 * m, : 2 * m].reshape(m, 2, m, 2, -1)
            ref = block[:, :1, :, :1]  # deviations from one texel: constants stay exact
            dev = ((block - ref) * wgt[..., None]).sum(axis=(1, 3)) / wsum[..., None]
            nxt[f] = ref[:, 0, :, 0] + dev
        levels.append(nxt)
        level = nxt
    return levels


# ----------------------------------------------------------------------------- layouts


# (column, row, rotated 180 degrees) of each face in each single-image layout
_LAYOUT_CELLS = {
    "hcross": ((4, 3), [(2, 1, False), (0, 1, False), (1, 0, False), (1, 2, False),
                        (1, 1, False), (3, 1, False)]),
    "vcross": ((3, 4), [(2, 1, False), (0, 1, False), (1, 0, False), (1, 2, False),
                        (1, 1, False), (1, 3, False)]),
    "vcross-fnz": ((3, 4), [(2, 1, False), (0, 1, False), (1, 0, False), (1, 2, False),
                            (1, 1, False), (1, 3, True)]),
    "strip": ((6, 1), [(i, 0, False) for i in range(6)]),
    "vstrip": ((1, 6), [(0, i, False) for i in range(6)]),
}


def assemble(faces: np.ndarray, layout: str) -> np.ndarray:
    """One image of ``faces`` ``(6, N, N, C)`` in a cross or strip layout (empty cells 0)."""
    check_choice("layout", layout, tuple(_LAYOUT_CELLS))
    (cols, rows), cells = _LAYOUT_CELLS[layout]
    _, n, _, c = faces.shape
    img = np.zeros((rows * n, cols * n, c), np.float32)
    for f, (cx, cy, rot) in enumerate(cells):
        face = faces[f, ::-1, ::-1] if rot else faces[f]
        img[cy * n:(cy + 1) * n, cx * n:(cx + 1) * n] = face
    return img


def detect_layout(h: int, w: int) -> str:
    """The single-image layout implied by an aspect ratio (vcross for 3:4)."""
    for name, ((cols, rows), _) in _LAYOUT_CELLS.items():
        if name == "vcross-fnz":
            continue
        if w * rows == h * cols and w % cols == 0:
            return name
    raise BakeError(f"a {w} x {h} image is neither a cross (4:3, 3:4) nor a strip (6:1, 1:6)",
                    hint="give --layout, or six face files with --layout faces")


def split(image: np.ndarray, layout: str) -> np.ndarray:
    """The six faces ``(6, N, N, C)`` of a cross or strip image: the inverse of :func:`assemble`."""
    check_choice("layout", layout, tuple(_LAYOUT_CELLS))
    (cols, rows), cells = _LAYOUT_CELLS[layout]
    h, w, c = image.shape
    if w * rows != h * cols or w % cols:
        raise BakeError(f"a {w} x {h} image does not fit the {layout} layout ({cols}:{rows})",
                        hint="check --layout")
    n = w // cols
    faces = np.empty((6, n, n, c), np.float32)
    for f, (cx, cy, rot) in enumerate(cells):
        face = image[cy * n:(cy + 1) * n, cx * n:(cx + 1) * n]
        faces[f] = face[::-1, ::-1] if rot else face
    return faces
