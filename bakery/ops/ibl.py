"""Image-based lighting: GGX-prefiltered specular cube maps, irradiance (spherical harmonics
and a cosine-convolved cube) and the split-sum BRDF table.

Conventions:

* **Specular**: mip k holds the environment convolved with the GGX lobe of roughness
  ``r_k`` (perceptual; GGX alpha = r^2) with n = v = r (Karis' split sum):
  ``PF(n) = int L(l) K(l) dl / int K(l) dl``, ``K(l) = D(h) max(n.l, 0)``,
  ``h = normalize(n + l)``. ``r_k`` by the named roughness map
  (:data:`bakery.values.ROUGHNESS_MAPS`, :func:`mip_roughness`) for every mip, mip 0
  included, written into the outputs' metadata; a mip of r below
  :data:`MIN_FILTERED_ROUGHNESS` is the unfiltered cube (gltf, filament and unity give
  mip 0 r = 0; unreal gives it ``2^((2 - n) / 1.2)``, and filters it as Unreal does).
* **Sampling**: filtered importance sampling (Krivanek and Colbert): Hammersley points
  (fixed: the same bytes on every run), GGX half vectors, each lookup from the source mip
  whose texel solid angle matches the sample's (``0.5 log2(omega_s / omega_p) + 1``,
  trilinear, seamless). Bright texels (luminance above 8 x the environment's mean: a sun)
  are split off and their part of the lobe is summed exactly, texel by texel, so a small
  sun makes no fireflies and nothing is clamped: ``PF = FIS(L - E) + sum_j E_j omega_j
  K(l_j) / int K``. (This replaces multiple importance sampling of the environment: the
  bright part is not sampled at all, so its variance is zero.) The widest lobes (roughness
  >= 0.5 on small mips) are summed exactly over a 64 x 64-face copy of the source instead.
* **Irradiance**: spherical harmonics of order 2, real basis with the usual constants
  (Y00 = 0.282095, Y1m = 0.488603 (y, z, x), Y2m = 1.092548 xy, 1.092548 yz,
  0.315392 (3z^2 - 1), 1.092548 xz, 0.546274 (x^2 - y^2)), coefficients of the radiance
  ``L_lm`` and of the irradiance ``E_lm = A_l L_lm`` (A = pi, 2pi/3, pi/4: the clamped
  cosine), so ``E(n) = sum E_lm Y_lm(n)``; a constant environment c gives E = pi c. The
  irradiance cube stores ``E(n) / pi`` (the radiance a white Lambertian surface sends
  back), so a constant environment gives the constant.
* **BRDF table**: the split-sum scale A and bias B of GGX with Smith height-correlated
  visibility, ``specular = F0 A + B``, at ``u = n.v``, ``v = roughness`` (texel centres,
  v up as docs/conventions.md section 1); ``multiple_scattering`` stores (B, A + B) as
  Filament does, with which ``mix(R, G, F0) * (1 + F0 (1 / G - 1))`` is energy conserving
  (a white furnace returns 1).

All arithmetic that accumulates is float64 (kernels) or float32 over float32 images.
"""

from __future__ import annotations

import math

import numpy as np

from bakery.ops import cube
from bakery.values import RoughnessMap

