"""`bakery cubemap`, `latlong` and `preview` end to end on real files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import angle_deg, assets_or_skip, direction_env, table_face

from bakery.io import cubes, images
from bakery.ops import cube as cm

LAYOUTS = ["faces", "hcross", "vcross", "vcross-fnz", "strip", "vstrip", "exr-parts"]


@pytest.fixture
def dir_env(tmp_path):
    path = tmp_path / "env.exr"
    images.write_image(path, direction_env(256, 128, "unity"), depth="float")
    return path


@pytest.mark.parametrize("layout", LAYOUTS)
def test_every_layout_on_disk_decodes_to_the_face_table(tmp_path, run_cli, dir_env, layout):
    out = tmp_path / "cube.exr"
    res = run_cli("cubemap", dir_env, "-o", out, "--size", "16", "--layout", layout,
                  "--depth", "float", "--filter", "bilinear")
    assert res.code == 0, res.err
    faces, _, files = cubes.read_cube(out, layout if layout != "exr-parts" else "auto")
    assert len(files) == (6 if layout == "faces" else 1)
    for f in range(6):
        assert angle_deg(faces[f].astype(np.float64), table_face(f, 16)).max() < 0.05 * 90 / 16


@pytest.mark.parametrize("longitude", cm.LONGITUDES)
def test_longitudes_from_the_cli(tmp_path, run_cli, longitude):
    src = tmp_path / "env.exr"
    images.write_image(src, direction_env(256, 128, longitude), depth="float")
    out = tmp_path / "c.exr"
    assert run_cli("cubemap", src, "-o", out, "--size", "8", "--layout", "hcross",
                   "--longitude", longitude, "--depth", "float", "--filter", "bilinear").code == 0
    faces, _, _ = cubes.read_cube(out)
    for f in range(6):
        assert angle_deg(faces[f].astype(np.float64), table_face(f, 8)).max() < 0.1 * 90 / 8


def test_face_files_are_named_by_the_pattern(tmp_path, run_cli, dir_env):
    out = tmp_path / "sky.png"
    assert run_cli("cubemap", dir_env, "-o", out, "--size", "4", "--face-names",
                   "right,left,up,down,front,back", "--mips").code == 0
    names = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("sky"))
    assert "sky_right.png" in names and "sky_back_mip2.png" in names
    assert len(names) == 6 * 3


def test_round_trip_latlong(tmp_path, run_cli, dir_env):
    assert run_cli("cubemap", dir_env, "-o", tmp_path / "c.exr", "--size", "32",
                   "--layout", "exr-parts", "--depth", "float").code == 0
    assert run_cli("latlong", tmp_path / "c.exr", "-o", tmp_path / "back.exr", "--width", "128",
                   "--depth", "float", "--samples", "1").code == 0
    back, _ = images.read_image(tmp_path / "back.exr")
    err = angle_deg(back.astype(np.float64), direction_env(128, 64, "unity").astype(np.float64))
    assert err.max() < 0.2 * 90 / 32


def test_ldr_png_is_filtered_in_linear_light(tmp_path, run_cli):
    # half the sky at sRGB code 255, half at 0: the linear mean is 0.5, i.e. sRGB code 188
    env = np.zeros((64, 128, 3), np.float32)
    env[:, ::2] = 1.0
    images.write_image(tmp_path / "stripes.png", env)
    assert run_cli("cubemap", tmp_path / "stripes.png", "-o", tmp_path / "c.png",
                   "--size", "2", "--layout", "strip", "--filter", "area").code == 0
    px, info = images.read_image(tmp_path / "c.png")
    assert info.colorspace.startswith("srgb")
    centre = np.rint(px[1, 1] * 255)  # a texel of +X, away from the poles
    assert abs(centre[0] - 188) <= 2


def test_hdr_sun_and_half_overflow_are_reported(tmp_path, run_cli):
    env = np.full((64, 128, 3), 0.5, np.float32)
    env[30:32, 60:62] = 1e6
    env[5, 5] = np.nan
    env[6, 6] = np.inf
    import OpenImageIO as oiio

    path = str(tmp_path / "sun.exr")
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(128, 64, 3, "float"))
    out.write_image(env)
    out.close()
    res = run_cli("cubemap", path, "-o", tmp_path / "c.exr", "--size", "8", "--layout", "strip",
                  "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["counts"]["nonfinite_texels_filled"] == 2
    assert rep["counts"]["clamped_on_write"] > 0 and "65504" in res.err
    px, _ = images.read_image(tmp_path / "c.exr")
    assert np.isfinite(px).all()


def test_hdr_radiance_format(tmp_path, run_cli, dir_env):
    assert run_cli("cubemap", dir_env, "-o", tmp_path / "c.hdr", "--size", "8",
                   "--layout", "vcross").code == 0
    assert images.read_info(tmp_path / "c.hdr").width == 24


def test_preview_renders_a_mirror_sphere(tmp_path, run_cli):
    # +Y white, everything else black: the sphere's top reflects white, its bottom black
    n = 16
    faces = np.zeros((6, n, n, 3), np.float32)
    faces[2] = 1.0
    images.write_image(tmp_path / "c.exr", cm.assemble(faces, "hcross"), depth="float")
    res = run_cli("preview", tmp_path / "c.exr", "-o", tmp_path / "p.png", "--size", "64")
    assert res.code == 0, res.err
    px, _ = images.read_image(tmp_path / "p.png")
    assert px[14, 32].mean() > 0.9   # near the top of the sphere: reflects +Y
    assert px[50, 32].mean() < 0.1   # near the bottom: reflects -Y (black)
    assert px[2, 2].mean() < 0.1     # background straight ahead (-Z): black


def test_preview_with_a_normal_map(tmp_path, run_cli):
    faces = np.stack([np.full((8, 8, 3), f / 5.0, np.float32) for f in range(6)])
    images.write_image(tmp_path / "c.exr", cm.assemble(faces, "strip"), depth="float")
    flat = np.zeros((8, 8, 3), np.float32)
    flat[..., 2] = 1.0
    images.write_image(tmp_path / "flat.exr", flat, depth="float")
    a = run_cli("preview", tmp_path / "c.exr", "-o", tmp_path / "a.png", "--size", "32")
    b = run_cli("preview", tmp_path / "c.exr", "-o", tmp_path / "b.png", "--size", "32",
                "--normal-map", tmp_path / "flat.exr")
    assert a.code == 0 and b.code == 0, b.err
    pa, _ = images.read_image(tmp_path / "a.png")
    pb, _ = images.read_image(tmp_path / "b.png")
    assert np.abs(pa - pb).max() <= 1 / 255 + 1e-6  # a flat normal map changes nothing


def test_real_panorama(tmp_path, run_cli):
    src = assets_or_skip("env", "papermill.jpg")
    res = run_cli("cubemap", src, "-o", tmp_path / "c.png", "--size", "128", "--layout", "hcross",
                  "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["settings"]["filter"] == "area" and rep["settings"]["source_encoding"] == "srgb"
    assert rep["figures"]["mean_radiance_rel_error"] < 1e-3
    assert run_cli("preview", tmp_path / "c.png", "-o", tmp_path / "p.png", "--size", "64").code == 0


def test_deterministic(tmp_path, run_cli, dir_env):
    for name in ("a", "b"):
        run_cli("cubemap", dir_env, "-o", tmp_path / f"{name}.exr", "--size", "8",
                "--layout", "exr-parts", "--mips")
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()


@pytest.mark.parametrize("args,code,message", [
    (["missing.exr", "-o", "c.png", "--size", "8"], 4, "no such file"),
    (["square.exr", "-o", "c.png", "--size", "8"], 5, "twice as wide"),
    (["env.exr", "-o", "c.xyz", "--size", "8"], 6, "unknown output extension"),
    (["env.exr", "-o", "c.png", "--size", "0"], 2, "out of range"),
    (["env.exr", "-o", "c.png", "--size", "8", "--layout", "cross"], 2, "cross"),
    (["env.exr", "-o", "c.png", "--size", "8", "--face-names", "a,b"], 2, "six distinct"),
    (["env.exr", "-o", "c.png", "--size", "8", "--layout", "exr-parts"], 2, "exr"),
    (["env.exr", "-o", "c.png", "--size", "8", "--depth", "half"], 2, "cannot store depth"),
])
def test_bad_inputs(tmp_path, run_cli, monkeypatch, args, code, message):
    monkeypatch.chdir(tmp_path)
    images.write_image(tmp_path / "env.exr", np.ones((8, 16, 3), np.float32))
    images.write_image(tmp_path / "square.exr", np.ones((8, 8, 3), np.float32))
    res = run_cli("cubemap", *args)
    assert res.code == code, res.err
    assert message in res.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["env.exr", "square.exr"]


def test_latlong_bad_cube(tmp_path, run_cli):
    images.write_image(tmp_path / "sq.exr", np.ones((8, 8, 3), np.float32))
    res = run_cli("latlong", tmp_path / "sq.exr", "-o", tmp_path / "o.exr")
    assert res.code == 4 and "neither a cross" in res.err and "sq.exr" in res.err
    res = run_cli("latlong", tmp_path / "none.exr", "-o", tmp_path / "o.exr")
    assert res.code == 4


@pytest.mark.parametrize("layout,source_depth", [("faces", "half"), ("hcross", "float")])
def test_a_cube_made_face_by_face_equals_the_whole_cube(tmp_path, run_cli, layout,
                                                        source_depth):
    # without mips the faces are made, stored and (faces layout) written one at a time;
    # with mips the whole float cube is made first: level 0 must be the same file content,
    # clamps and error figures included. A half source is held as float16; the float one
    # has a sun beyond the half range of the output.
    rng = np.random.default_rng(11)
    pano = (rng.random((64, 128, 3)) * 4).astype(np.float32)
    pano[3:5, 10:12] = 60000.0 if source_depth == "half" else 1e6
    src = tmp_path / "sky.exr"
    images.write_image(src, pano, depth=source_depth)
    streamed, whole = tmp_path / "s.exr", tmp_path / "w.exr"
    common = ["--size", "24", "--layout", layout, "--filter", "bilinear", "--rotate", "15"]
    for out, extra in ((streamed, []), (whole, ["--mips"])):
        res = run_cli("cubemap", src, "-o", out, *common, *extra,
                      "--report", tmp_path / f"{out.stem}.json")
        assert res.code == 0, res.err
    got = cubes.read_cube(streamed, layout)[0]
    want = cubes.read_cube(whole, layout)[0]
    np.testing.assert_array_equal(got, want)
    reports = [json.loads((tmp_path / f"{n}.json").read_text()) for n in ("s", "w")]
    for key in ("mean_radiance_rel_error", "relative_error_mean", "psnr_db"):
        assert reports[0]["figures"][key] == reports[1]["figures"][key]
    assert reports[0]["levels"][0] == reports[1]["levels"][0]
    assert reports[0]["settings"]["source_depth"] == source_depth
    if source_depth == "float":
        assert got.max() == 65504.0
        clamped = reports[0]["counts"]["clamped_on_write"]
        assert clamped > 0
        assert reports[1]["counts"]["clamped_on_write"] >= clamped   # mips clamp too


def test_a_radiance_cube_reports_the_error_of_its_rgbe_values(tmp_path, run_cli):
    rng = np.random.default_rng(13)
    src = tmp_path / "sky.exr"
    images.write_image(src, (rng.random((64, 128, 3)) * 8).astype(np.float32), depth="float")
    out = tmp_path / "c.hdr"
    res = run_cli("cubemap", src, "-o", out, "--size", "16", "--filter", "bilinear",
                  "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["settings"]["error_measured_on"] == "the RGBE values the file holds"
    # the figure from the files as read back, every texel (16^2 x 6 is under the stride)
    exact, _ = cm.latlong_to_cube(images.read_image(src)[0], 16, filter="bilinear")
    back = cubes.read_cube(out, "faces")[0]
    big = exact > 1e-3
    rel = np.abs(back - exact)[big] / exact[big]
    assert report["figures"]["relative_error_mean"] == pytest.approx(float(rel.mean()),
                                                                     rel=1e-6)
    assert 1e-4 < report["figures"]["relative_error_mean"] < 1e-2


def _write_float_exr(path, pixels):
    import OpenImageIO as oiio  # bakery's own writer refuses NaN

    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2],
                                       "float"))
    out.write_image(np.ascontiguousarray(pixels, np.float32))
    out.close()
    return path


def test_a_panorama_of_the_wrong_shape_is_named(tmp_path, run_cli):
    images.write_image(tmp_path / "square.exr", np.ones((8, 8, 3), np.float32))
    res = run_cli("cubemap", tmp_path / "square.exr", "-o", tmp_path / "c.exr", "--size", "4")
    assert res.code == 5
    assert "square.exr" in res.err and "8 x 8" in res.err and "2:1" in res.err
    assert "hint:" in res.err
    res = run_cli("ibl", tmp_path / "square.exr", "-o", tmp_path / "s.exr", "--size", "4",
                  "--source-layout", "latlong")
    assert res.code == 5 and "square.exr" in res.err and "--source-layout" in res.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["square.exr"]


@pytest.mark.parametrize("command", ["cubemap", "ibl"])
def test_a_source_with_no_finite_texel_is_named(tmp_path, run_cli, command):
    src = _write_float_exr(tmp_path / "nan.exr", np.full((8, 16, 3), np.nan, np.float32))
    res = run_cli(command, src, "-o", tmp_path / "o.exr", "--size", "4")
    assert res.code == 5, res.err
    assert "nan.exr" in res.err and "NaN or Inf" in res.err and "hint:" in res.err
