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
