"""Mip chains: one rule for the level sizes (KTX2 / DDS / graphics APIs: round down) and the
box filter over each texel's footprint, checked against sums written out by hand."""

from __future__ import annotations

import numpy as np
import pytest

from bakery.ops import cube as cm
from bakery.ops import normals as nm
from bakery.ops.vectors import unit_vectors


def _rule(w, h):
    """Level sizes as the KTX 2.0 and DDS specifications state them (written out here)."""
    out = [(w, h)]
    while out[-1] != (1, 1):
        i = len(out)
        out.append((max(1, w // 2 ** i), max(1, h // 2 ** i)))
    return out


@pytest.mark.parametrize("w, h", [(3, 5), (5, 3), (7, 7), (13, 1), (1, 13), (17, 9), (6, 10),
                                  (64, 64), (1, 1), (2, 1)])
def test_level_sizes_round_down(w, h):
    from bakery.ops import mips

    assert mips.level_sizes(w, h) == _rule(w, h)
    assert mips.level_count(w, h) == len(_rule(w, h))


def test_an_odd_row_averages_its_footprint():
    from bakery.ops import mips

    row = np.array([1.0, 2.0, 4.0], np.float32)[None, :, None]
    np.testing.assert_allclose(mips.downsample(row)[0, :, 0], [7.0 / 3.0], rtol=1e-7)
    five = np.array([1.0, 2.0, 4.0, 8.0, 16.0], np.float32)[:, None, None]
    # texel 0 covers [0, 2.5): 1, 1, half of texel 2; texel 1 the other half and 3, 4
    want = [(1 + 2 + 0.5 * 4) / 2.5, (0.5 * 4 + 8 + 16) / 2.5]
    np.testing.assert_allclose(mips.downsample(five)[:, 0, 0], want, rtol=1e-7)
    # a 3 x 5 image: separable, the area-weighted mean of each footprint
    img = np.random.default_rng(2).random((3, 5, 2)).astype(np.float32)
    wy = np.array([[1, 1, 1]]) / 3.0
    wx = np.array([[1, 1, 0.5, 0, 0], [0, 0, 0.5, 1, 1]]) / 2.5
    np.testing.assert_allclose(mips.downsample(img), np.einsum("jy,lx,yxc->jlc", wy, wx, img),
                               rtol=1e-6)
    # the whole image's mean is kept when the footprints tile it evenly
    assert mips.downsample(img).shape == (1, 2, 2)


@pytest.mark.parametrize("shape", [(5, 3), (3, 5), (7, 7), (13, 1), (1, 13), (17, 9), (6, 10)])
def test_normal_mips_of_odd_maps_follow_the_rule(shape):
    rng = np.random.default_rng(1)
    n = unit_vectors(rng.standard_normal(shape + (3,)).astype(np.float32))
    n[..., 2] = np.abs(n[..., 2]) + 0.5
    n = unit_vectors(n)
    levels = nm.normal_mips(n)
    h, w = shape
    assert [(lv.shape[1], lv.shape[0]) for lv in levels] == _rule(w, h)[1:]
    for lv in levels:
        np.testing.assert_allclose(np.linalg.norm(lv, axis=-1), 1.0, atol=1e-6)


@pytest.mark.parametrize("n", [3, 5, 7, 9, 13])
def test_cube_mips_of_odd_faces_keep_the_solid_angle_mean_and_constants(n):
    rng = np.random.default_rng(n)
    faces = (1.0 + rng.random((6, n, n, 3))).astype(np.float32)
    base = cm.cube_mean(faces)
    levels = cm.cube_mips(faces)
    assert [lv.shape[1] for lv in levels] == [s for s, _ in _rule(n, n)[1:]]
    for lv in levels:
        np.testing.assert_allclose(cm.cube_mean(lv), base, rtol=1e-6)
    const = np.full((6, n, n, 3), 0.7, np.float32)
    for lv in cm.cube_mips(const):
        assert (lv == np.float32(0.7)).all()


def test_a_three_texel_face_reads_all_nine_texels():
    # 3 -> 1: the one texel is the solid-angle weighted mean of the whole face
    faces = np.zeros((6, 3, 3, 1), np.float32)
    faces[0, 2, 2] = 1.0                     # the last row and column count
    omega = cm.texel_solid_angles(3)
    (one,) = cm.cube_mips(faces)
    np.testing.assert_allclose(one[0, 0, 0, 0], omega[2, 2] / omega.sum(), rtol=1e-6)


# ----------------------------------------------------------------------------- filters
# The kernels written out here from their published definitions (not bakery's code), in
# float64: the reference the polyphase weights and the levels are checked against.

def _sinc(x):
    return np.sinc(x)


REFERENCE_KERNELS = {
    "box": (0.5, lambda x: (np.abs(x) < 0.5) * 1.0),
    "triangle": (1.0, lambda x: np.maximum(0.0, 1.0 - np.abs(x))),
    "lanczos3": (3.0, lambda x: np.where(np.abs(x) < 3, _sinc(x) * _sinc(x / 3.0), 0.0)),
    # Kaiser window of half-width 3, alpha 4, times sinc (NVTT's Kaiser mip filter)
    "kaiser": (3.0, lambda x: np.where(np.abs(x) < 3, _sinc(x) * np.i0(
        4.0 * np.sqrt(np.clip(1 - (x / 3.0) ** 2, 0, None))) / np.i0(4.0), 0.0)),
    # Mitchell-Netravali, B = C = 1/3: (1/18) [21|x|^3 - 36 x^2 + 16] for |x| < 1,
    # (1/18) [-7|x|^3 + 36 x^2 - 60|x| + 32] for 1 <= |x| < 2
    "mitchell": (2.0, lambda x: np.where(
        np.abs(x) < 1, (21 * np.abs(x) ** 3 - 36 * x ** 2 + 16) / 18,
        np.where(np.abs(x) < 2, (-7 * np.abs(x) ** 3 + 36 * x ** 2 - 60 * np.abs(x) + 32) / 18,
                 0.0))),
}
SMOOTH = ("triangle", "kaiser", "lanczos3", "mitchell")


def _source_index(i, n, wrap):
    if wrap == "clamp":
        return min(max(i, 0), n - 1)
    if wrap == "wrap":
        return i % n
    r = i % (2 * n)                       # mirror: ... 1 0 | 0 1 ... n-1 | n-1 ...
    return r if r < n else 2 * n - 1 - r


def brute_force_level(image, filter, wrap):
    """The next level of ``image`` ``(H, W)`` by the continuous-kernel definition, float64:
    output j at c = (j + 1/2) n / m weighs texel i by k((i + 1/2 - c) / (n / m)), the
    weights divided by their sum; rows first, then columns."""
    support, k = REFERENCE_KERNELS[filter]

    def axis(a):
        n = a.shape[0]
        m = max(1, n // 2)
        if m == n:
            return a
        s = n / m
        out = np.zeros((m,) + a.shape[1:])
        for j in range(m):
            c = (j + 0.5) * s
            i = np.arange(int(np.floor(c - support * s)) - 1, int(np.ceil(c + support * s)) + 1)
            w = k((i + 0.5 - c) / s)
            src = a[[_source_index(int(t), n, wrap) for t in i]]
            out[j] = np.tensordot(w, src, axes=1) / w.sum()
        return out

    return axis(axis(np.asarray(image, np.float64)).T).T


def test_the_kernels_follow_their_definitions():
    from bakery.ops import mips

    x = np.linspace(-3.5, 3.5, 141)
    for name, (_, k) in REFERENCE_KERNELS.items():
        if name != "box":
            np.testing.assert_allclose(mips.kernel(name, x), k(x), atol=1e-12, err_msg=name)
    # values by hand: Mitchell k(0) = 16/18, k(1) = 1/18; Lanczos-3 k(1/2) = 6 / pi^2
    np.testing.assert_allclose(mips.kernel("mitchell", [0.0, 1.0, 2.0]), [16 / 18, 1 / 18, 0])
    np.testing.assert_allclose(mips.kernel("lanczos3", 0.5), 6 / np.pi ** 2)
    # the triangle's 2:1 taps are 1 3 3 1 / 8
    first, w = mips.filter_taps(16, "triangle")
    np.testing.assert_allclose(w, np.tile([1, 3, 3, 1], (8, 1)) / 8.0)
    assert list(first) == list(range(-1, 15, 2))


@pytest.mark.parametrize("filter", ("box",) + SMOOTH)
@pytest.mark.parametrize("n", [16, 17, 9, 3, 2])
def test_taps_sum_to_one_and_keep_constants(filter, n):
    from bakery.ops import mips

    _, w = mips.filter_taps(n, filter)
    np.testing.assert_allclose(w.sum(axis=1), 1.0, atol=1e-12)
    for wrap in mips.MIP_WRAPS:
        const = np.full((n, n + 1, 2), 0.37, np.float32)
        np.testing.assert_allclose(mips.downsample_filtered(const, filter, wrap), 0.37,
                                   rtol=1e-6)


@pytest.mark.parametrize("filter", ("box",) + SMOOTH)
def test_even_sides_keep_a_linear_ramp_inside(filter):
    from bakery.ops import mips

    n = 32
    ramp = np.broadcast_to((np.arange(n, dtype=np.float32) + 0.5)[None, :, None],
                           (4, n, 1))
    level = mips.downsample_filtered(ramp, filter, "clamp")[0, :, 0]
    reach = int(np.ceil(mips.FILTER_SUPPORT[filter] * 2))
    inside = slice(reach // 2 + 1, n // 2 - reach // 2 - 1)
    centres = (np.arange(n // 2) + 0.5) * 2.0
    np.testing.assert_allclose(level[inside], centres[inside], rtol=1e-6)


@pytest.mark.parametrize("filter", SMOOTH)
def test_a_sine_is_attenuated_by_the_frequency_response(filter):
    # a tiling sine of k cycles over 64 texels, wrap: level 1 is H(f) times the sine at the
    # coarser centres, H(f) = sum_d k(d / 2) cos(2 pi f d) / sum_d k(d / 2) over the taps
    from bakery.ops import mips

    support, k = REFERENCE_KERNELS[filter]
    d = np.arange(-2 * support - 0.5, 2 * support + 0.6, 1.0)
    taps = k(d / 2.0)
    n = 64
    x = np.arange(n) + 0.5
    for cycles in (2, 8, 13, 20):
        f = cycles / n
        img = np.broadcast_to(np.sin(2 * np.pi * f * x)[None, :, None], (2, n, 1))
        got = mips.downsample_filtered(img.astype(np.float32), filter, "wrap")[0, :, 0]
        gain = (taps * np.cos(2 * np.pi * f * d)).sum() / taps.sum()
        want = gain * np.sin(2 * np.pi * f * (np.arange(n // 2) + 0.5) * 2)
        np.testing.assert_allclose(got, want, atol=2e-6, err_msg=f"{filter} {cycles}")
    # the gains fall towards the coarser level's Nyquist frequency (f = 1/4)
    gains = [(taps * np.cos(2 * np.pi * f * d)).sum() / taps.sum() for f in (0.05, 0.15, 0.25)]
    assert gains[0] > gains[1] > gains[2]


@pytest.mark.parametrize("filter", SMOOTH)       # box: the exact footprints above
@pytest.mark.parametrize("wrap", ["clamp", "wrap", "mirror"])
@pytest.mark.parametrize("shape", [(13, 9), (8, 16), (3, 5)])
def test_levels_match_a_brute_force_convolution(filter, wrap, shape):
    from bakery.ops import mips

    img = np.random.default_rng(sum(shape)).random(shape).astype(np.float32)
    want = img.astype(np.float64)
    chain = mips.mip_chain(img[..., None], kind="data", filter=filter, wrap=wrap)
    for level in chain[1:]:
        want = brute_force_level(want, filter, wrap)
        np.testing.assert_allclose(level[..., 0], want, atol=2e-6)


@pytest.mark.parametrize("filter", SMOOTH)
def test_wrap_keeps_a_tiling_pattern_tiling(filter):
    # shifting a tiling image by 2 texels shifts its level 1 by 1 texel, across the seam
    from bakery.ops import mips

    rng = np.random.default_rng(4)
    img = rng.random((16, 16, 1)).astype(np.float32)
    shifted = np.roll(img, (2, 6), axis=(0, 1))
    a = mips.downsample_filtered(img, filter, "wrap")
    b = mips.downsample_filtered(shifted, filter, "wrap")
    np.testing.assert_allclose(np.roll(a, (1, 3), axis=(0, 1)), b, atol=1e-6)
    # clamp treats the seam as an edge: not shift-invariant there
    a = mips.downsample_filtered(img, filter, "clamp")
    b = mips.downsample_filtered(shifted, filter, "clamp")
    assert np.abs(np.roll(a, (1, 3), axis=(0, 1)) - b).max() > 1e-3


def test_negative_lobes_are_clipped_to_the_value_range():
    from bakery.ops import mips

    step = np.zeros((8, 16, 1), np.float32)
    step[:, 8:] = 1.0
    free = mips.mip_chain(step, filter="lanczos3")[1]
    assert free.max() > 1.0 and free.min() < 0.0           # the lobes ring past the step
    chain = mips.mip_levels(step, filter="lanczos3", value_range=(0.0, 1.0))
    assert chain.levels[1].min() >= 0.0 and chain.levels[1].max() <= 1.0
    assert chain.clamped[1] == int(np.count_nonzero((free < 0) | (free > 1)))
    # box and triangle never leave the input's range: nothing clipped
    assert sum(mips.mip_levels(step, filter="triangle", value_range=(0, 1)).clamped) == 0


# ----------------------------------------------------------------------------- kinds

def test_srgb_colour_is_averaged_in_linear_light():
    # a 0/1 checker's level 1 is linear 0.5, 188 in 8-bit sRGB (not 128); alpha is linear
    from bakery.ops import mips
    from bakery.ops.color import linear_to_srgb

    y, x = np.mgrid[:8, :8]
    img = np.zeros((8, 8, 4), np.float32)
    img[..., :3] = ((x + y) % 2)[..., None]
    img[..., 3] = (x % 2)
    for filter in ("box", "triangle", "kaiser"):
        level = mips.mip_chain(img, kind="color", srgb=True, filter=filter, wrap="wrap",
                               value_range=(0, 1))[1]
        np.testing.assert_allclose(level[..., :3], linear_to_srgb(np.float32(0.5)), atol=1e-6)
        np.testing.assert_allclose(level[..., 3], 0.5, atol=1e-6)
        assert np.rint(level[0, 0, 0] * 255) == 188
    # without sRGB (data) the mean is the stored mean
    assert mips.mip_chain(img, kind="data")[1][0, 0, 0] == np.float32(0.5)


def _normals(shape, seed):
    n = np.random.default_rng(seed).standard_normal(shape + (3,)).astype(np.float32)
    n[..., 2] = np.abs(n[..., 2]) + 0.3
    return unit_vectors(n)


@pytest.mark.parametrize("filter", ("box", "kaiser", "mitchell"))
@pytest.mark.parametrize("shape", [(16, 16), (9, 7)])
def test_two_and_three_channel_normals_give_the_same_unit_vectors(filter, shape):
    from bakery.ops import mips
    from bakery.ops.normals import reconstruct_z

    n = _normals(shape, 3)
    three = mips.mip_levels(n, kind="normal", filter=filter, wrap="wrap")
    two = mips.mip_levels(n[..., :2], kind="normal", filter=filter, wrap="wrap")
    for a, b in zip(three.levels[1:], two.levels[1:], strict=True):
        assert b.shape[2] == 2
        np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0, atol=1e-6)
        np.testing.assert_allclose(a[..., :2], b, atol=1e-6)
        np.testing.assert_allclose(reconstruct_z(b), a, atol=1e-5)
    # the lost length: below 1 where the footprint's normals differ, the same in both forms
    assert three.lengths[1].min() < 0.99
    for la, lb in zip(three.lengths[1:], two.lengths[1:], strict=True):
        assert filter != "box" or la.max() <= 1.0 + 1e-6    # a mean of unit vectors
        np.testing.assert_allclose(la, lb, atol=1e-5)


def test_box_normal_mips_are_the_box_average_renormalised():
    # the normal op's default: exactly unit_vectors(downsample(level)), level by level
    from bakery.ops import mips

    n = _normals((12, 10), 5)
    level = n
    for got in nm.normal_mips(n):
        level = unit_vectors(mips.downsample(level))
        np.testing.assert_array_equal(got, level)


def _foliage(size=64, seed=7):
    """Leaves: smooth noise thresholded with a one-texel soft (antialiased) edge, 30-40%
    covered, as alpha-tested foliage textures are drawn."""
    from scipy import ndimage

    noise = ndimage.gaussian_filter(np.random.default_rng(seed).random((size, size)), 2.0,
                                    mode="wrap")
    noise = (noise - noise.mean()) / noise.std()
    return np.clip((noise - 0.4) * 3.0 + 0.5, 0.0, 1.0).astype(np.float32)


@pytest.mark.parametrize("filter", ("box", "kaiser"))
def test_alpha_coverage_is_kept_at_every_level(filter):
    from bakery.ops import mips

    img = np.ones((64, 64, 4), np.float32)
    img[..., 3] = _foliage()
    img[..., :3] *= 0.3
    base = mips.alpha_coverage(img[..., 3], 0.5)
    assert 0.2 < base < 0.5
    chain = mips.mip_levels(img, kind="alpha-cutout", filter=filter, srgb=True,
                            alpha_cutoff=0.5, value_range=(0, 1))
    plain = mips.mip_chain(img, kind="color", filter=filter, srgb=True, value_range=(0, 1))
    drift = max(abs(mips.alpha_coverage(lv[..., 3], 0.5) - base) for lv in plain[1:5])
    assert drift > 0.03                                    # what is kept is otherwise lost
    for level, cov in zip(chain.levels, chain.coverage, strict=True):
        alpha = level[..., 3]
        assert alpha.min() >= 0.0 and alpha.max() <= 1.0
        got = mips.alpha_coverage(alpha, 0.5)
        assert got == cov
        # within 1%; a level of N texels can only hold multiples of 1/N (8x8 and up: 1%)
        assert abs(got - base) <= max(0.01, 0.5 / alpha.size + 1e-9), (alpha.shape, got, base)


def test_coverage_scale_picks_the_nearest_achievable_coverage():
    from bakery.ops import mips

    alpha = np.array([0.1, 0.2, 0.3, 0.4, 0.0, 0.0, 0.0, 0.0], np.float32)
    for target, count in ((0.25, 2), (0.5, 4), (0.375, 3), (0.0, 0), (0.9, 4)):
        s = mips.coverage_scale(alpha, 0.5, target)
        assert np.count_nonzero(np.minimum(alpha * np.float32(s), 1) >= 0.5) == count


def test_mip_chain_refuses_what_it_cannot_make():
    from bakery.ops import mips

    rgb = np.zeros((4, 4, 3), np.float32)
    with pytest.raises(ValueError, match="alpha"):
        mips.mip_chain(rgb, kind="alpha-cutout")
    with pytest.raises(ValueError, match="cutoff"):
        mips.mip_chain(rgb, kind="color", alpha_cutoff=0.5)
    with pytest.raises(ValueError, match="filter"):
        mips.mip_chain(rgb, filter="sinc")
    with pytest.raises(ValueError, match="normal"):
        mips.mip_chain(np.zeros((4, 4, 4), np.float32), kind="normal")


@pytest.mark.parametrize("filter", ["box", "kaiser"])
def test_alpha_weighted_colour_keeps_transparent_colour_out(filter):
    """An opaque red square on a fully transparent green ground: weighted by alpha, every
    level's colour is red wherever its alpha shows (the green of the transparent texels
    does not bleed in); unweighted, the edge texels turn yellow. An opaque image gives the
    unweighted colours (to float32 rounding)."""
    from bakery.ops import mips

    img = np.zeros((32, 32, 4), np.float32)
    img[..., 1] = 1.0
    img[7:23, 7:23] = (1.0, 0.0, 0.0, 1.0)          # its edges cut the coarser texels
    weighted = mips.mip_chain(img, kind="color", filter=filter, srgb=True, alpha_weighted=True)
    plain = mips.mip_chain(img, kind="color", filter=filter, srgb=True)
    for w, p in zip(weighted[1:], plain[1:], strict=True):
        seen = w[..., 3] > 1e-3
        assert seen.any()
        np.testing.assert_allclose(w[seen][:, :3], np.tile([1.0, 0.0, 0.0], (seen.sum(), 1)),
                                   atol=1e-5)
        np.testing.assert_array_equal(w[..., 3], p[..., 3])     # alpha filtered as it was
    assert any((p[p[..., 3] > 1e-3][:, 1] > 0.05).any()       # the bleed weighting removes
               for p in plain[1:])
    opaque = img.copy()
    opaque[..., 3] = 1.0
    for w, p in zip(mips.mip_chain(opaque, kind="color", filter=filter, alpha_weighted=True),
                    mips.mip_chain(opaque, kind="color", filter=filter), strict=True):
        np.testing.assert_allclose(w, p, atol=1e-6)
    with pytest.raises(ValueError, match="alpha weighting"):
        mips.mip_chain(img[..., :3], kind="color", alpha_weighted=True)