SUN_FACTOR = 8.0
MAX_SUN_TEXELS = 4096
#: mips of roughness >= EXACT_ROUGHNESS whose texels x EXACT_SOURCE-face source texels fit
#: EXACT_BUDGET are summed exactly (sampling the widest lobes is where FIS errs most)
EXACT_ROUGHNESS = 0.5
EXACT_SOURCE = 64
EXACT_BUDGET = 64_000_000
#: the most lobe evaluations one ``ibl`` or ``brdf`` bake makes unless
#: ``BAKERY_MAX_LOOKUPS`` says otherwise (some 11 minutes at the 15 million filtered samples
#: per second measured on 2 cores): a bigger bake is refused before any work
MAX_LOOKUPS = 10_000_000_000
#: an exactly summed (direction, source texel) pair costs about this many filtered samples
EXACT_PAIR_COST = 1 / 16
#: bytes a bake holds per texel of the source cube and of the specular mip 0, per channel
#: and fixed (float64 copies, directions, padded mip chains; measured peaks: 200-240 and
#: 130-150 bytes a texel for RGB)
SOURCE_BYTES = (60, 60)
OUTPUT_BYTES = (48, 48)
#: values of a BRDF table's split sum evaluated at a time (n.v columns x samples): its
#: float64 temporaries stay near 10 x 8 bytes x this
BRDF_BLOCK = 1 << 21
#: mips of lower roughness are the unfiltered cube: GGX alpha below 1e-4 (the filter's
#: floor) is a lobe narrower than a texel of faces up to 8192 (Unreal's filter: 0.01 too)
MIN_FILTERED_ROUGHNESS = 0.01


def mip_roughness(roughness_map: RoughnessMap, levels: int) -> list[float]:
    """Perceptual roughness of each of ``levels`` mips m = 0 .. n - 1 by ``roughness_map``
    (one of :data:`bakery.values.ROUGHNESS_MAPS`):
    gltf ``r = m / (n - 1)``; filament ``r = 1 - sqrt(1 - m / (n - 1))``; unity
    ``m = 6 r (1.7 - 0.7 r)`` (mips beyond 6 are r = 1); unreal, anchored at the 1x1 mip:
    ``m = n - 1 - (1 - 1.2 log2 r)``, clamped to 1 (so its mip 0 is ``2^((2 - n) / 1.2)``;
    the others' mip 0 is 0)."""
    out = []
    last = max(levels - 1, 1)
    for m in range(levels):
        t = m / last
        if roughness_map == "gltf":
            r = t
        elif roughness_map == "filament":
            r = 1.0 - math.sqrt(max(0.0, 1.0 - t))
        elif roughness_map == "unity":
            q = 2.89 - 2.8 * min(m, 6) / 6.0
            r = (1.7 - math.sqrt(max(q, 0.0))) / 1.4
        elif roughness_map == "unreal":
            r = 2.0 ** ((1.0 - (levels - 1 - m)) / 1.2)
        else:
            raise ValueError(f"unknown roughness map {roughness_map}")
        out.append(float(min(max(r, 0.0), 1.0)))
    return out


def max_lookups() -> int:
    """The most lobe evaluations one bake may make: ``BAKERY_MAX_LOOKUPS`` or
    :data:`MAX_LOOKUPS`."""
    import os

    from bakery.errors import UsageError

    text = os.environ.get("BAKERY_MAX_LOOKUPS", "")
    try:
        return int(float(text)) if text else MAX_LOOKUPS
    except ValueError:
        raise UsageError(f"BAKERY_MAX_LOOKUPS must be a number, not '{text}'") from None


def specular_work(size: int, samples: int, roughness_map: RoughnessMap, *,
                  source_face: int | None = None, check: int = 0,
                  irradiance_size: int = 0) -> float:
    """Lobe evaluations (filtered samples; exact pairs at :data:`EXACT_PAIR_COST`) of
    :func:`specular_cube` at ``size`` with ``samples`` (the exact sums of the bright texels,
    known only once the source is split, aside: at most :data:`MAX_SUN_TEXELS` pairs a
    texel), with the ``check`` directions per mip against the brute-force reference and an
    irradiance cube of ``irradiance_size`` where ``source_face`` is known."""
    n_levels = int(size).bit_length()
    roughness = mip_roughness(roughness_map, n_levels)
    coarse = 6 * min(EXACT_SOURCE, source_face or EXACT_SOURCE) ** 2
    work = 0.0
    for level in range(n_levels):
        texels = 6 * max(1, size >> level) ** 2
        if roughness[level] < MIN_FILTERED_ROUGHNESS:
            continue
        if roughness[level] >= EXACT_ROUGHNESS and texels * coarse <= EXACT_BUDGET:
            work += texels * coarse * EXACT_PAIR_COST
        else:
            work += float(texels) * samples
    if source_face:
        source = 6 * source_face ** 2
        for level in range(n_levels):
            if roughness[level] >= MIN_FILTERED_ROUGHNESS:
                work += min(check, 6 * max(1, size >> level) ** 2) * source * EXACT_PAIR_COST
        work += 6 * irradiance_size ** 2 * 6 * min(source_face, 32) ** 2 * EXACT_PAIR_COST
    return work


