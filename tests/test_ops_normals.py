"""Height -> tangent-space normals against analytic fields (docs/conventions.md sections 1-3)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from support import gaussian, normals_from_gradient, sines, texel_uv

from bakery.errors import BakeError, UsageError
from bakery.ops import normals as nm
from bakery.ops.normals import height_to_normals
from bakery.ops.quantise import encode_unsigned, quantise
from bakery.ops.vectors import angle_deg, unit_vectors
from bakery.registry import OPS

LOCAL_KERNELS = [k for k in nm.KERNELS if k != "spectral"]


def angles(a, b):
    return angle_deg(a, b)


def assert_unit_finite(n):
    assert n.dtype == np.float32
    assert np.isfinite(n).all()
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=2e-6)
    assert (n[..., 2] >= 0).all()


def ramp_x(h, w, rise=1.0):
    u, _ = texel_uv(h, w)
    return (rise * u).astype(np.float32)


# ---------------------------------------------------------------------------- signs and scale

@pytest.mark.parametrize("kernel", LOCAL_KERNELS)
def test_ramp_rising_right_tilts_45_degrees_towards_minus_x(kernel):
    n, _ = height_to_normals(ramp_x(16, 32), OPS["normal"].parameters(scale=1.0, kernel=kernel))
    inner = n[2:-2, 2:-2]
    np.testing.assert_allclose(inner[..., 0], -np.sqrt(0.5), atol=1e-6)
    np.testing.assert_allclose(inner[..., 1], 0.0, atol=1e-6)
    np.testing.assert_allclose(inner[..., 2], np.sqrt(0.5), atol=1e-6)


@pytest.mark.parametrize("green,sign", [("opengl", -1), ("directx", +1)])
def test_ramp_rising_up_the_image_tilts_towards_minus_y_in_opengl(green, sign):
    _, v = texel_uv(32, 16)
    n, _ = height_to_normals(v.astype(np.float32), OPS["normal"].parameters(scale=1.0, green=green))
    inner = n[2:-2, 2:-2]
    np.testing.assert_allclose(inner[..., 1], sign * np.sqrt(0.5), atol=1e-6)
    np.testing.assert_allclose(inner[..., 0], 0.0, atol=1e-6)


@pytest.mark.parametrize("kernel", LOCAL_KERNELS)
def test_every_kernel_returns_slope_per_texel(kernel):
    """A ramp of c per texel (both axes) gives exactly c: switching kernels keeps strength."""
    y, x = np.mgrid[0:20, 0:24].astype(np.float32)
    h = 0.3 * x - 0.7 * y  # down the image by 0.7 per row: up the image +0.7
    sx, sy = nm.slopes_per_texel(h, kernel=kernel)
    np.testing.assert_allclose(sx[3:-3, 3:-3], 0.3, atol=1e-5)
    np.testing.assert_allclose(sy[3:-3, 3:-3], 0.7, atol=1e-5)


def test_spectral_slope_per_texel_on_a_periodic_sine():
    w = 64
    x = np.arange(w, dtype=np.float64)
    h = np.tile(np.sin(2 * np.pi * 5 * x / w), (8, 1)).astype(np.float32)
    sx, sy = nm.slopes_per_texel(h, kernel="spectral", border="wrap")
    exact = 2 * np.pi * 5 / w * np.cos(2 * np.pi * 5 * x / w)
    np.testing.assert_allclose(sx, np.tile(exact, (8, 1)), atol=1e-5)
    np.testing.assert_allclose(sy, 0.0, atol=1e-6)


@pytest.mark.parametrize("kernel,tol_mean", [("central", 0.1), ("sobel", 0.3), ("scharr", 0.2),
                                             ("central4", 0.01), ("spectral", 1e-3),
                                             ("forward", 1.5)])
def test_sine_field_matches_analytic_normals(kernel, tol_mean):
    hgt, du, dv = sines(512, 512)
    exact = normals_from_gradient(du, dv, scale=1.0)
    n, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(kernel=kernel, border="wrap"))
    err = angles(n, exact)
    assert err.mean() < tol_mean
    assert_unit_finite(n)


def test_forward_kernel_is_shifted_by_half_a_texel():
    w = 256
    hgt, _, _ = sines(4, w, fu=4, fv=0)
    sx, _ = nm.slopes_per_texel(hgt.astype(np.float32), kernel="forward", border="wrap")
    x = np.arange(w)
    amp, k = 0.05, 2 * np.pi * 4 / w
    at_half = amp * np.sin(k * (x + 1.5)) - amp * np.sin(k * (x + 0.5))
    at_centre = amp * k * np.cos(k * (x + 0.5))
    at_shift = amp * k * np.cos(k * (x + 1.0))
    np.testing.assert_allclose(sx[0], at_half, atol=1e-6)
    assert np.abs(sx[0] - at_shift).max() < 0.1 * np.abs(sx[0] - at_centre).max()


def test_gaussian_bump_matches_analytic():
    hgt, du, dv = gaussian(256, 256)
    exact = normals_from_gradient(du, dv, scale=0.5)
    n, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(scale=0.5))
    err = angles(n, exact)
    assert err.mean() < 0.05 and err.max() < 0.3


def test_resolution_independence():
    """The same field at 512 and 2048 gives the same normals (4x4 blocks vs texels)."""
    lo_h, du, dv = sines(512, 512)
    hi_h, _, _ = sines(2048, 2048)
    opts = OPS["normal"].parameters(scale=1.0, kernel="central4", border="wrap")
    lo, _ = height_to_normals(lo_h.astype(np.float32), opts)
    hi, _ = height_to_normals(hi_h.astype(np.float32), opts)
    exact = normals_from_gradient(du, dv)
    assert angles(lo, exact).max() < 0.05
    block = unit_vectors(hi.reshape(512, 4, 512, 4, 3).mean(axis=(1, 3)))
    # block means sit at the low-res texel centres; averaging normals costs < 0.1 deg here
    assert angles(lo, block).mean() < 0.1


def test_per_texel_strength_is_resolution_dependent_and_named():
    h = ramp_x(8, 64)  # rise 1/64 per texel
    n, stats = height_to_normals(h, OPS["normal"].parameters(per_texel_strength=64.0))
    assert stats.strength_u == -64.0
    np.testing.assert_allclose(n[4, 4, 0], -np.sqrt(0.5), atol=1e-6)
    n2, _ = height_to_normals(ramp_x(8, 128), OPS["normal"].parameters(per_texel_strength=64.0))
    assert n2[4, 4, 0] > -0.5  # half the slope per texel: less tilt


# ---------------------------------------------------------------------------- borders

def test_wrap_versus_clamp_at_borders():
    hgt, du, dv = sines(64, 64, fu=1, fv=1)
    exact = normals_from_gradient(du, dv)
    wrap, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(border="wrap"))
    clamp, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(border="clamp"))
    assert angles(wrap[:, 0], exact[:, 0]).max() < 0.5
    assert angles(clamp[:, 0], exact[:, 0]).max() > 2.0  # clamp halves the border slope
    np.testing.assert_allclose(wrap[2:-2, 2:-2], clamp[2:-2, 2:-2], atol=1e-7)
    # a non-tiling ramp under wrap jumps back at the border: a steep seam
    ramp = ramp_x(8, 32)
    n, _ = height_to_normals(ramp, OPS["normal"].parameters(border="wrap"))
    assert n[4, 0, 0] > 0.5 and n[4, 16, 0] < 0


# ---------------------------------------------------------------------------- stability

@pytest.mark.parametrize("scale", [0.0, 1e-9, 1.0, 1e9, -3.0, -1e9])
def test_extreme_scales_are_finite_and_unit(scale):
    hgt, _, _ = gaussian(33, 47)
    n, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(scale=scale))
    assert_unit_finite(n)
    if scale == 0.0:
        np.testing.assert_array_equal(n, np.broadcast_to([0, 0, 1], n.shape))


def test_negative_scale_mirrors_x_and_y():
    hgt, _, _ = gaussian(32, 32)
    a, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(scale=2.0))
    b, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(scale=-2.0))
    np.testing.assert_allclose(a[..., :2], -b[..., :2], atol=1e-7)
    np.testing.assert_allclose(a[..., 2], b[..., 2], atol=1e-7)


def test_huge_scale_makes_slopes_horizontal_and_flat_stays_flat():
    h = np.zeros((8, 8), np.float32)
    h[:, 4:] = 1.0
    n, stats = height_to_normals(h, OPS["normal"].parameters(scale=1e25))
    assert stats.safe_path
    assert_unit_finite(n)
    np.testing.assert_allclose(n[4, 4], [-1, 0, 0], atol=1e-6)
    np.testing.assert_array_equal(n[4, 0], [0, 0, 1])


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1), (2, 2), (4097, 3), (3, 4097)])
@pytest.mark.parametrize("kernel", nm.KERNELS)
def test_tiny_and_thin_maps(shape, kernel):
    h = np.random.default_rng(0).random(shape, dtype=np.float32)
    n, _ = height_to_normals(h, OPS["normal"].parameters(kernel=kernel, border="wrap", scale=0.01))
    assert n.shape == shape + (3,)
    assert_unit_finite(n)
    if shape == (1, 1):
        np.testing.assert_array_equal(n[0, 0], [0, 0, 1])


def test_constant_map_is_flat():
    n, _ = height_to_normals(np.full((17, 5), 0.7, np.float32), OPS["normal"].parameters(scale=100.0))
    np.testing.assert_array_equal(n, np.broadcast_to([0, 0, 1], n.shape))


@pytest.mark.parametrize("kernel", nm.KERNELS)
def test_one_texel_checkerboard(kernel):
    y, x = np.mgrid[0:32, 0:32]
    h = ((x + y) % 2).astype(np.float32)
    n, _ = height_to_normals(h, OPS["normal"].parameters(kernel=kernel, border="wrap", scale=10.0))
    assert_unit_finite(n)
    if kernel in ("central", "sobel", "scharr", "spectral"):
        # these kernels cannot see the Nyquist frequency: the checkerboard is flat
        np.testing.assert_allclose(n[..., 2], 1.0, atol=1e-5)


def test_nan_and_inf_patches_are_filled_from_nearest_and_counted():
    hgt, _, _ = gaussian(64, 64)
    h = hgt.astype(np.float32)
    clean, _ = height_to_normals(h.copy(), OPS["normal"].parameters())
    h[10:14, 10:14] = np.nan
    h[40, 50] = np.inf
    h[41, 50] = -np.inf
    n, stats = height_to_normals(h, OPS["normal"].parameters())
    assert stats.nonfinite_fixed == 16 + 2
    assert_unit_finite(n)
    far = np.ones((64, 64), bool)
    far[7:17, 7:17] = False
    far[37:45, 47:54] = False
    np.testing.assert_array_equal(n[far], clean[far])


def test_all_nan_map_is_refused():
    with pytest.raises(BakeError, match="no finite texel"):
        height_to_normals(np.full((4, 4), np.nan, np.float32))


def test_full_range_16_bit_map():
    h = np.zeros((64, 64), np.float32)
    h[:, 32:] = 1.0  # 0 -> 65535 step
    n, _ = height_to_normals(h, OPS["normal"].parameters(scale=1.0))
    assert_unit_finite(n)
    assert n[0, 31, 0] < -0.99  # a full-range step with s=1 at 64 px is nearly horizontal


@pytest.mark.parametrize("given,message", [
    ({"scale": float("nan")}, "finite"),
    ({"scale": float("inf")}, "finite"),
    ({"kernel": "bogus"}, "kernel: must be one of"),
    ({"border": "mirror"}, "border: must be one of"),
    ({"kernel": "spectral", "border": "clamp"}, "tiling"),
    ({"presmooth": -1.0}, "presmooth: -1.0 is out of range"),
])
def test_bad_parameters_are_refused_by_the_declaration(given, message):
    with pytest.raises(UsageError, match=message):
        OPS["normal"].validate(given, {"height"}, Path("n.png"))


def test_absurd_scale_and_heights_are_refused():
    with pytest.raises(BakeError, match="absurd"):
        height_to_normals(np.zeros((4, 4), np.float32), OPS["normal"].parameters(scale=1e30))
    h = np.zeros((4, 4), np.float32)
    h[0, 0] = 3e38
    h[1, 1] = -3e38
    with pytest.raises(BakeError, match="span"):
        height_to_normals(h)


def test_deterministic_and_thread_independent():
    h = np.random.default_rng(4).random((300, 257), dtype=np.float32)
    a, _ = height_to_normals(h, OPS["normal"].parameters(kernel="sobel"), threads=1)
    b, _ = height_to_normals(h, OPS["normal"].parameters(kernel="sobel"), threads=2)
    np.testing.assert_array_equal(a, b)


# ---------------------------------------------------------------------------- encoding, mips

def test_flat_normal_encodes_to_128_128_255():
    enc = quantise(encode_unsigned(np.array([[[0, 0, 1]]], np.float32)), "uint8")
    np.testing.assert_array_equal(np.rint(enc * 255), [[[128, 128, 255]]])


def test_encoding_error_grows_with_fewer_bits():
    _, du, dv = gaussian(128, 128)
    n = normals_from_gradient(du, dv)
    e8, e16, eh = (nm.encoding_error(n, d)["max_deg"] for d in ("uint8", "uint16", "half"))
    assert 0.05 < e8 < 0.7 and e16 < 0.01 and eh < 0.1 and e16 < e8


def test_mips_are_unit_and_average_direction():
    hgt, _, _ = sines(64, 64)
    n, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(scale=1.0))
    mips = nm.normal_mips(n)
    assert [m.shape[0] for m in mips] == [32, 16, 8, 4, 2, 1]
    for m in mips:
        assert_unit_finite(m)
    direct = unit_vectors(n.reshape(32, 2, 32, 2, 3).sum(axis=(1, 3)))
    np.testing.assert_allclose(mips[0], direct, atol=1e-6)


def test_mips_of_odd_and_thin_maps():
    n = unit_vectors(np.random.default_rng(1).standard_normal((5, 3, 3)).astype(np.float32))
    n[..., 2] = np.abs(n[..., 2])
    shapes = [m.shape[:2] for m in nm.normal_mips(n)]
    assert shapes == [(2, 1), (1, 1)]              # max(1, N >> i), as KTX2 and DDS


def test_mip_of_opposing_normals_falls_back_to_flat():
    n = np.zeros((2, 2, 3), np.float32)
    n[0, 0] = n[1, 1] = [1, 0, 0]
    n[0, 1] = n[1, 0] = [-1, 0, 0]
    np.testing.assert_array_equal(nm.normal_mips(n)[0][0, 0], [0, 0, 1])


def test_select_channel_rules():
    px = np.arange(2 * 2 * 4, dtype=np.float32).reshape(2, 2, 4)
    np.testing.assert_array_equal(nm.select_channel(px, "b"), px[..., 2])
    np.testing.assert_array_equal(nm.select_channel(px[..., :2], "a"), px[..., 1])
    lum = nm.select_channel(px, "luminance")
    np.testing.assert_allclose(lum, 0.2126 * px[..., 0] + 0.7152 * px[..., 1]
                               + 0.0722 * px[..., 2], rtol=1e-6)
    with pytest.raises(UsageError, match="channel 'g'"):
        nm.select_channel(px[..., :1], "g")


@pytest.mark.parametrize("kernel,border", [("central", "clamp"), ("central", "wrap"),
                                           ("central4", "wrap"), ("sobel", "clamp"),
                                           ("scharr", "wrap"), ("forward", "clamp"),
                                           ("spectral", "wrap")])
@pytest.mark.parametrize("depth", ["uint8", "uint16"])
def test_row_blocks_store_the_same_integers_as_the_whole_map(kernel, border, depth):
    from bakery.ops.normals import (
        encoding_error,
        height_to_normals,
        height_to_stored_normals,
    )
    from bakery.ops.quantise import quantise_unsigned

    rng = np.random.default_rng(5)
    h = rng.random((300, 230), dtype=np.float32)     # several blocks, odd sizes
    options = OPS["normal"].parameters(scale=0.02, kernel=kernel, border=border)
    whole, _ = height_to_normals(h, options)
    stored, sample, _ = height_to_stored_normals(h, options, depth, sample_every=7)
    assert stored.dtype == (np.uint8 if depth == "uint8" else np.uint16)
    np.testing.assert_array_equal(stored, quantise_unsigned(whole, depth))
    np.testing.assert_array_equal(sample, whole[::7])
    texels = sample.shape[0] * sample.shape[1]
    assert encoding_error(sample, depth, max_texels=texels) == \
        encoding_error(whole, depth, max_texels=texels)


@pytest.mark.parametrize("depth", ["uint8", "uint16"])
def test_row_blocks_round_every_texel_as_the_writer_does(depth):
    """Over a million texels of steep random normals the stored integers are the writer's
    to the bit (an equivalent-looking formula, ``v * top / 2 + top / 2``, rounds 18 of
    them (8-bit) or 3,298 (16-bit) the other way)."""
    from bakery.ops.normals import height_to_normals, height_to_stored_normals
    from bakery.ops.quantise import quantise_unsigned

    rng = np.random.default_rng(11)
    h = rng.random((1024, 1024), dtype=np.float32)
    options = OPS["normal"].parameters(scale=0.003)
    whole, _ = height_to_normals(h, options)
    stored, _, _ = height_to_stored_normals(h, options, depth)
    np.testing.assert_array_equal(stored, quantise_unsigned(whole, depth))


def test_masked_stride_picks_what_indexing_then_striding_picks():
    from bakery.bakes.figures import masked_stride

    rng = np.random.default_rng(1)
    values = rng.random((1100, 1300, 3), dtype=np.float32)   # more than one block of rows
    mask = rng.random((1100, 1300)) > 0.3
    for max_texels in (1, 1000, 77_777, 10**9):
        step = max(1, int(mask.sum()) // max_texels)
        np.testing.assert_array_equal(masked_stride(values, mask, max_texels),
                                      values[mask][::step])
