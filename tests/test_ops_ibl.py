"""Image-based lighting against analytic answers (bakery.ops.ibl), and the CLI end to end."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from bakery.io import images
from bakery.ops import cube as cm
from bakery.ops import ibl


def _env(fn, n=16):
    d = ibl.texel_directions(n)
    return fn(d).reshape(6, n, n, -1).astype(np.float32)


def test_white_furnace_every_mip_the_irradiance_and_sh():
    faces = np.full((6, 16, 16, 3), 0.7, np.float32)
    levels, _ = ibl.specular_cube(faces, 16, samples=64)
    assert len(levels) == 5
    for level in levels:
        np.testing.assert_allclose(level, 0.7, rtol=1e-5)
    np.testing.assert_allclose(ibl.irradiance_cube(faces, 8), 0.7, rtol=1e-5)
    sh = ibl.sh9(faces)
    np.testing.assert_allclose(sh[0], 0.7 * 0.282095 * 4 * math.pi, rtol=1e-5)
    assert np.abs(sh[1:]).max() < 1e-6
    # irradiance of a constant c is pi c: E = sum E_lm Y_lm
    e = ibl.irradiance_sh(sh)
    np.testing.assert_allclose(e[0] * 0.282095, math.pi * 0.7, rtol=1e-5)


def test_the_mean_is_preserved_at_every_mip():
    faces = _env(lambda d: (1.2 + d[:, 1] + 0.5 * d[:, 0] * d[:, 2])[:, None] * [1, 1, 1], 32)
    levels, _ = ibl.specular_cube(faces, 16, samples=256)
    mean = cm.cube_mean(faces)
    for level in levels:
        assert np.abs(cm.cube_mean(level) / mean - 1).max() < 0.005


@pytest.mark.parametrize("roughness_map", ["gltf", "filament"])
def test_a_one_texel_sun_gives_the_analytic_ggx_lobe_without_fireflies(roughness_map):
    n = 32
    faces = np.full((6, n, n, 3), 0.01, np.float32)
    index = 4 * n * n + 10 * n + 12
    faces.reshape(-1, 3)[index] = 5000.0
    sun = ibl.texel_directions(n)[index]
    omega = ibl.texel_weights(n)[index]
    levels, info = ibl.specular_cube(faces, 16, roughness_map=roughness_map, samples=256)
    assert info["bright_texels"] == 1
    rough = ibl.mip_roughness(roughness_map, 5)
    assert info["roughness"] == rough
    for k in range(1, 5):
        alpha = rough[k] ** 2
        d = ibl.texel_directions(levels[k].shape[1])
        h = d + sun
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        nh = (h * d).sum(1)
        nl = np.clip(d @ sun, 0, None)
        lobe = alpha ** 2 / (math.pi * (nh * nh * (alpha ** 2 - 1) + 1) ** 2) * nl
        analytic = 0.01 + (5000.0 - 0.01) * omega * lobe / ibl.ggx_lobe_integral(alpha)
        got = levels[k][..., 0].reshape(-1)
        lit = analytic > 0.05
        np.testing.assert_allclose(got[lit], analytic[lit], rtol=0.05)
        assert got.max() <= 1.1 * analytic.max()            # no firefly above the peak


def test_roughness_maps():
    assert ibl.mip_roughness("gltf", 5) == [0, 0.25, 0.5, 0.75, 1.0]
    f = ibl.mip_roughness("filament", 5)
    np.testing.assert_allclose(f[2], 1 - math.sqrt(0.5))
    u = ibl.mip_roughness("unity", 8)
    # Unity: mip = 6 r (1.7 - 0.7 r)
    for m in range(1, 7):
        assert abs(6 * u[m] * (1.7 - 0.7 * u[m]) - m) < 1e-9
    assert u[7] == pytest.approx(1.0)
    ue = ibl.mip_roughness("unreal", 8)
    assert ue[6] == 1.0 and abs(ue[5] - 2 ** ((1 - 2) / 1.2)) < 1e-12


def test_sh_of_analytic_environments():
    n = 64
    z = ibl.sh9(_env(lambda d: d[:, 2:3], n))[:, 0]
    expected = np.zeros(9)
    expected[2] = 0.488603 * 4 * math.pi / 3
    np.testing.assert_allclose(z, expected, atol=2e-3)
    x2 = ibl.sh9(_env(lambda d: d[:, 0:1] ** 2, n))[:, 0]
    expected = np.zeros(9)
    expected[0] = 0.282095 * 4 * math.pi / 3
    expected[6] = 0.315392 * 4 * math.pi * (1 / 5 - 1 / 3)
    expected[8] = 0.546274 * 4 * math.pi * (2 / 15)
    np.testing.assert_allclose(x2, expected, atol=2e-3)


def test_irradiance_of_one_plus_z():
    faces = _env(lambda d: 1 + d[:, 2:3], 32)
    irr = ibl.irradiance_cube(faces, 8)
    d = ibl.texel_directions(8)
    np.testing.assert_allclose(irr.reshape(-1), 1 + 2 / 3 * d[:, 2], atol=5e-3)


def test_brdf_table_against_a_numerical_integral_and_its_bounds():
    lut = ibl.brdf_lut(16, 1024)
    assert (lut.sum(-1) <= 1 + 1e-6).all() and (lut >= 0).all()
    # spot value against a dense quadrature of the same integral (roughness 0.5, n.v 0.5)
    a, b = ibl.split_sum(np.array([0.5]), 0.5, ibl.hammersley(1 << 16))
    row = 16 - 1 - int(0.5 * 16)                 # v up: roughness 0.5 near row 7
    r = 1 - (row + 0.5) / 16
    a2, b2 = ibl.split_sum(np.array([(7 + 0.5) / 16]), r, ibl.hammersley(1 << 16))
    col = 7
    np.testing.assert_allclose(lut[row, col], [a2[0], b2[0]], atol=5e-3)
    assert 0.4 < a[0] + b[0] < 1.0
    ms = ibl.brdf_lut(16, 1024, multiple_scattering=True)
    f0 = 1.0
    single = ms[..., 0] + f0 * (ms[..., 1] - ms[..., 0])
    np.testing.assert_allclose(single * (1 + f0 * (1 / ms[..., 1] - 1)), 1.0, rtol=1e-5)


def _edge_steps(level):
    """The largest step across each of the 12 edges (every edge texel against the texel
    of the neighbouring face just beyond it) and the largest step inside the faces."""
    n = level.shape[1]
    t = (2 * (np.arange(n) + 0.5) / n - 1).astype(np.float32)
    beyond = np.float32(1 + 1 / n)
    steps = {}
    for f in range(6):
        for side, (sc, tc, rows, cols) in enumerate([
                (np.full(n, beyond), t, np.arange(n), np.full(n, n - 1)),
                (np.full(n, -beyond), t, np.arange(n), np.zeros(n, int)),
                (t, np.full(n, beyond), np.full(n, n - 1), np.arange(n)),
                (t, np.full(n, -beyond), np.zeros(n, int), np.arange(n))]):
            face, s2, t2 = cm.direction_to_face(cm.face_directions(f, n, sc, tc))
            x = np.clip(((s2 + 1) * 0.5 * n).astype(int), 0, n - 1)
            y = np.clip(((t2 + 1) * 0.5 * n).astype(int), 0, n - 1)
            key = tuple(sorted((f, int(face[0]))))
            step = np.abs(level[f, rows, cols] - level[face, y, x]).max()
            steps[key] = max(steps.get(key, 0.0), float(step))
    inner = max(np.abs(np.diff(level, axis=1)).max(), np.abs(np.diff(level, axis=2)).max())
    return steps, float(inner)


def test_no_seams_at_any_mip():
    faces = _env(lambda d: (1.5 + d[:, 0] + 0.7 * d[:, 1] * d[:, 2])[:, None] * [1, 1, 1], 32)
    levels, _ = ibl.specular_cube(faces, 32, samples=256)
    for level in levels[1:-1]:
        steps, inner = _edge_steps(level)
        assert len(steps) == 12
        assert max(steps.values()) <= 1.5 * inner + 1e-6, (level.shape, steps, inner)


def test_extreme_inputs():
    faces = np.zeros((6, 8, 8, 3), np.float32)
    black, _ = ibl.specular_cube(faces, 8, samples=32)
    assert all(np.all(lv == 0) for lv in black)
    faces.reshape(-1, 3)[5] = 1e30
    levels, info = ibl.specular_cube(faces, 1, samples=32)
    assert len(levels) == 1 and np.isfinite(levels[0]).all()
    levels, info = ibl.specular_cube(faces, 8, samples=32)
    assert all(np.isfinite(lv).all() for lv in levels) and info["bright_texels"] == 1


# ----------------------------------------------------------------------------- CLI


@pytest.fixture
def sky(tmp_path):
    x = np.linspace(0, 1, 128)
    u, v = np.meshgrid(x, x[:64])
    e = (np.exp(3 * (u + v))[..., None] * np.array([1.0, 0.6, 0.3])).astype(np.float32)
    e[20:22, 30:32] = 2000.0
    e[5, 5] = np.nan                     # counted and filled, as for cube maps
    import OpenImageIO as oiio  # bakery's writer refuses NaN; a user's file has one

    path = tmp_path / "sky.exr"
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(128, 64, 3, "float"))
    out.write_image(e)
    out.close()
    return path


def test_ibl_end_to_end_with_metadata_sh_and_irradiance(tmp_path, run_cli, sky):
    out = tmp_path / "spec.ktx2"
    res = run_cli("ibl", sky, "-o", out, "--size", "16", "--sh", tmp_path / "sh.json",
                  "--irradiance", tmp_path / "irr.exr", "--roughness-map", "filament",
                  "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    report = json.loads((tmp_path / "r.json").read_text())
    assert len(report["levels"]) == 5 and report["counts"]["nonfinite_texels_filled"] == 1
    assert all("rms_relative_error" in row for row in report["levels"])
    tex = images.read_texture(out)
    assert tex.faces == 6 and len(tex.levels) == 5
    assert tex.metadata["bakery.ibl.roughness_map"] == "filament"
    assert tex.metadata["bakery.ibl.roughness"].startswith("0,")
    assert len(json.loads(tex.metadata["bakery.ibl.sh_irradiance"])) == 9
    sh = json.loads((tmp_path / "sh.json").read_text())
    assert len(sh["irradiance"]) == 9 and len(sh["irradiance"][0]) == 3
    assert images.read_info(tmp_path / "irr.exr").width == 4 * 16
    # float files: the written error stays within 1 percent RMS at every mip
    res = run_cli("ibl", sky, "-o", tmp_path / "f.exr", "--size", "16", "--layout",
                  "exr-parts", "--depth", "float", "--report", tmp_path / "f.json")
    assert res.code == 0, res.err
    rows = json.loads((tmp_path / "f.json").read_text())["levels"]
    assert max(r["rms_relative_error"] for r in rows) < 0.01
    again = tmp_path / "again.ktx2"
    assert run_cli("ibl", sky, "-o", again, "--size", "16", "--roughness-map",
                   "filament").code == 0
    assert again.read_bytes() == out.read_bytes()          # deterministic


def test_brdf_end_to_end(tmp_path, run_cli):
    for name in ("lut.exr", "lut.png", "lut.ktx2"):
        res = run_cli("brdf", "-o", tmp_path / name, "--size", "32", "--samples", "256")
        assert res.code == 0, res.err
    px, info = images.read_image(tmp_path / "lut.exr")
    assert px.shape == (32, 32, 2) and info.depth == "half"
    assert run_cli("brdf", "-o", tmp_path / "lut.jpg").code == 2


def test_ibl_takes_cube_maps_in_any_layout(tmp_path, run_cli, sky):
    assert run_cli("cubemap", sky, "-o", tmp_path / "c.exr", "--size", "16", "--layout",
                   "hcross", "--depth", "float").code == 0
    assert run_cli("cubemap", sky, "-o", tmp_path / "c.ktx2", "--size", "16", "--format",
                   "rgba32f").code == 0
    outs = []
    for source in ("c.exr", "c.ktx2"):
        out = tmp_path / f"s_{source}.exr"
        res = run_cli("ibl", tmp_path / source, "-o", out, "--size", "8", "--layout",
                      "exr-parts", "--depth", "float", "--samples", "128")
        assert res.code == 0, res.err
        outs.append(np.stack([images.read_image(out, subimage=i)[0] for i in range(6)]))
    np.testing.assert_allclose(outs[0], outs[1], rtol=1e-5)    # the same cube either way


def _write_exr(path, pixels):
    import OpenImageIO as oiio  # bakery's writer refuses NaN and the like; users' files don't

    pixels = np.ascontiguousarray(pixels, np.float32)
    out = oiio.ImageOutput.create(str(path))
    out.open(str(path), oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2],
                                       "float"))
    out.write_image(pixels)
    out.close()
    return path


def test_the_summary_counts_each_stage_once_and_its_total_is_the_run(tmp_path, run_cli, sky):
    import re
    import time

    start = time.perf_counter()
    res = run_cli("ibl", sky, "-o", tmp_path / "s.exr", "--size", "8", "--layout",
                  "exr-parts", "--samples", "64", "--report", tmp_path / "r.json")
    elapsed = time.perf_counter() - start
    assert res.code == 0, res.err
    report = json.loads((tmp_path / "r.json").read_text())
    assert "filter" not in report["timings"]                 # the specular stage, once
    line = next(x for x in res.err.splitlines() if x.strip().startswith("time:"))
    total = float(re.search(r"time:\s+([0-9.]+)s", line).group(1))
    parts = [float(v) for v in re.findall(r" ([0-9.]+)s[,)]", line)]
    assert sum(parts) == pytest.approx(total, abs=0.005)     # the stages add up to the total
    assert total <= elapsed                                  # and the total is the run
    assert report["wall_seconds"] == pytest.approx(total, abs=0.0011)


def test_brdf_png_is_16_bit(tmp_path, run_cli):
    res = run_cli("brdf", "-o", tmp_path / "t.png", "--size", "16", "--samples", "64")
    assert res.code == 0, res.err
    assert images.read_info(tmp_path / "t.png").depth == "uint16"
    res = run_cli("brdf", "-o", tmp_path / "t8.png", "--size", "16", "--samples", "64",
                  "--depth", "8")
    assert res.code == 0 and images.read_info(tmp_path / "t8.png").depth == "uint8"


def test_unreal_mip_0_holds_and_names_the_roughness_of_its_formula(tmp_path, run_cli, sky):
    rough = ibl.mip_roughness("unreal", 5)
    assert rough[0] == pytest.approx(2 ** ((1 - 4) / 1.2))  # 0.17678: m = 0 by the formula
    assert ibl.mip_roughness("gltf", 5)[0] == 0.0
    out = tmp_path / "u.ktx2"
    assert run_cli("ibl", sky, "-o", out, "--size", "16", "--roughness-map", "unreal",
                   "--samples", "256").code == 0
    named = [float(r) for r in images.read_texture(out).metadata["bakery.ibl.roughness"]
             .split(",")]
    np.testing.assert_allclose(named, rough, rtol=1e-5)
    # mip 0 is the GGX lobe of that roughness, not the unfiltered cube
    faces = _env(lambda d: (1 + d[:, 0] + 3 * np.clip(d[:, 1], 0, None) ** 8)[:, None]
                 * [1, 1, 1], 64)
    levels, _ = ibl.specular_cube(faces, 16, roughness_map="unreal", samples=256)
    ref = ibl.reference(faces, ibl.texel_directions(16), rough[0])
    plain = ibl.resample_cube(faces, 16).reshape(-1, 3)
    got = levels[0].reshape(-1, 3)
    assert np.abs(got - ref).max() < 0.4 * np.abs(plain - ref).max()     # 0.036 against 0.12


def test_negative_light_is_clamped_to_zero_counted_and_warned(tmp_path, run_cli):
    src = _write_exr(tmp_path / "neg.exr", -np.ones((16, 32, 3), np.float32))
    res = run_cli("ibl", src, "-o", tmp_path / "n.exr", "--size", "4", "--layout",
                  "exr-parts", "--depth", "float", "--samples", "32", "--sh",
                  tmp_path / "sh.json", "--irradiance", tmp_path / "irr.exr",
                  "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["counts"]["negative_texels_clamped"] == 16 * 32
    assert any("negative" in w and "neg.exr" in w for w in report["warnings"])
    for i in range(6 * 3):
        assert images.read_image(tmp_path / "n.exr", subimage=i)[0].min() >= 0
    assert images.read_image(tmp_path / "irr.exr")[0].min() >= 0
    sh = json.loads((tmp_path / "sh.json").read_text())
    assert np.abs(sh["radiance"]).max() == 0.0
    # the rule is per channel: a texel with one negative channel keeps the others
    mixed = np.full((16, 32, 3), 0.5, np.float32)
    mixed[..., 2] = -0.25
    src = _write_exr(tmp_path / "mixed.exr", mixed)
    cube = tmp_path / "c.exr"
    assert run_cli("cubemap", src, "-o", cube, "--size", "8", "--layout", "hcross",
                   "--depth", "float").code == 0
    res = run_cli("ibl", cube, "-o", tmp_path / "m.exr", "--size", "4", "--layout",
                  "exr-parts", "--depth", "float", "--samples", "32", "--report",
                  tmp_path / "m.json")
    assert res.code == 0, res.err
    assert json.loads((tmp_path / "m.json").read_text())["counts"][
        "negative_texels_clamped"] == 6 * 8 * 8
    px = images.read_image(tmp_path / "m.exr", subimage=0)[0]
    np.testing.assert_allclose(px[..., :2], 0.5, rtol=1e-5)
    assert px[..., 2].max() == 0.0


@pytest.mark.parametrize("args, names", [
    (("--size", "16384"), "--size"),
    (("--size", "8", "--source-size", "16384"), "--source-size"),
    (("--size", "512", "--samples", "65536"), "--samples"),
])
def test_ibl_beyond_the_budgets_is_refused_before_the_work(tmp_path, run_cli, sky, args,
                                                          names):
    out = tmp_path / "big.exr"
    res = run_cli("ibl", sky, "-o", out, "--layout", "exr-parts", *args)
    assert res.code == 5, res.err
    assert names in res.err and "hint:" in res.err and "Traceback" not in res.err
    assert not list(tmp_path.glob("big*"))                   # nothing written


def test_ibl_work_budget_names_the_count_and_the_variable(tmp_path, run_cli, sky,
                                                         monkeypatch):
    monkeypatch.setenv("BAKERY_MAX_LOOKUPS", "1000")
    res = run_cli("ibl", sky, "-o", tmp_path / "s.exr", "--size", "8", "--layout",
                  "exr-parts", "--samples", "64")
    assert res.code == 5 and "BAKERY_MAX_LOOKUPS" in res.err and "1,000" in res.err
    monkeypatch.setenv("BAKERY_MAX_LOOKUPS", "lots")
    assert run_cli("brdf", "-o", tmp_path / "t.exr", "--size", "8").code == 2


def test_brdf_beyond_the_work_budget_is_refused_and_large_sample_counts_fit(tmp_path,
                                                                           run_cli):
    for args in (("--size", "4096"), ("--size", "4096", "--samples", str(1 << 20))):
        res = run_cli("brdf", "-o", tmp_path / "t.exr", *args)
        assert res.code == 5, res.err
        assert "--size" in res.err and "--samples" in res.err and "hint:" in res.err
    assert not (tmp_path / "t.exr").exists()
    # many samples on a small table: evaluated a block at a time (no MemoryError)
    lut = ibl.brdf_lut(2, 1 << 20)
    np.testing.assert_allclose(lut, ibl.brdf_lut(2, 1 << 20, block=1 << 16), atol=1e-6)
    assert ibl.brdf_lut(4, 4096, block=4096).shape == (4, 4, 2)


@pytest.mark.parametrize("corruption", ["swapped faces", "roughness one mip off"])
def test_the_default_check_flags_a_wrong_filter(tmp_path, run_cli, sky, monkeypatch,
                                                corruption):
    """The default --check, against the brute-force reference: a sound filter stays within
    its few percent, a wrong one (two faces swapped, or each mip filtered with the next
    mip's roughness) is far beyond them and warned of."""
    def rows_of(name):
        res = run_cli("ibl", sky, "-o", tmp_path / f"{name}.exr", "--size", "16", "--layout",
                      "exr-parts", "--depth", "float", "--samples", "256", "--report",
                      tmp_path / f"{name}.json")
        assert res.code == 0, res.err
        return json.loads((tmp_path / f"{name}.json").read_text())

    good = rows_of("good")
    assert not any("brute-force reference" in w for w in good["warnings"])
    real = ibl.specular_cube

    def wrong(faces, size, **kw):
        levels, info = real(faces, size, **kw)
        if corruption == "swapped faces":
            levels = [lv[[1, 0, 2, 3, 4, 5]] for lv in levels]
        else:
            shifted = info["roughness"][1:] + [1.0]
            kw["roughness_map"] = "gltf"
            monkeypatch.setattr(ibl, "mip_roughness", lambda _m, n: shifted[:n])
            levels = real(faces, size, **kw)[0]
        return levels, info

    monkeypatch.setattr(ibl, "specular_cube", wrong)
    bad = rows_of("bad")
    for row in good["levels"][1:4]:
        assert row["check_directions"] == 8 and row["rms_relative_error"] < 0.03
        assert row["rms_relative_error_se"] < row["rms_relative_error"] + 0.01
    worst_good = max(r["rms_relative_error"] + 3 * r["rms_relative_error_se"]
                     for r in good["levels"][1:])
    worst_bad = max(r["rms_relative_error"] for r in bad["levels"][1:])
    assert worst_bad > 5 * worst_good, (worst_good, worst_bad)
    assert any("brute-force reference" in w for w in bad["warnings"])


def test_the_reference_matches_the_per_pair_ggx_sum():
    """The brute-force reference (texel directions made in its kernel, nh^2 = (1 + n.l) / 2)
    against the same sum written out with numpy, at several roughnesses at once."""
    rng = np.random.default_rng(3)
    faces = rng.random((6, 8, 8, 3)).astype(np.float32) ** 3
    d = ibl.texel_directions(8)
    omega = ibl.texel_weights(8)
    n = rng.normal(size=(5, 3))
    rough = np.array([0.0, 0.1, 0.3, 0.6, 1.0])
    got = ibl.reference(faces, n, rough)
    n = n / np.linalg.norm(n, axis=1, keepdims=True)
    for t in range(1, 5):
        a2 = max(rough[t] ** 2, 1e-4) ** 2
        h = n[t] + d
        h /= np.linalg.norm(h, axis=1, keepdims=True)
        nl = np.clip(d @ n[t], 0, None)
        k = omega * a2 / (math.pi * ((h @ n[t]) ** 2 * (a2 - 1) + 1) ** 2) * nl
        want = (faces.reshape(-1, 3) * k[:, None]).sum(0) / k.sum()
        np.testing.assert_allclose(got[t], want, rtol=1e-10)
    np.testing.assert_allclose(got[0], cm.sample_cube(faces, n[:1].astype(np.float32))[0],
                               rtol=1e-6)


def test_the_same_bytes_at_any_thread_count(monkeypatch):
    from bakery.ops import parallel

    faces = _env(lambda d: (1 + d[:, 0] + 3 * np.clip(d[:, 1], 0, None) ** 8)[:, None]
                 * [1, 1, 1], 32)
    faces[2, 3, 4] = 4000.0                                # a sun, split off
    got = []
    for threads in (1, 2, 5):
        monkeypatch.setattr(parallel, "default_threads", lambda t=threads: t)
        levels, info = ibl.specular_cube(faces, 16, samples=64)
        ref = ibl.reference(faces, ibl.texel_directions(4), [0.0] + [0.5] * 95)
        got.append(b"".join(lv.tobytes() for lv in levels) + ref.tobytes()
                   + ibl.sh9(faces).tobytes())
        assert info["bright_texels"] == 1
    assert got[0] == got[1] == got[2]


def test_no_stage_of_an_ibl_bake_is_timed_inside_another(tmp_path, run_cli, sky,
                                                         monkeypatch):
    from contextlib import contextmanager

    from bakery.report import Report

    real, open_stages, nested = Report.timed, [], []

    @contextmanager
    def timed(self, stage):
        if open_stages:
            nested.append((open_stages[-1], stage))
        open_stages.append(stage)
        try:
            with real(self, stage):
                yield
        finally:
            open_stages.pop()

    monkeypatch.setattr(Report, "timed", timed)
    res = run_cli("ibl", sky, "-o", tmp_path / "s.ktx2", "--size", "8", "--samples", "64",
                  "--sh", tmp_path / "sh.json", "--irradiance", tmp_path / "i.exr",
                  "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    assert nested == []
    report = json.loads((tmp_path / "r.json").read_text())
    assert sum(report["timings"].values()) <= report["wall_seconds"]


def test_the_filter_check_and_sh_hold_no_float64_copy_of_the_source():
    """Peak memory (numpy's allocations, traced) above what the caller holds, against the
    float32 source's own bytes: the filter keeps one copy without the bright texels, padded,
    and the mips (about 2 x, and some MiB of coarse tables); the check and the harmonics walk
    the source in row bands (a float64 copy alone would be 2 x)."""
    import tracemalloc

    faces = _env(lambda d: (1 + d[:, 0] + 3 * np.clip(d[:, 1], 0, None) ** 8)[:, None]
                 * [1, 1, 1], 256)
    faces[2, 3, 4] = 4000.0
    ibl.specular_cube(faces[:, :8, :8], 4, samples=4)       # kernels loaded first
    ibl.reference(faces[:, :8, :8], ibl.texel_directions(1), 0.5)
    dirs = ibl.texel_directions(4)
    peaks = {}
    tracemalloc.start()
    try:
        for name, run in [("filter", lambda: ibl.specular_cube(faces, 32, samples=16)),
                          ("check", lambda: ibl.reference(faces, dirs, 0.5)),
                          ("sh", lambda: ibl.sh9(faces))]:
            tracemalloc.reset_peak()
            base = tracemalloc.get_traced_memory()[0]
            result = run()
            peaks[name] = tracemalloc.get_traced_memory()[1] - base
            del result
    finally:
        tracemalloc.stop()
    mib = 2 ** 20
    assert peaks["filter"] < 2.5 * faces.nbytes + 6 * mib, peaks          # 15.4 of 4.5 MiB
    assert max(peaks["check"], peaks["sh"]) < 0.5 * faces.nbytes + mib, peaks   # 1.9