def check_specular_budget(size: int, samples: int, roughness_map: RoughnessMap, *,
                          source_face: int | None = None, channels: int = 4, check: int = 0,
                          irradiance_size: int = 0) -> None:
    """Refuse (:class:`~bakery.errors.BakeError`, before any work) an ``ibl`` bake whose
    cubes are beyond the image sample budget, whose memory (:data:`SOURCE_BYTES`,
    :data:`OUTPUT_BYTES`) is beyond this machine's, or whose lobe evaluations
    (:func:`specular_work`) are beyond :func:`max_lookups`; each message names the
    options to lower. ``source_face`` None: the source's part is checked later."""
    from bakery.errors import BakeError, named
    from bakery.io.budget import available_memory, sample_budget

    budget = sample_budget()
    cubes = [(size, named("size"), "the specular cube")]
    if source_face:
        cubes.append((source_face, named("source_size"), "the source cube"))
    for face, option, what in cubes:
        values = 6 * face * face * channels
        if values > budget:
            raise BakeError(f"{what} ({option} {face}: 6 x {face} x {face} x {channels} "
                            f"channels = {values:,} samples) is beyond bakery's budget of "
                            f"{budget:,} samples", hint=f"lower {option}, or raise the budget "
                            "with --max-samples N or BAKERY_MAX_SAMPLES=N")
    need = 6 * size * size * (OUTPUT_BYTES[0] + OUTPUT_BYTES[1] * channels)
    if source_face:
        need += 6 * source_face ** 2 * (SOURCE_BYTES[0] + SOURCE_BYTES[1] * channels)
    have = available_memory()
    if have is not None and need > have:
        raise BakeError(f"an ibl bake of {named('size')} {size}" + (f" from {source_face}^2 "
                        "source faces" if source_face else "") + f" needs about "
                        f"{need / 2**30:.1f} GiB, and {have / 2**30:.1f} GiB are available",
                        hint=f"lower {named('size')} or {named('source_size')}, or free memory")
    work = specular_work(size, samples, roughness_map, source_face=source_face, check=check,
                         irradiance_size=irradiance_size)
    limit = max_lookups()
    if work > limit:
        raise BakeError(f"this ibl bake would make about {work:,.0f} lobe evaluations "
                        f"({named('size')} {size}, {named('samples')} {samples}"
                        + (f", {source_face}^2 source faces, {named('check')} {check}"
                           if source_face else "") + f"), more than the limit of {limit:,}",
                        hint=f"lower {named('samples')} or {named('size')} (or {named('check')}, "
                             f"{named('source_size')}), or raise the limit with "
                             "BAKERY_MAX_LOOKUPS")


def check_brdf_budget(size: int, samples: int) -> None:
    """Refuse (:class:`~bakery.errors.BakeError`, before any work) a BRDF table of more
    than :func:`max_lookups` evaluations (``size^2 x samples``)."""
    from bakery.errors import BakeError, named

    work = size * size * samples
    limit = max_lookups()
    if work > limit:
        raise BakeError(f"a BRDF table of {named('size')} {size} with {named('samples')} "
                        f"{samples} is {work:,} evaluations, more than the limit of {limit:,}",
                        hint=f"lower {named('size')} or {named('samples')} (a 128 table of 1024 "
                             "samples is what engines ship), or raise the limit with "
                             "BAKERY_MAX_LOOKUPS")


