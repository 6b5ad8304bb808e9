"""`bakery normal` end to end on real PNG and EXR files."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import gaussian, normals_from_gradient, run_subprocess, sines

from bakery.io import images
from bakery.ops import normals as nm
from bakery.ops.quantise import decode_unsigned
from bakery.ops.vectors import angle_deg


@pytest.fixture
def bump_png16(tmp_path):
    hgt, du, dv = gaussian(128, 128, amp=0.5)
    path = tmp_path / "bump.png"
    images.write_image(path, hgt.astype(np.float32), depth="uint16")
    return path, du, dv


def decoded(path):
    px, info = images.read_image(path)
    return (decode_unsigned(px) if info.is_integer else px), info


def test_png16_to_png8_matches_analytic(tmp_path, run_cli, bump_png16):
    src, du, dv = bump_png16
    out = tmp_path / "n.png"
    res = run_cli("normal", src, "-o", out, "--scale", "0.5", "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    assert "border=clamp" in res.err and "kernel=central" in res.err
    n, info = decoded(out)
    assert info.depth == "uint8" and info.channels == 3
    err = angle_deg(n, normals_from_gradient(du, dv, scale=0.5))
    assert err.mean() < 0.5 and err.max() < 2.0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["figures"]["encoding_error_max_deg"] < 0.7
    assert rep["counts"]["nonfinite_heights_filled"] == 0


def test_exr_output_is_signed_and_unit(tmp_path, run_cli, bump_png16):
    src, du, dv = bump_png16
    out = tmp_path / "n.exr"
    assert run_cli("normal", src, "-o", out, "--depth", "float").code == 0
    n, info = decoded(out)
    assert info.depth == "float" and n.min() < 0
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-6)
    err = angle_deg(n, normals_from_gradient(du, dv, scale=1.0))
    assert err.mean() < 0.1


def test_flat_height_writes_128_128_255(tmp_path, run_cli):
    images.write_image(tmp_path / "flat.png", np.full((4, 4, 1), 0.5, np.float32))
    assert run_cli("normal", tmp_path / "flat.png", "-o", tmp_path / "n.png").code == 0
    px, _ = images.read_image(tmp_path / "n.png")
    np.testing.assert_array_equal(np.rint(px * 255), np.broadcast_to([128, 128, 255], px.shape))


def test_directx_flips_the_stored_green(tmp_path, run_cli, bump_png16):
    src, _, _ = bump_png16
    run_cli("normal", src, "-o", tmp_path / "gl.exr")
    run_cli("normal", src, "-o", tmp_path / "dx.exr", "--green", "directx")
    gl, _ = decoded(tmp_path / "gl.exr")
    dx, _ = decoded(tmp_path / "dx.exr")
    np.testing.assert_array_equal(gl[..., 1], -dx[..., 1])
    np.testing.assert_array_equal(gl[..., 0], dx[..., 0])
    # the bump's top half faces up the image in opengl
    assert gl[32, 64, 1] > 0.1


def test_channel_and_invert(tmp_path, run_cli):
    hgt, du, dv = sines(256, 256)
    px = np.zeros((256, 256, 4), np.float32)
    px[..., 2] = hgt + 0.5
    px[..., 3] = 1.0
    images.write_image(tmp_path / "h.exr", px, depth="float")
    assert run_cli("normal", tmp_path / "h.exr", "-o", tmp_path / "b.exr", "--channel", "b",
                   "--invert", "--border", "wrap", "--depth", "float").code == 0
    n, _ = decoded(tmp_path / "b.exr")
    exact = normals_from_gradient(-du, -dv)
    assert angle_deg(n, exact).mean() < 0.1
    res = run_cli("normal", tmp_path / "h.exr", "-o", tmp_path / "x.exr", "--channel", "a")
    assert res.code == 0  # alpha of a 4-channel file is a legal height (flat here)


def test_xy_output_rebuilds_z(tmp_path, run_cli, bump_png16):
    src, du, dv = bump_png16
    assert run_cli("normal", src, "-o", tmp_path / "xy.exr", "--xy", "--depth", "float").code == 0
    px, info = images.read_image(tmp_path / "xy.exr")
    assert info.channels == 2 and info.channel_names == ("R", "G")
    n = nm.reconstruct_z(px)
    assert angle_deg(n, normals_from_gradient(du, dv)).mean() < 0.1
    assert run_cli("normal", src, "-o", tmp_path / "xy.png", "--xy").code == 0
    px, info = images.read_image(tmp_path / "xy.png")
    assert info.channels == 3 and (px[..., 2] == 0).all()


def test_mips_are_written_and_unit(tmp_path, run_cli, bump_png16):
    src, _, _ = bump_png16
    assert run_cli("normal", src, "-o", tmp_path / "n.exr", "--mips").code == 0
    sizes = []
    for i in range(1, 8):
        n, info = decoded(tmp_path / f"n_mip{i}.exr")
        sizes.append(info.width)
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=2e-3)  # half precision
    assert sizes == [64, 32, 16, 8, 4, 2, 1]
    assert not (tmp_path / "n_mip8.exr").exists()


def test_nan_heights_are_counted_or_refused(tmp_path, run_cli):
    px = np.zeros((16, 16, 1), np.float32)
    px[3:5, 3:5] = np.nan
    import OpenImageIO as oiio

    path = str(tmp_path / "nan.exr")
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(16, 16, 1, "float"))
    out.write_image(px)
    out.close()
    res = run_cli("normal", path, "-o", tmp_path / "n.png")
    assert res.code == 0 and "nonfinite_heights_filled=4" in res.err
    res = run_cli("normal", path, "-o", tmp_path / "m.png", "--on-nonfinite", "error")
    assert res.code == 4 and "4 height texels are NaN or Inf" in res.err
    assert not (tmp_path / "m.png").exists()


def test_deterministic_bytes(tmp_path, run_cli, bump_png16):
    src, _, _ = bump_png16
    for name in ("a", "b"):
        run_cli("normal", src, "-o", tmp_path / f"{name}.png")
        run_cli("normal", src, "-o", tmp_path / f"{name}.exr")
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()


@pytest.mark.parametrize("args,code,message", [
    (["missing.png", "-o", "n.png"], 4, "no such file"),
    (["h.png", "-o", "n.xyz"], 6, "unknown output extension"),
    (["h.png", "-o", "n.png", "--depth", "half"], 2, "cannot store depth"),
    (["h.png", "-o", "n.png", "--scale", "nan"], 2, "finite"),
        (["h.png", "-o", "n.png", "--scale", "1e40"], 2, "out of range"),
        (["h.png", "-o", "n.png", "--scale", "5e29"], 5, "absurd"),
    (["h.png", "-o", "n.png", "--kernel", "spectral"], 2, "tiling"),
    (["h.png", "-o", "n.png", "--channel", "g"], 2, "channel 'g'"),
    (["h.png", "-o", "n.exr", "--compression", "lzw"], 2, "unknown compression"),
    (["h.png", "-o", "n.png", "--kernel", "nope"], 2, "nope"),
])
def test_bad_inputs(tmp_path, run_cli, monkeypatch, args, code, message):
    monkeypatch.chdir(tmp_path)
    images.write_image(tmp_path / "h.png", np.zeros((8, 8, 1), np.float32))
    res = run_cli("normal", *args)
    assert res.code == code, res.err
    assert message in res.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.png"]


def test_normal_does_not_import_mesh_packages(tmp_path):
    images.write_image(tmp_path / "h.png", np.zeros((8, 8, 1), np.float32))
    code = ("import sys; from bakery.cli import main\n"
            f"try:\n    main(['normal', {str(tmp_path / 'h.png')!r}, '-o', "
            f"{str(tmp_path / 'n.png')!r}, '-q'])\nexcept SystemExit as e:\n    assert e.code == 0\n"
            "print([m for m in ('trimesh', 'xatlas', 'numba') if m in sys.modules])")
    res = run_subprocess("-c", code)
    assert res.stdout.strip().splitlines()[-1] == "[]", res.stdout + res.stderr
