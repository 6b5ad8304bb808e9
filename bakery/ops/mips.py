"""Mip chains: the one rule for level sizes, the filters that make each level, and the
kinds of data a chain holds (:func:`mip_chain`, the one mip stage of every 2D output).

**Level sizes.** Level ``i`` of a ``W x H`` image is ``max(1, floor(W / 2^i))`` x
``max(1, floor(H / 2^i))``, down to 1 x 1: ``floor(log2(max(W, H))) + 1`` levels. This is the
rule of KTX 2.0, DDS / Direct3D, Vulkan and OpenGL, and OpenEXR's ``ROUND_DOWN``; every mip
maker (normal maps, cube maps) and every writer (KTX2, DDS, the mipmapped EXR, the
``_mipN`` files) takes its sizes from :func:`level_size`. 3 x 5 has 3 levels: 3 x 5, 1 x 2,
1 x 1.

**Each level is made from the level above** (as ``ktx create``, basisu and NVTT do), one
axis at a time (rows, then columns): ``n`` texels become ``m = max(1, n // 2)``; a side
already 1 stays as it is.

**Filters** (:data:`MIP_FILTERS`). ``box`` is the exact footprint average: texel ``j`` of
``m`` covers ``[j n / m, (j + 1) n / m)`` of the finer texels, each weighted by the length
(in 2D the area) it overlaps. For an even ``n`` that is the 2 x 2 mean (in float32); for an
odd ``n = 2 m + 1`` each texel reads 3 texels with weights ``(m - j, m, j + 1) / n`` (the
polyphase box NVIDIA Texture Tools uses for odd sizes). The other filters are continuous
kernels ``k(x)``, ``x`` in units of the coarser level's texels, stretched to the reduction
``s = n / m`` (2 for even sides, a little more for odd ones) and point-sampled at the finer
texel centres, as basisu's resampler and stb_image_resize do: output ``j`` (centre
``c = (j + 1/2) s`` in finer texels) weighs finer texel ``i`` by ``k((i + 1/2 - c) / s)``,
the weights of each output texel divided by their sum (so they sum to 1 and keep constants;
even sides: the weights are symmetric, so a linear ramp is kept too):

============ ============ ==============================================================
filter       support |x|  k(x)
============ ============ ==============================================================
triangle     1            ``1 - |x|`` (even sides: taps ``1 3 3 1 / 8``)
kaiser       3            ``sinc(x) I0(alpha sqrt(1 - (x / 3)^2)) / I0(alpha)``, alpha 4
                          (NVTT's Kaiser mip filter: width 3, alpha 4, stretch 1)
lanczos3     3            ``sinc(x) sinc(x / 3)``
mitchell     2            Mitchell-Netravali cubic, B = C = 1/3
============ ============ ==============================================================

with ``sinc(x) = sin(pi x) / (pi x)`` and ``I0`` the modified Bessel function of order 0.
Taps beyond the edge are read by the **wrap** rule (:data:`MIP_WRAPS`): ``clamp`` repeats
the edge texel, ``wrap`` the opposite side (tiling textures), ``mirror`` the image
reflected about its edge (texel -1 is texel 0, as mirrored-repeat addressing reads). The
box footprint never leaves the image, so the wrap does not change it. Weights are found in
float64, the levels summed in float32.

**Clamping.** ``kaiser``, ``lanczos3`` and ``mitchell`` have negative lobes and overshoot
near edges. With ``value_range`` (the bakes pass ``(0, 1)`` for 8- and 16-bit sources,
nothing for float files, which keep their overshoot) the ``color``, ``data``,
``roughness`` and ``alpha-cutout`` levels are clipped to it, and the clipped values
counted; normal maps are renormalised instead. sRGB colour is clipped in linear light
(``[0, 1]`` is ``[0, 1]`` in both encodings).

**Kinds** (:data:`MIP_KINDS`): see :func:`mip_chain`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np


def level_count(width: int, height: int) -> int:
    """Levels of a full chain of a ``width`` x ``height`` image, down to 1 x 1."""
    return max(int(width), int(height), 1).bit_length()


def level_size(width: int, height: int, level: int) -> tuple[int, int]:
    """``(width, height)`` of mip ``level`` (0: the image itself): ``max(1, N >> level)``."""
    return max(1, int(width) >> level), max(1, int(height) >> level)


def level_sizes(width: int, height: int) -> list[tuple[int, int]]:
    """Every level's ``(width, height)``, level 0 first, down to 1 x 1."""
    return [level_size(width, height, i) for i in range(level_count(width, height))]