def hammersley(m: int) -> np.ndarray:
    """``m`` Hammersley points ``(m, 2)`` float64: (i / m, radical inverse of i in base 2)."""
    i = np.arange(m, dtype=np.uint64)
    bits = i.copy()
    bits = ((bits << np.uint64(16)) | (bits >> np.uint64(16))) & np.uint64(0xFFFFFFFF)
    bits = ((bits & np.uint64(0x55555555)) << np.uint64(1)) | ((bits & np.uint64(0xAAAAAAAA)) >> np.uint64(1))
    bits = ((bits & np.uint64(0x33333333)) << np.uint64(2)) | ((bits & np.uint64(0xCCCCCCCC)) >> np.uint64(2))
    bits = ((bits & np.uint64(0x0F0F0F0F)) << np.uint64(4)) | ((bits & np.uint64(0xF0F0F0F0)) >> np.uint64(4))
    bits = ((bits & np.uint64(0x00FF00FF)) << np.uint64(8)) | ((bits & np.uint64(0xFF00FF00)) >> np.uint64(8))
    return np.stack([i.astype(np.float64) / m, bits.astype(np.float64) / 2.0 ** 32], 1)


def ggx_lobe_integral(alpha: float, steps: int = 200_000) -> float:
    """``int D(h) max(n.l, 0) dl`` over the sphere of l (n = v; h halfway): the
    normalisation of the exactly summed bright texels (midpoint rule in theta_l)."""
    a2 = alpha * alpha
    theta = (np.arange(steps) + 0.5) * (0.5 * math.pi / steps)
    nh = np.cos(theta / 2)
    d = a2 / (math.pi * (nh * nh * (a2 - 1.0) + 1.0) ** 2)
    return float(np.sum(d * np.cos(theta) * 2 * math.pi * np.sin(theta)) * (0.5 * math.pi / steps))


def texel_directions(n: int) -> np.ndarray:
    """Unit directions ``(6 n n, 3)`` float64 of every texel of an ``n x n`` cube."""
    d = np.concatenate([cube.face_directions(f, n).reshape(-1, 3) for f in range(6)])
    d = d.astype(np.float64)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def texel_weights(n: int) -> np.ndarray:
    """Solid angle of every texel ``(6 n n,)`` float64 (faces in order)."""
    return np.tile(cube.texel_solid_angles(n).reshape(-1), 6)


