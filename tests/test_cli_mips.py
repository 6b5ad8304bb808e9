"""`bakery mips` end to end: colour in linear light into level files and KTX2, normal maps
recognised and renormalised, alpha coverage as stored, and bad input refused."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bakery.io import images
from bakery.io.textures import decode_texture


def _checker(path, size=16):
    y, x = np.mgrid[:size, :size]
    c = ((x + y) % 2).astype(np.uint8) * 255
    images.write_image(path, np.repeat(c[..., None], 3, axis=2))   # 8-bit, no colour tag
    return path


def _report(run_cli, tmp_path, *args):
    res = run_cli("mips", *args, "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    return json.loads((tmp_path / "r.json").read_text())


def test_an_srgb_checker_mips_to_188_in_level_files(tmp_path, run_cli):
    src = _checker(tmp_path / "checker.png")
    rep = _report(run_cli, tmp_path, src, "-o", tmp_path / "c.png")
    assert rep["settings"]["kind_used"] == "color"
    assert "no colour tag" in rep["settings"]["kind_reason"]
    for level in range(1, 5):
        px, info = images.read_image(tmp_path / f"c_mip{level}.png")
        assert info.is_integer and px.shape[:2] == (16 >> level,) * 2
        assert (np.rint(px * 255) == 188).all()     # linear 0.5, not 128
    assert [r["size"] for r in rep["levels"]] == ["16x16", "8x8", "4x4", "2x2", "1x1"]
    assert rep["figures"]["psnr_db"] == float("inf") and rep["figures"]["mips_psnr_min_db"] > 50


def test_an_srgb_checker_mips_to_188_in_an_rgba8_srgb_ktx2(tmp_path, run_cli):
    src = _checker(tmp_path / "checker.png")
    rep = _report(run_cli, tmp_path, src, "-o", tmp_path / "c.ktx2", "--format", "rgba8_srgb",
                  "--mip-filter", "lanczos3", "--mip-wrap", "wrap")
    tex = images.read_texture(tmp_path / "c.ktx2")
    assert tex.format == "rgba8_srgb" and len(tex.levels) == 5
    for level in decode_texture(tex)[1:]:
        assert (np.rint(level[0][..., :3] * 255) == 188).all()
    assert rep["settings"]["format"] == "rgba8_srgb"


def test_a_normal_map_is_recognised_and_renormalised(tmp_path, run_cli):
    from bakery.ops.vectors import unit_vectors

    rng = np.random.default_rng(2)
    n = rng.standard_normal((32, 32, 3)).astype(np.float32)
    n[..., 2] = np.abs(n[..., 2]) + 1.0
    n = unit_vectors(n)
    images.write_image(tmp_path / "bumps.png", (n + 1) / 2)
    rep = _report(run_cli, tmp_path, tmp_path / "bumps.png", "-o", tmp_path / "m.exr",
                  "--mips-in-file", "--mip-filter", "mitchell")
    assert rep["settings"]["kind_used"] == "normal"
    assert "unit vector" in rep["settings"]["kind_reason"]
    levels = images.read_mip_levels(tmp_path / "m.exr")
    assert len(levels) == 6
    for level in levels:
        np.testing.assert_allclose(np.linalg.norm(level, axis=-1), 1.0, atol=2e-3)
    assert rep["figures"]["mips_encoding_error_max_deg"] < 0.2     # half floats
    assert all(0 < r["mean_length"] < 1 for r in rep["levels"][1:])
    # by name alone: a BC5 KTX2 of the same map
    images.write_image(tmp_path / "rock_n.png", (n + 1) / 2 * 0.5)  # not unit: the name says
    rep = _report(run_cli, tmp_path, tmp_path / "rock_n.png", "-o", tmp_path / "rock.ktx2")
    assert rep["settings"]["kind_used"] == "normal" and rep["settings"]["format"] == "bc5"
    assert rep["settings"]["kind_reason"] == "the file name ends _n"


def test_alpha_cutout_keeps_the_coverage_as_stored(tmp_path, run_cli):
    from test_ops_mips import _foliage

    img = np.zeros((64, 64, 4), np.float32)
    img[..., 1] = 0.5
    img[..., 3] = _foliage()
    images.write_image(tmp_path / "leaves.png", img)
    rep = _report(run_cli, tmp_path, tmp_path / "leaves.png", "-o", tmp_path / "l.png",
                  "--kind", "alpha-cutout", "--alpha-cutoff", "0.5")
    base = rep["figures"]["alpha_coverage"]
    for row in rep["levels"]:
        side = int(row["size"].split("x")[0])
        px, _ = images.read_image(tmp_path / ("l.png" if row["level"] == 0 else
                                              f"l_mip{row['level']}.png"))
        got = float(np.mean(px[..., 3] >= 0.5))
        assert got == row["coverage"]
        assert abs(got - base) <= max(0.01, 0.5 / side ** 2 + 1e-9), row


@pytest.mark.parametrize("args, code, text", [
    (["missing.png"], 4, "no such file"),
    (["{rgb}", "--kind", "alpha-cutout"], 5, "no alpha"),
    (["{rgb}", "--alpha-cutoff", "0.5"], 2, "alpha-cutout"),
    (["{rgb}", "--format", "bc5", "-o", "{out}.ktx2"], 2, "normal maps"),
    (["{rgb}", "--mip-filter", "sinc"], 2, "sinc"),
    (["{rgb}", "--roughness-from", "{small}", "--kind", "roughness"], 5, "--resize"),
])
def test_bad_input_is_refused_with_its_exit_code(tmp_path, run_cli, args, code, text):
    rgb = _checker(tmp_path / "rgb.png")
    images.write_image(tmp_path / "small.png", np.full((8, 8, 3), 0.5, np.float32))
    out = str(tmp_path / "o")
    args = [a.format(rgb=rgb, small=tmp_path / "small.png", out=out) for a in args]
    if "-o" not in args:
        args += ["-o", out + ".png"]
    res = run_cli("mips", *args)
    assert res.code == code, res.err
    assert text in res.err
    assert not list(tmp_path.glob("o*"))                 # nothing half-written


def test_normal_mips_take_the_filter_and_the_border_as_wrap(tmp_path, run_cli):
    from support import sines

    from bakery.ops import mips
    from bakery.ops.normals import height_to_normals
    from bakery.registry import OPS

    hgt, _, _ = sines(32, 32)
    images.write_image(tmp_path / "h.exr", hgt.astype(np.float32), depth="float")
    res = run_cli("normal", tmp_path / "h.exr", "-o", tmp_path / "n.exr", "--depth", "float",
                  "--border", "wrap", "--mips", "--mip-filter", "lanczos3", "--report",
                  tmp_path / "r.json")
    assert res.code == 0, res.err
    assert json.loads((tmp_path / "r.json").read_text())["settings"]["mip_wrap"] == "wrap"
    n, _ = height_to_normals(hgt.astype(np.float32), OPS["normal"].parameters(border="wrap"))
    want = mips.mip_chain(n, kind="normal", filter="lanczos3", wrap="wrap")
    for level in (1, 3):
        got, _ = images.read_image(tmp_path / f"n_mip{level}.exr")
        np.testing.assert_allclose(got, want[level], atol=1e-6)


def test_roughness_from_normals_grows_with_their_spread_and_keeps_a_flat_map(tmp_path,
                                                                           run_cli):
    from bakery.ops import mips as mp
    from bakery.ops.roughness import roughness_mips
    from bakery.ops.vectors import unit_vectors

    size = 32
    y, x = (np.mgrid[:size, :size] + 0.5) * (2 * np.pi / 8)
    bumps = unit_vectors(np.stack([-0.3 * np.cos(x) * np.sin(y), -0.3 * np.sin(x) * np.cos(y),
                                   np.ones_like(x)], axis=-1).astype(np.float32))
    flat = np.zeros_like(bumps)
    flat[..., 2] = 1.0
    rough = np.full((size, size), 0.3, np.float32)
    images.write_image(tmp_path / "rough.exr", rough, depth="float")
    for name, normals in (("flat", flat), ("bumps", bumps)):
        images.write_image(tmp_path / f"{name}_n.exr", normals, depth="float")
        rep = _report(run_cli, tmp_path, tmp_path / "rough.exr", "-o",
                      tmp_path / f"r_{name}.exr", "--roughness-from", tmp_path / f"{name}_n.exr",
                      "--depth", "float", "--mips-in-file")
        assert rep["settings"]["kind_used"] == "roughness"
        got = images.read_mip_levels(tmp_path / f"r_{name}.exr")
        want = roughness_mips(normals, rough, mp.level_sizes(size, size))
        assert len(got) == len(want) == 6
        for g, w in zip(got, want, strict=True):
            assert np.array_equal(g[..., 0], w)          # the file holds the op's chain
        if name == "flat":                               # no spread: 0.3 at every level
            assert all((g[..., 0] == np.float32(0.3)).all() for g in got)
        else:                                            # the bumps' spread widens the lobe
            assert got[3][..., 0].min() > 0.31 and got[0][..., 0].max() == np.float32(0.3)


@pytest.mark.parametrize("platform, colour, normal", [("desktop", "bc7_srgb", "bc5"),
                                                       ("mobile", "astc_4x4_srgb", "eac_rg11"),
                                                       ("web", "etc2_rgba_srgb", "eac_rg11")])
def test_the_platform_picks_the_gpu_format_and_dds_is_refused_off_the_desktop(
        tmp_path, run_cli, platform, colour, normal):
    src = _checker(tmp_path / "checker.png", size=8)
    flat = np.zeros((8, 8, 3), np.float32)
    flat[..., 2] = 1.0
    images.write_image(tmp_path / "flat_normal.png", (flat + 1) / 2)
    for name, want in (("checker.png", colour), ("flat_normal.png", normal)):
        out = tmp_path / f"{platform}_{name}.ktx2"
        assert run_cli("mips", tmp_path / name, "-o", out, "--platform", platform,
                       "-q").code == 0
        assert images.read_texture(out).format == want
    res = run_cli("mips", src, "-o", tmp_path / "c.dds", "--platform", platform, "-q")
    assert res.code == (0 if platform == "desktop" else 6), res.err
    if platform != "desktop":
        assert "write c.ktx2" in res.err and not (tmp_path / "c.dds").exists()


def test_a_lossy_file_is_refused_for_data_chains_and_taken_for_colour(tmp_path, run_cli):
    """JPEG changes every texel: a chain of data (a one-channel height) is refused with
    exit 2 before any level is written, unless --allow-lossy; a colour chain may be JPEG."""
    height = tmp_path / "h.png"
    images.write_image(height, np.linspace(0, 1, 256, dtype=np.float32).reshape(16, 16, 1),
                       depth="uint16")
    res = run_cli("mips", height, "-o", tmp_path / "h.jpg")
    assert res.code == 2 and "this chain is data" in res.err and "--allow-lossy" in res.err
    assert not list(tmp_path.glob("h*.jpg"))
    assert run_cli("mips", height, "-o", tmp_path / "h.jpg", "--allow-lossy").code == 0
    assert (tmp_path / "h_mip1.jpg").is_file()
    src = _checker(tmp_path / "checker.png")
    assert run_cli("mips", src, "-o", tmp_path / "c.jpg").code == 0


def test_alpha_weighting_goes_with_colour_that_has_alpha(tmp_path, run_cli):
    """--alpha-weighted on an RGBA picture bakes; on a one-channel height it is a usage
    error naming the option (exit 2), before any level is written."""
    rgba = np.zeros((16, 16, 4), np.float32)
    rgba[4:12, 4:12] = (1.0, 0.0, 0.0, 1.0)
    images.write_image(tmp_path / "a.png", rgba, depth="uint8")
    assert run_cli("mips", tmp_path / "a.png", "-o", tmp_path / "a_m.png", "--kind", "color",
                   "--alpha-weighted").code == 0
    height = tmp_path / "h.png"
    images.write_image(height, np.zeros((16, 16, 1), np.float32), depth="uint16")
    res = run_cli("mips", height, "-o", tmp_path / "h_m.png", "--alpha-weighted")
    assert res.code == 2 and "--alpha-weighted" in res.err, res.err
    assert not list(tmp_path.glob("h_m*"))