def box_taps(n: int, m: int) -> tuple[np.ndarray, np.ndarray]:
    """The box filter from ``n`` texels to ``m`` (``m = max(1, n // 2)``) along one axis:
    ``(index, weight)``, each ``(m, 3)``: output ``j`` is ``sum_k weight[j, k] *
    in[index[j, k]]``; the weights of a row sum to 1 (float64, unused taps weigh 0)."""
    if n == m:
        idx = np.repeat(np.arange(m)[:, None], 3, axis=1)
        wgt = np.zeros((m, 3))
        wgt[:, 0] = 1.0
        return idx, wgt
    j = np.arange(m)
    idx = np.minimum(2 * j[:, None] + np.arange(3)[None, :], n - 1)
    if n == 2 * m:
        wgt = np.tile([0.5, 0.5, 0.0], (m, 1))
    elif n == 2 * m + 1:
        wgt = np.stack([m - j, np.full(m, m), j + 1], axis=1) / float(n)
    else:
        raise ValueError(f"a mip level of {n} texels has {max(1, n // 2)}, not {m}")
    return idx, wgt


def _down_axis(image: np.ndarray, axis: int) -> np.ndarray:
    """``image`` (float32) filtered to the next level's size along ``axis``."""
    n = image.shape[axis]
    m = max(1, n // 2)
    if m == n:
        return image
    if n == 2 * m:
        shape = image.shape[:axis] + (m, 2) + image.shape[axis + 1:]
        return image.reshape(shape).mean(axis=axis + 1, dtype=np.float32)
    idx, wgt = box_taps(n, m)
    out = np.zeros(image.shape[:axis] + (m,) + image.shape[axis + 1:], np.float64)
    shape = [1] * image.ndim
    shape[axis] = m
    for k in range(3):
        out += np.take(image, idx[:, k], axis=axis) * wgt[:, k].reshape(shape)
    return out.astype(np.float32)


def downsample(image: np.ndarray) -> np.ndarray:
    """The next mip level of ``image`` ``(H, W, C)`` float32 (see the module docstring):
    ``(max(1, H // 2), max(1, W // 2), C)``; even sides: the 2 x 2 mean in float32."""
    image = np.asarray(image, np.float32)
    h, w = image.shape[:2]
    if h % 2 == 0 and w % 2 == 0:
        return image.reshape(h // 2, 2, w // 2, 2, -1).mean(axis=(1, 3), dtype=np.float32)
    return _down_axis(_down_axis(image, 0), 1)


def footprint_cells(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cells where the texels of an ``n``-texel axis and those of its next level
    (``m = max(1, n // 2)``) overlap, for exact area or solid-angle weights: ``(edges,
    fine, coarse)``, the cells' edges in units of the axis (0 to 1, float64, ``K + 1``) and
    each cell's finer and coarser texel (``K`` each, both non-decreasing)."""
    m = max(1, n // 2)
    # the edges i / n and j / m on the common denominator n m (exact integers)
    ticks = np.union1d(np.arange(n + 1) * m, np.arange(m + 1) * n)
    mid = (ticks[:-1] + ticks[1:])                       # twice each cell's middle
    fine = mid // (2 * m)
    coarse = mid // (2 * n)
    return ticks / float(n * m), fine, coarse


from bakery.values import MIP_FILTERS, MIP_KINDS, MIP_WRAPS

#: Kaiser window of the ``kaiser`` filter: half-width (coarser texels) and alpha (NVTT's
#: defaults ``kaiserWidth`` 3, ``kaiserAlpha`` 4, ``kaiserStretch`` 1).
KAISER_WIDTH = 3.0
KAISER_ALPHA = 4.0
#: The ``mitchell`` filter's B and C (Mitchell and Netravali's recommendation).
MITCHELL_B = MITCHELL_C = 1.0 / 3.0
#: Support (half-width, coarser texels) of each filter's kernel.
FILTER_SUPPORT = {"box": 0.5, "triangle": 1.0, "kaiser": KAISER_WIDTH, "lanczos3": 3.0,
                  "mitchell": 2.0}
#: The filters whose kernels go negative (their levels can overshoot the input's range).
NEGATIVE_LOBES = ("kaiser", "lanczos3", "mitchell")
#: The cutoff of ``alpha-cutout`` chains when none is given.
DEFAULT_ALPHA_CUTOFF = 0.5
_PAD_MODES = {"clamp": "edge", "wrap": "wrap", "mirror": "symmetric"}


def kernel(filter: str, x) -> np.ndarray:
    """The continuous kernel ``k(x)`` of ``filter`` (float64), ``x`` in coarser texels
    (the module docstring's table); 0 beyond the support."""
    x = np.abs(np.asarray(x, np.float64))
    if filter == "box":
        return np.where(x < 0.5, 1.0, np.where(x == 0.5, 0.5, 0.0))
    if filter == "triangle":
        return np.maximum(0.0, 1.0 - x)
    if filter == "lanczos3":
        return np.where(x < 3.0, np.sinc(x) * np.sinc(x / 3.0), 0.0)
    if filter == "kaiser":
        t = np.clip(1.0 - (x / KAISER_WIDTH) ** 2, 0.0, None)
        return np.where(x < KAISER_WIDTH,
                        np.sinc(x) * np.i0(KAISER_ALPHA * np.sqrt(t)) / np.i0(KAISER_ALPHA), 0.0)
    if filter == "mitchell":
        b, c = MITCHELL_B, MITCHELL_C
        x2, x3 = x * x, x * x * x
        near = ((12 - 9 * b - 6 * c) * x3 + (-18 + 12 * b + 6 * c) * x2 + (6 - 2 * b)) / 6
        far = ((-b - 6 * c) * x3 + (6 * b + 30 * c) * x2 + (-12 * b - 48 * c) * x
               + (8 * b + 24 * c)) / 6
        return np.where(x < 1.0, near, np.where(x < 2.0, far, 0.0))
    raise ValueError(f"mip filter {filter!r} is not one of {', '.join(MIP_FILTERS)}")


@functools.lru_cache(maxsize=256)
def filter_taps(n: int, filter: str) -> tuple[np.ndarray, np.ndarray]:
    """The weights that take ``n`` texels to ``m = max(1, n // 2)`` along one axis with
    ``filter``: ``(first, weight)``, output ``j`` being ``sum_t weight[j, t] *
    in[first[j] + t]`` (float64 weights, each row summing to 1; indices may fall outside
    ``0 .. n - 1``, where the wrap rule reads). ``m == n``: the identity. Remembered per
    ``(n, filter)`` (constants of the definition), so the arrays are read-only."""
    first, wgt = _taps(n, filter)
    first.setflags(write=False)
    wgt.setflags(write=False)
    return first, wgt


def _taps(n: int, filter: str) -> tuple[np.ndarray, np.ndarray]:
    m = max(1, n // 2)
    if m == n:
        return np.arange(m), np.ones((m, 1))
    if filter == "box":
        _, wgt = box_taps(n, m)
        return 2 * np.arange(m), wgt
    s = n / m
    support = FILTER_SUPPORT[filter] * s
    centre = (np.arange(m) + 0.5) * s
    first = np.floor(centre - support - 0.5).astype(np.int64) + 1
    last = np.ceil(centre + support - 0.5).astype(np.int64) - 1
    taps = int((last - first).max()) + 1
    pos = first[:, None] + np.arange(taps)[None, :]
    wgt = kernel(filter, (pos + 0.5 - centre[:, None]) / s)
    wgt = np.where(pos <= last[:, None], wgt, 0.0)
    return first, wgt / wgt.sum(axis=1, keepdims=True)


def _filter_axis(image: np.ndarray, axis: int, filter: str, wrap: str) -> np.ndarray:
    """``image`` (float32) filtered to the next level's size along ``axis``."""
    n = image.shape[axis]
    m = max(1, n // 2)
    if m == n:
        return image
    first, wgt = filter_taps(n, filter)
    taps = wgt.shape[1]
    before = max(0, -int(first.min()))
    after = max(0, int(first.max()) + taps - n)
    pad = [(0, 0)] * image.ndim
    pad[axis] = (before, after)
    padded = np.pad(image, pad, mode=_PAD_MODES[wrap])
    out = np.zeros(image.shape[:axis] + (m,) + image.shape[axis + 1:], np.float32)
    tmp = np.empty_like(out)
    shape = [1] * image.ndim
    shape[axis] = m
    even = n == 2 * m
    index = [slice(None)] * image.ndim
    for t in range(taps):
        if even:         # every row has the same weights: strided views, no gather
            start = int(first[0]) + t + before
            index[axis] = slice(start, start + 2 * m, 2)
            np.multiply(padded[tuple(index)], np.float32(wgt[0, t]), out=tmp)
        else:
            np.multiply(np.take(padded, first + t + before, axis=axis),
                        wgt[:, t].astype(np.float32).reshape(shape), out=tmp)
        out += tmp
    return out


def downsample_filtered(image: np.ndarray, filter: str = "box",
                        wrap: str = "clamp") -> np.ndarray:
    """The next mip level of ``image`` ``(H, W, C)`` float32 with ``filter`` and ``wrap``
    (the module docstring): ``box`` is :func:`downsample` exactly; the others filter the
    rows, then the columns."""
    if filter == "box":
        return downsample(image)
    image = np.asarray(image, np.float32)
    return _filter_axis(_filter_axis(image, 0, filter, wrap), 1, filter, wrap)


def alpha_coverage(alpha: np.ndarray, cutoff: float) -> float:
    """The fraction of texels whose ``alpha >= cutoff`` (what an alpha test keeps)."""
    alpha = np.asarray(alpha)
    return float(np.count_nonzero(alpha >= np.float32(cutoff))) / max(1, alpha.size)


def coverage_scale(alpha: np.ndarray, cutoff: float, target: float) -> float:
    """The factor ``a`` by which ``alpha`` (float32, values in [0, 1]) is scaled (then
    clipped to [0, 1]) so that the fraction of texels with ``alpha >= cutoff`` is as near
    ``target`` as one factor can make it: NVTT's ``scaleAlphaToCoverage``, solved exactly.

    The achievable coverages are those of the distinct alpha values ``v`` (``#(alpha >=
    v) / N``); the one nearest ``target`` is chosen (ties: the larger), and ``a`` puts
    ``v`` and the next smaller value ``w`` equally far above and below the cutoff:
    ``a = 2 cutoff / (v + w)`` (``w`` 0 below the smallest). NVTT finds the same threshold
    by bisection; sorting finds it in one step, deterministically."""
    flat = np.asarray(alpha, np.float32).reshape(-1)
    values, counts = np.unique(flat[flat > 0], return_counts=True)
    if not len(values):
        return 1.0
    values, counts = values[::-1].astype(np.float64), np.cumsum(counts[::-1])
    total = flat.size
    want = target * total
    if want < counts[0] / 2.0:              # nearer to no texel at all
        return min(1.0, 0.5 * cutoff / float(values[0]))
    pick = int(np.argmin(np.abs(counts - want) - 1e-9 * counts))
    below = float(values[pick + 1]) if pick + 1 < len(values) else 0.0
    return 2.0 * cutoff / (float(values[pick]) + below)


@dataclass
class MipChain:
    """A mip chain and what making it measured (:func:`mip_levels`), per level, level 0
    first.

    ``levels``: the images (as :func:`mip_chain` returns them). ``lengths`` (``normal``
    chains, else None): the length ``|mean|`` of each texel's filtered vector before it was
    renormalised, ``(h, w)`` float32 (level 0: the input's lengths), 1 where the footprint's
    normals agree and smaller the more they vary: the variance measure a roughness step
    takes in. ``alpha_scale`` / ``coverage`` (``alpha-cutout``): the factor each level's
    alpha was scaled by, and the fraction of its texels at or above the cutoff afterwards.
    ``clamped``: values clipped to ``value_range`` per level."""

    levels: list
    lengths: list | None = None
    alpha_scale: list = field(default_factory=list)
    coverage: list = field(default_factory=list)
    clamped: list = field(default_factory=list)


def _rebuilt_z(xy: np.ndarray) -> np.ndarray:
    """Unit-ish 3-vectors from X and Y: ``z = sqrt(max(0, 1 - x^2 - y^2))`` (float32)."""
    out = np.empty(xy.shape[:2] + (3,), np.float32)
    out[..., :2] = xy
    zz = np.float32(1.0) - xy[..., 0] * xy[..., 0] - xy[..., 1] * xy[..., 1]
    out[..., 2] = np.sqrt(np.maximum(zz, np.float32(0.0)))
    return out


def _lengths(vectors: np.ndarray) -> np.ndarray:
    return np.sqrt((vectors * vectors).sum(axis=2, dtype=np.float32))


def mip_levels(image: np.ndarray, *, kind: str = "data", filter: str = "box",
               wrap: str = "clamp", srgb: bool = False, levels: int | None = None,
               alpha_cutoff: float | None = None,
               value_range: tuple[float, float] | None = None,
               alpha_weighted: bool = False) -> MipChain:
    """:func:`mip_chain`, with what it measured per level (:class:`MipChain`)."""
    from bakery.ops.color import linear_to_srgb, srgb_to_linear
    from bakery.ops.vectors import unit_vectors

    if kind not in MIP_KINDS:
        raise ValueError(f"mip kind {kind!r} is not one of {', '.join(MIP_KINDS)}")
    if filter not in MIP_FILTERS:
        raise ValueError(f"mip filter {filter!r} is not one of {', '.join(MIP_FILTERS)}")
    if wrap not in MIP_WRAPS:
        raise ValueError(f"mip wrap {wrap!r} is not one of {', '.join(MIP_WRAPS)}")
    image = np.asarray(image, np.float32)
    if image.ndim == 2:
        image = image[..., None]
    h, w, c = image.shape
    count = level_count(w, h) if levels is None else max(1, min(int(levels), level_count(w, h)))
    if kind == "normal":
        if c not in (2, 3):
            raise ValueError(f"a normal-map chain takes 2 (X, Y) or 3 channels, not {c}")
        vectors = image if c == 3 else _rebuilt_z(image)
        chain = MipChain([image], [_lengths(vectors)])
        for _ in range(1, count):
            summed = downsample_filtered(vectors, filter, wrap)
            chain.lengths.append(_lengths(summed))
            vectors = unit_vectors(summed)
            chain.levels.append(vectors if c == 3 else np.ascontiguousarray(vectors[..., :2]))
        return chain
    alpha = c - 1 if c in (2, 4) and kind in ("color", "alpha-cutout") else None
    if kind == "alpha-cutout" and alpha is None:
        raise ValueError(f"an alpha-cutout chain needs an alpha channel (2 or 4 channels), "
                         f"not {c}")
    if alpha_cutoff is not None and kind != "alpha-cutout":
        raise ValueError("an alpha cutoff goes with kind alpha-cutout")
    cutoff = DEFAULT_ALPHA_CUTOFF if alpha_cutoff is None else float(alpha_cutoff)
    if kind == "alpha-cutout" and not 0.0 < cutoff <= 1.0:
        raise ValueError(f"the alpha cutoff must be in (0, 1], not {cutoff}")
    if alpha_weighted and alpha is None:
        raise ValueError("alpha weighting goes with a colour or alpha-cutout image with "
                         f"alpha (2 or 4 channels), not a {kind} image of {c}")
    colour = [i for i in range(c) if i != alpha]
    linear = srgb and kind in ("color", "alpha-cutout")
    clip = value_range if value_range is not None and filter in NEGATIVE_LOBES else None
    chain = MipChain([image], clamped=[0])
    work = image
    if linear:
        work = image.copy()
        work[..., colour] = srgb_to_linear(image[..., colour])
    weighted = None          # alpha weighting: the colour times alpha, filtered beside work
    if alpha_weighted:
        weighted = work[..., colour] * work[..., alpha:alpha + 1]
    if kind == "alpha-cutout":
        target = alpha_coverage(image[..., alpha], cutoff)
        chain.alpha_scale.append(1.0)
        chain.coverage.append(target)
    for _ in range(1, count):
        work = downsample_filtered(work, filter, wrap)
        clamped = 0
        if clip is not None:
            lo, hi = np.float32(clip[0]), np.float32(clip[1])
            clamped = int(np.count_nonzero((work < lo) | (work > hi)))
            if clamped:
                np.clip(work, lo, hi, out=work)
        if weighted is not None:
            weighted = downsample_filtered(weighted, filter, wrap)
            if clip is not None:
                np.clip(weighted, lo, hi, out=weighted)
            _unweight(work, weighted, colour, alpha)
        chain.clamped.append(clamped)
        out = work
        if linear:
            out = work.copy()
            out[..., colour] = linear_to_srgb(work[..., colour])
        if kind == "alpha-cutout":
            level_alpha = np.clip(work[..., alpha], 0.0, 1.0)
            scale = coverage_scale(level_alpha, cutoff, target)
            out = out.copy() if out is work else out
            out[..., alpha] = np.clip(level_alpha * np.float32(scale), np.float32(0.0),
                                      np.float32(1.0))
            chain.alpha_scale.append(scale)
            chain.coverage.append(alpha_coverage(out[..., alpha], cutoff))
        chain.levels.append(out)
    return chain


#: Filtered alpha below which an alpha-weighted texel keeps its unweighted colour.
WEIGHT_MIN_ALPHA = 1.0 / 4096.0


def _unweight(work: np.ndarray, weighted: np.ndarray, colour: list, alpha: int) -> None:
    """Set the colour of the filtered level ``work`` to the filtered colour-times-alpha
    ``weighted`` over its filtered alpha, where that alpha is at least
    :data:`WEIGHT_MIN_ALPHA` (a footprint with some coverage); elsewhere (transparent
    footprints) the colour stays the unweighted filter's."""
    a = work[..., alpha]
    seen = a >= np.float32(WEIGHT_MIN_ALPHA)
    safe = np.where(seen, a, np.float32(1.0))[..., None]
    work[..., colour] = np.where(seen[..., None], weighted / safe, work[..., colour])


def mip_chain(image: np.ndarray, *, kind: str = "data", filter: str = "box",
              wrap: str = "clamp", srgb: bool = False, levels: int | None = None,
              alpha_cutoff: float | None = None,
              value_range: tuple[float, float] | None = None,
              alpha_weighted: bool = False) -> list[np.ndarray]:
    """The mip chain of ``image`` ``(H, W, C)`` float32, level 0 (``image`` itself) first,
    ``levels`` levels (None: down to 1 x 1, :func:`level_sizes`): the one mip stage every
    2D output uses, chosen by the ``kind`` of data the image holds (:data:`MIP_KINDS`),
    each level filtered from the one above with ``filter`` and ``wrap`` (module docstring).

    * ``data`` and ``roughness``: filtered as stored;
    * ``color``: with ``srgb`` the colour channels are decoded to linear light, filtered,
      and encoded again; alpha (the last channel of 2- and 4-channel images) is linear;
      without ``srgb``, as ``data``;
    * ``normal``: 3-channel maps filtered as vectors and renormalised to unit length (a
      footprint whose vectors cancel becomes ``(0, 0, 1)``); 2-channel (X, Y; BC5) maps
      have ``z = sqrt(max(0, 1 - x^2 - y^2))`` rebuilt, are filtered and renormalised as
      3-vectors, and come back as X, Y (so both forms give the same unit vectors). The
      length each filtered vector had is :attr:`MipChain.lengths` (:func:`mip_levels`);
    * ``alpha-cutout``: colour as ``color``; alpha (linear) scaled per level, then clipped
      to [0, 1], so that the fraction of texels with alpha >= ``alpha_cutoff`` (default
      0.5) is as near level 0's as one factor can make it (:func:`coverage_scale`). The
      next level is made from the level's unscaled alpha, so the scales do not compound.

    ``alpha_weighted`` (``color`` and ``alpha-cutout`` images with alpha; NVTT's
    transparency alpha mode): the colour (linear, with ``srgb``) is filtered weighted by
    alpha -- colour times alpha filtered, then divided by the filtered alpha -- so the
    colour of transparent texels does not bleed into the visible ones; a footprint whose
    filtered alpha is below :data:`WEIGHT_MIN_ALPHA` keeps the unweighted colour. Off, the
    colour channels are filtered on their own (straight or premultiplied inputs alike).

    ``value_range`` ``(lo, hi)``: the negative-lobe filters' levels (not normal maps) are
    clipped to it. Raises ``ValueError`` for an unknown kind, filter or wrap, an alpha
    cutoff without ``alpha-cutout``, an ``alpha-cutout`` image without alpha, or alpha
    weighting of an image without alpha.
    """
    return mip_levels(image, kind=kind, filter=filter, wrap=wrap, srgb=srgb, levels=levels,
                      alpha_cutoff=alpha_cutoff, value_range=value_range,
                      alpha_weighted=alpha_weighted).levels