def luminance(rgb: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of ``(..., >= 3)`` (one-channel images: that channel)."""
    if rgb.shape[-1] < 3:
        return rgb[..., 0]
    return 0.2126 * rgb[..., 0] + 0.7152 * rgb[..., 1] + 0.0722 * rgb[..., 2]


def split_bright(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """The environment without its brightest texels' excess, and that excess as
    (directions ``(J, 3)``, radiance x solid angle ``(J, C + 1)`` with the solid angle
    last); the threshold is ``SUN_FACTOR`` x the solid-angle mean luminance."""
    n = faces.shape[1]
    flat = faces.reshape(-1, faces.shape[-1]).astype(np.float64)
    omega = texel_weights(n)
    lum = luminance(flat)
    mean = float(np.sum(lum * omega) / (4 * math.pi))
    threshold = SUN_FACTOR * mean
    bright = np.flatnonzero(lum > threshold) if threshold > 0 else np.zeros(0, np.int64)
    if len(bright) > MAX_SUN_TEXELS:
        bright = bright[np.argsort(-lum[bright], kind="stable")[:MAX_SUN_TEXELS]]
        bright.sort()
    keep = flat.copy()
    scale = threshold / lum[bright]
    keep[bright] *= scale[:, None]
    excess = flat[bright] - keep[bright]
    dirs = texel_directions(n)[bright]
    weighted = np.concatenate([excess * omega[bright, None], omega[bright, None]], axis=1)
    return keep.reshape(faces.shape).astype(np.float32), dirs, weighted, threshold


def _padded_chain(levels: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The seamless padded texels of every mip in one array, their row offsets and sizes."""
    flats, offsets, sizes = [], [], []
    offset = 0
    for level in levels:
        sampler = cube.sampler.CubeSampler(level)
        flats.append(sampler.flat)
        offsets.append(offset)
        sizes.append(level.shape[1])
        offset += len(sampler.flat)
    return (np.concatenate(flats).astype(np.float32), np.array(offsets, np.int64),
            np.array(sizes, np.int64))


def resample_cube(faces: np.ndarray, size: int) -> np.ndarray:
    """``faces`` at ``size``: a level of its solid-angle mip chain when one has that size,
    else seamless bilinear lookups of the nearest larger level."""
    levels = [faces] + cube.cube_mips(faces) if faces.shape[1] > size else [faces]
    for level in levels:
        if level.shape[1] == size:
            return level.astype(np.float32, copy=True)
    source = min((lv for lv in levels if lv.shape[1] >= size), key=lambda lv: lv.shape[1],
                 default=levels[0])
    d = texel_directions(size).astype(np.float32)
    return cube.sampler.CubeSampler(source).sample(d).reshape(6, size, size, -1)


def kernels_cached() -> bool:
    """Whether numba's disk cache holds the prefilter kernels (else the first
    :func:`specular_cube` of the process compiles them)."""
    from bakery.ops import _ibl_kernels, jit

    return jit.cached(_ibl_kernels.ggx_prefilter, _ibl_kernels.lobe_sum)


def specular_cube(faces: np.ndarray, size: int, *, roughness_map: RoughnessMap = "gltf",
                  samples: int = 256, on_level=None) -> tuple[list[np.ndarray], dict]:
    """GGX-prefiltered mips ``(6, n, n, C)`` from ``size`` down to 1 x 1 of the cube
    ``faces`` (see the module docstring); and what was done (roughness per mip by
    ``roughness_map``, bright texels split off, the threshold). ``on_level(1)``, when
    given, is called as each mip is done."""
    from bakery.ops import _ibl_kernels as kernels

    faces = np.asarray(faces, np.float32)
    n_levels = int(size).bit_length()
    roughness = mip_roughness(roughness_map, n_levels)
    base, sun_dirs, sun_weighted, threshold = split_bright(faces)
    chain = [base] + cube.cube_mips(base)
    flat, offsets, sizes = _padded_chain(chain)
    omega0 = 4 * math.pi / (6 * faces.shape[1] ** 2)
    points = hammersley(samples)
    out = []
    coarse = min(EXACT_SOURCE, faces.shape[1])
    coarse_base = resample_cube(base, coarse)
    coarse_flat = coarse_base.reshape(-1, faces.shape[-1]).astype(np.float64)
    coarse_omega = texel_weights(coarse)
    coarse_weighted = np.concatenate([coarse_flat * coarse_omega[:, None],
                                      coarse_omega[:, None]], axis=1)
    coarse_dirs = texel_directions(coarse)
    exact_levels = 0
    for level in range(n_levels):
        n = max(1, size >> level)
        if roughness[level] < MIN_FILTERED_ROUGHNESS:
            out.append(resample_cube(faces, n))
            if on_level:
                on_level(1)
            continue
        alpha = max(roughness[level] ** 2, 1e-4)
        dirs = texel_directions(n)
        result = np.zeros((len(dirs), faces.shape[-1]))
        if roughness[level] >= EXACT_ROUGHNESS and len(dirs) * len(coarse_dirs) <= EXACT_BUDGET:
            # a wide lobe over few texels: summed exactly over a coarse copy of the source
            norm = np.zeros(len(dirs))
            kernels.lobe_sum(dirs, coarse_dirs, coarse_weighted, alpha, 0, result, norm)
            result /= norm[:, None]
            exact_levels += 1
        else:
            kernels.ggx_prefilter(dirs, points, alpha, flat, offsets, sizes, omega0, result)
        if len(sun_dirs):
            acc = np.zeros_like(result)
            norm = np.zeros(len(dirs))
            kernels.lobe_sum(dirs, sun_dirs, sun_weighted, alpha, 0, acc, norm)
            result += acc / ggx_lobe_integral(alpha)
        out.append(result.reshape(6, n, n, -1).astype(np.float32))
        if on_level:
            on_level(1)
    return out, {"roughness": roughness, "bright_texels": len(sun_dirs),
                 "exact_levels": exact_levels,
                 "bright_threshold": threshold, "samples": samples,
                 "roughness_map": roughness_map}


def reference(faces: np.ndarray, directions: np.ndarray, roughness: float) -> np.ndarray:
    """The brute-force prefilter at ``directions``: every source texel, solid-angle
    weighted, float64 (``sum L omega K / sum omega K``); roughness 0 is a lookup."""
    from bakery.ops import _ibl_kernels as kernels

    faces = np.asarray(faces, np.float32)
    if roughness <= 0:
        return cube.sampler.CubeSampler(faces).sample(directions.astype(np.float32))
    n = faces.shape[1]
    flat = faces.reshape(-1, faces.shape[-1]).astype(np.float64)
    omega = texel_weights(n)
    weighted = np.concatenate([flat * omega[:, None], omega[:, None]], axis=1)
    acc = np.zeros((len(directions), faces.shape[-1]))
    norm = np.zeros(len(directions))
    kernels.lobe_sum(np.asarray(directions, np.float64), texel_directions(n), weighted,
               max(roughness ** 2, 1e-4), 0, acc, norm)
    return acc / norm[:, None]


# ----------------------------------------------------------------------------- irradiance

_SH_CONST = (0.282095, 0.488603, 0.488603, 0.488603, 1.092548, 1.092548, 0.315392, 1.092548,
             0.546274)
#: the clamped cosine's convolution factors per band (Ramamoorthi and Hanrahan)
SH_BAND_FACTORS = (math.pi, 2 * math.pi / 3, math.pi / 4)


def sh_basis(d: np.ndarray) -> np.ndarray:
    """The 9 real SH basis functions ``(..., 9)`` at unit directions ``d``; order
    (0,0), (1,-1), (1,0), (1,1), (2,-2), (2,-1), (2,0), (2,1), (2,2)."""
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    c = _SH_CONST
    return np.stack([np.full_like(x, c[0]), c[1] * y, c[2] * z, c[3] * x, c[4] * x * y,
                     c[5] * y * z, c[6] * (3 * z * z - 1), c[7] * x * z,
                     c[8] * (x * x - y * y)], -1)


def sh9(faces: np.ndarray) -> np.ndarray:
    """Radiance SH coefficients ``(9, C)`` float64 of a cube map (solid-angle weighted)."""
    n = faces.shape[1]
    flat = faces.reshape(-1, faces.shape[-1]).astype(np.float64)
    basis = sh_basis(texel_directions(n)) * texel_weights(n)[:, None]
    return basis.T @ flat


def irradiance_sh(radiance_sh: np.ndarray) -> np.ndarray:
    """Irradiance coefficients ``E_lm = A_l L_lm`` (``E(n) = sum E_lm Y_lm(n)``)."""
    bands = np.array([0, 1, 1, 1, 2, 2, 2, 2, 2])
    return radiance_sh * np.array(SH_BAND_FACTORS)[bands][:, None]


def irradiance_cube(faces: np.ndarray, size: int, max_source: int = 32) -> np.ndarray:
    """``E(n) / pi`` at every texel of a ``size`` cube: the clamped-cosine convolution,
    summed over every texel of the source (or its mip of ``max_source``), normalised by the
    discrete cosine sum so a constant environment gives exactly the constant."""
    from bakery.ops import _ibl_kernels as kernels

    faces = np.asarray(faces, np.float32)
    source = faces
    if faces.shape[1] > max_source:
        source = resample_cube(faces, max_source)
    n = source.shape[1]
    flat = source.reshape(-1, source.shape[-1]).astype(np.float64)
    omega = texel_weights(n)
    weighted = np.concatenate([flat * omega[:, None], omega[:, None]], axis=1)
    dirs = texel_directions(size)
    acc = np.zeros((len(dirs), source.shape[-1]))
    norm = np.zeros(len(dirs))
    kernels.lobe_sum(dirs, texel_directions(n), weighted, 1.0, 1, acc, norm)
    return (acc / norm[:, None]).reshape(6, size, size, -1).astype(np.float32)


# ----------------------------------------------------------------------------- BRDF table

def brdf_lut(size: int, samples: int = 1024, multiple_scattering: bool = False, *,
             block: int = BRDF_BLOCK) -> np.ndarray:
    """The split-sum table ``(size, size, 2)`` float32: column x is n.v = (x + 0.5) / size,
    row y is roughness = 1 - (y + 0.5) / size (v up); channels (A, B), or (B, A + B) with
    ``multiple_scattering``. Evaluated ``block`` (columns x samples) values at a time; the
    sums of sample blocks are in float64, so the result does not depend on ``block``
    beyond rounding."""
    nv = (np.arange(size) + 0.5) / size
    rough = 1.0 - (np.arange(size) + 0.5) / size
    points = hammersley(samples)
    out = np.zeros((size, size, 2))
    cols = max(1, block // samples)
    chunk = max(1, block // max(1, min(cols, size)))          # samples a block
    for row, r in enumerate(rough):
        a, b = np.zeros(size), np.zeros(size)
        for c0 in range(0, size, cols):
            for s0 in range(0, samples, chunk):
                part = points[s0:s0 + chunk]
                pa, pb = split_sum(nv[c0:c0 + cols], r, part)
                a[c0:c0 + cols] += pa * (len(part) / samples)
                b[c0:c0 + cols] += pb * (len(part) / samples)
        # the integral of a single-scattering BRDF is at most 1; sampling noise near
        # n.v = 1, r = 0 reaches 1.0002, which is scaled back
        scale = np.minimum(1.0, 1.0 / np.maximum(a + b, 1e-12))
        a, b = a * scale, b * scale
        out[row, :, 0], out[row, :, 1] = (b, a + b) if multiple_scattering else (a, b)
    return out.astype(np.float32)


def split_sum(nv: np.ndarray, roughness: float, points: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Scale A and bias B ``(len(nv),)`` of GGX with height-correlated Smith visibility,
    importance sampled (``points`` Hammersley)."""
    alpha = max(roughness * roughness, 1e-4)
    a2 = alpha * alpha
    u1, u2 = points[:, 0], points[:, 1]
    cos_t = np.sqrt((1 - u1) / (1 + (a2 - 1) * u1))
    sin_t = np.sqrt(np.maximum(0.0, 1 - cos_t * cos_t))
    phi = 2 * math.pi * u2
    h = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], 1)       # (M, 3)
    v = np.stack([np.sqrt(1 - nv * nv), np.zeros_like(nv), nv], 1)           # (K, 3)
    vh = v @ h.T                                                             # (K, M)
    l_z = 2 * vh * h[None, :, 2] - v[:, None, 2]
    nl = np.clip(l_z, 0, None)
    nh = h[None, :, 2]
    vhc = np.clip(vh, 1e-12, None)
    nvc = nv[:, None]
    vis = 0.5 / (nl * np.sqrt(nvc * nvc * (1 - a2) + a2) + nvc * np.sqrt(nl * nl * (1 - a2) + a2)
                 + 1e-30)
    g = np.where(l_z > 0, vis * 4 * nl * vhc / nh, 0.0)
    fc = (1 - vhc) ** 5
    return ((1 - fc) * g).mean(axis=1), (fc * g).mean(axis=1)
