"""Outputs that tell the truth: formats that cannot hold a data map are refused before any
work, and every reported error is the error of the file as written."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import sines

from bakery.io import images
from bakery.ops.normals import decode_normal_map
from bakery.ops.vectors import unit_angle_deg


@pytest.fixture
def height(tmp_path):
    path = tmp_path / "h.exr"
    images.write_image(path, sines(128, 128)[0].astype(np.float32)[..., None], depth="float")
    return path


@pytest.mark.parametrize("args", [
    ["normal", "{h}", "-o", "{out}/n.hdr"],
    ["normal", "--space", "object", "--mesh", "{mesh}", "-o", "{out}/n.hdr"],
    ["object-to-tangent", "{h}", "--mesh", "{mesh}", "-o", "{out}/n.hdr"],
])
def test_signed_maps_to_radiance_hdr_are_refused_before_any_work(tmp_path, run_cli, height,
                                                                  sphere_obj, args):
    args = [a.format(h=height, out=tmp_path, mesh=sphere_obj) for a in args]
    res = run_cli(*args)
    assert res.code == 2 and "no negative values" in res.err and ".exr" in res.err
    assert not (tmp_path / "n.hdr").exists()


@pytest.mark.parametrize("name, extra", [("n.jpg", []), ("n.webp", []),
                                         ("n.exr", ["--compression", "dwaa"])])
def test_lossy_data_maps_need_allow_lossy(tmp_path, run_cli, height, name, extra):
    res = run_cli("normal", height, "-o", tmp_path / name, *extra)
    assert res.code == 2 and "--allow-lossy" in res.err and ".png" in res.err
    assert not (tmp_path / name).exists()


def test_a_lossy_files_reported_error_is_the_decoded_files(tmp_path, run_cli, height):
    # the float EXR is the bake itself; the JPEG's report must match its decoded pixels
    assert run_cli("normal", height, "-o", tmp_path / "n.exr", "--scale", "20", "--depth",
                   "float").code == 0
    res = run_cli("normal", height, "-o", tmp_path / "n.jpg", "--scale", "20",
                  "--allow-lossy", "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    exact, _ = images.read_image(tmp_path / "n.exr")
    pixels, info = images.read_image(tmp_path / "n.jpg")
    decoded, _ = decode_normal_map(pixels, is_integer=info.is_integer)
    true = unit_angle_deg(exact.reshape(-1, 3), decoded.reshape(-1, 3))
    figures = json.loads((tmp_path / "r.json").read_text())["figures"]
    assert abs(figures["encoding_error_mean_deg"] - float(true.mean())) < 0.05
    assert abs(figures["encoding_error_max_deg"] - float(true.max())) < 0.05
    assert figures["encoding_error_max_deg"] > 1.0          # JPEG is not free, and says so


def test_lossless_reports_match_the_files_too(tmp_path, run_cli, height):
    res = run_cli("normal", height, "-o", tmp_path / "n.png", "--scale", "20", "--mips",
                  "--report", tmp_path / "r.json")
    assert res.code == 0
    exact = run_cli("normal", height, "-o", tmp_path / "n.exr", "--scale", "20", "--depth",
                    "float", "--mips")
    assert exact.code == 0
    figures = json.loads((tmp_path / "r.json").read_text())["figures"]
    worst_mip = 0.0
    for level in range(1, 8):
        png = tmp_path / f"n_mip{level}.png"
        px, _ = images.read_image(png)
        ex, _ = images.read_image(tmp_path / f"n_mip{level}.exr")
        dec, _ = decode_normal_map(px, is_integer=True)
        worst_mip = max(worst_mip, float(unit_angle_deg(ex.reshape(-1, 3),
                                                        dec.reshape(-1, 3)).max()))
    assert abs(figures["mips_encoding_error_max_deg"] - worst_mip) < 0.01


def test_a_coverage_mask_is_data_too(tmp_path, run_cli, sphere_obj):
    res = run_cli("normal", "--space", "object", "--mesh", sphere_obj, "-o", tmp_path / "o.png",
                  "--coverage", tmp_path / "c.jpg")
    assert res.code == 6 and "--allow-lossy" in res.err      # as its other --coverage checks
