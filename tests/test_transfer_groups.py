"""Bake groups of bakery transfer (``match``): each low part takes rays only from its own high
parts. Two low planes stacked so that low B's rays meet high A first: with name matching each
part's height and normal maps are its own analytic case; without, B shows A's surface."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bakery.io import images
from bakery.ops.groups import match_parts, parse_match

pytest.importorskip("embreex")

SIZE = 32
#: low A at z = 0 (UVs u 0.02..0.48), low B at z = 0.1 (u 0.52..0.98); the high planes tilt
#: along x: high A z = 0.07 + 0.02 (x - 0.5), high B z = 0.15 - 0.02 (x - 0.5). From B, high
#: A lies 0.02..0.04 behind and high B 0.04..0.06 in front: without groups A steals B's rays.
REACH = "0.09"


def _plane(name, x0, x1, z0, slope, u0=None, u1=None) -> list:
    """OBJ lines of one part: the square [x0, x1]^2 at z = z0 + slope (x - 0.5), 4 x 4
    quads, UVs u0..u1 along x (none when u0 is None)."""
    lines = [f"o {name}"]
    n = 4
    for j in range(n + 1):
        for i in range(n + 1):
            x, y = x0 + (x1 - x0) * i / n, x0 + (x1 - x0) * j / n
            lines.append(f"v {x:.6f} {y:.6f} {z0 + slope * (x - 0.5):.6f}")
            if u0 is not None:
                lines.append(f"vt {u0 + (u1 - u0) * i / n:.6f} {j / n:.6f}")
    return lines, n


def _obj(parts) -> str:
    out, base = [], 0
    for name, args in parts:
        lines, n = _plane(name, *args)
        out += lines
        uv = args[4] is not None if len(args) > 4 else False
        for j in range(n):
            for i in range(n):
                a = base + j * (n + 1) + i + 1
                q = (a, a + 1, a + n + 2, a + n + 1)
                out.append("f " + " ".join(f"{k}/{k}" if uv else str(k) for k in q))
        base += (n + 1) ** 2
    return "\n".join(out) + "\n"


def _scene(tmp_path, low_names=("a_low", "b_low"), high_names=("a_high.001", "b_high_2"),
           extra_low=(), extra_high=()):
    low = [(low_names[0], (0.0, 1.0, 0.0, 0.0, 0.02, 0.48)),
           (low_names[1], (0.0, 1.0, 0.1, 0.0, 0.52, 0.98))] + list(extra_low)
    high = [(high_names[0], (-0.1, 1.1, 0.07, 0.02)),
            (high_names[1], (-0.1, 1.1, 0.15, -0.02))] + list(extra_high)
    (tmp_path / "low.obj").write_text(_obj(low))
    (tmp_path / "high.obj").write_text(_obj(high))


def _bake(run_cli, tmp_path, *args):
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "height.exr", "--map", "height", "--map",
                  f"normal={tmp_path / 'normal.exr'}", "--depth", "float", "--size", str(SIZE),
                  "--max-front", REACH, "--max-rear", REACH, "--padding", "0",
                  "--report", tmp_path / "report.json", "-q", *args)
    assert res.code == 0, res.err
    height = images.read_image(tmp_path / "height.exr")[0][..., 0]
    normal = images.read_image(tmp_path / "normal.exr")[0]
    return height, normal, json.loads((tmp_path / "report.json").read_text())


def _inner():
    """Texel masks of the inner texels of A's and B's charts, and each one's plane x."""
    u = (np.arange(SIZE) + 0.5) / SIZE
    us = np.broadcast_to(u[None, :], (SIZE, SIZE))
    rows = np.zeros((SIZE, SIZE), bool)
    rows[1:-1] = True
    a = rows & (us > 0.05) & (us < 0.45)
    b = rows & (us > 0.55) & (us < 0.95)
    return a, b, (us - 0.02) / 0.46, (us - 0.52) / 0.46


def _tilt(slope):
    n = np.array([-slope, 0.0, 1.0])
    return n / np.linalg.norm(n)


def test_name_matching_bakes_each_part_as_its_own_case_and_without_it_a_steals_b(
        tmp_path, run_cli):
    _scene(tmp_path)
    a, b, xa, xb = _inner()
    height, normal, report = _bake(run_cli, tmp_path, "--match", "suffix:_low,_high")
    assert np.abs(height[a] - (0.07 + 0.02 * (xa[a] - 0.5))).max() < 1e-4
    assert np.abs(height[b] - (0.05 - 0.02 * (xb[b] - 0.5))).max() < 1e-4
    assert np.abs(normal[a] - _tilt(0.02)).max() < 1e-4
    assert np.abs(normal[b] - _tilt(-0.02)).max() < 1e-4
    s = report["settings"]
    assert s["match"] == "suffix:_low,_high"
    groups = s["bake_groups"]
    assert groups[0].startswith("a_low <- a_high.001: ") and \
        groups[1].startswith("b_low <- b_high_2: ")
    texels = sum(int(g.split(": ")[1].split()[0]) for g in groups)
    assert texels == report["counts"]["covered_texels"]
    assert report["counts"]["unmatched_low_parts"] == 0

    # without groups: B's texels take high A, behind them (its tilt, a negative height)
    height, normal, report = _bake(run_cli, tmp_path)
    assert np.abs(height[a] - (0.07 + 0.02 * (xa[a] - 0.5))).max() < 1e-4
    assert np.abs(height[b] - (0.07 + 0.02 * (xb[b] - 0.5) - 0.1)).max() < 1e-4
    assert np.abs(normal[b] - _tilt(0.02)).max() < 1e-4
    assert "bake_groups" not in report["settings"]


def test_name_rule_and_supersampling_and_ray_fail_follow_the_groups(tmp_path, run_cli):
    _scene(tmp_path, low_names=("a", "b"), high_names=("A.002", "b_1"))
    a, b, xa, xb = _inner()
    height, _, report = _bake(run_cli, tmp_path, "--match", "name", "--samples", "4",
                              "--map", f"ray-fail={tmp_path / 'fail.png'}")
    assert np.abs(height[b] - (0.05 - 0.02 * (xb[b] - 0.5))).max() < 1e-4
    assert np.abs(height[a] - (0.07 + 0.02 * (xa[a] - 0.5))).max() < 1e-4
    assert report["counts"]["ray_fail_missed_texels"] == 0


def test_unmatched_parts_are_reported_and_their_texels_are_background(tmp_path, run_cli):
    _scene(tmp_path, low_names=("a_low", "b_other"),
           extra_high=[("d_high", (5.0, 6.0, 0.0, 0.0))])
    a, b, xa, _ = _inner()
    height, normal, report = _bake(run_cli, tmp_path, "--match", "suffix", "--map",
                                   f"ray-fail={tmp_path / 'fail.png'}")
    c = report["counts"]
    assert (c["bake_groups"], c["unmatched_low_parts"], c["unmatched_high_parts"]) == (1, 1, 2)
    fail = images.read_image(tmp_path / "fail.png")[0][..., 0]
    assert np.all(fail[b] == 1.0) and np.all(fail[a] == 0.0)   # background, hit
    assert np.all(height[b] == 0.0) and np.all(normal[b] == (0.0, 0.0, 1.0))
    assert np.abs(height[a] - (0.07 + 0.02 * (xa[a] - 0.5))).max() < 1e-4
    assert c["unmatched_low_texels"] >= b.sum()
    warnings = " ".join(report["warnings"])
    assert "b_other" in warnings and "b_high_2" in warnings and "d_high" in warnings


def test_a_glob_map_in_a_recipe(tmp_path, run_cli):
    _scene(tmp_path, low_names=("body_low", "wheel_low"),
           high_names=("body_high.001", "hub_high"))
    (tmp_path / "r.yaml").write_text(
        "version: 1\ninputs: {low: low.obj, high: high.obj}\nproducts:\n"
        "  h:\n    op: transfer\n    map: height\n    low: low\n    high: high\n"
        f"    size: {SIZE}\n    depth: float\n    padding: 0\n    max_front: {REACH}\n"
        f"    max_rear: {REACH}\n    output: out/h.exr\n"
        "    match: {body_low: \"body_high*\", wheel_low: [\"wheel_high*\", \"hub_high\"]}\n")
    res = run_cli("bake", tmp_path / "r.yaml", "-q")
    assert res.code == 0, res.err
    height = images.read_image(tmp_path / "out" / "h.exr")[0][..., 0]
    a, b, xa, xb = _inner()
    assert np.abs(height[b] - (0.05 - 0.02 * (xb[b] - 0.5))).max() < 1e-4
    assert np.abs(height[a] - (0.07 + 0.02 * (xa[a] - 0.5))).max() < 1e-4
    (tmp_path / "r.yaml").write_text((tmp_path / "r.yaml").read_text().replace(
        "[\"wheel_high*\", \"hub_high\"]", "[]"))
    res = run_cli("bake", tmp_path / "r.yaml", "-q")
    assert res.code == 3 and "match" in res.err, (res.code, res.err)


@pytest.mark.parametrize("value", ["suffix:_low", "suffix:_x,_X", "bogus", "suffix:,_high"])
def test_a_bad_match_is_a_usage_error_naming_the_option(tmp_path, run_cli, value):
    _scene(tmp_path)
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "n.png", "--match", value)
    assert res.code == 2 and "--match" in res.err, (res.code, res.err)
    assert not (tmp_path / "n.png").exists()


class _P:
    def __init__(self, name, mesh_name=""):
        self.name, self.mesh_name = name, mesh_name


def test_suffix_rule_takes_copy_numbers_and_ignores_case():
    lows = [_P("body_low"), _P("Wheel_LOW.001"), _P("body"), _P("door_low")]
    highs = [_P("body_high"), _P("body_high.001"), _P("body_high_2"), _P("wheel_high"),
             _P("body_highx"), _P("node", mesh_name="door_high.003"), _P("body_low")]
    got = match_parts(parse_match("suffix:_low,_high"), lows, highs)
    assert got == [[0, 1, 2], [3], [], [5]]
    assert parse_match("suffix") == ("suffix", "_low", "_high")
    assert parse_match("none") is None and parse_match(None) is None
    assert match_parts(parse_match("name"), [_P("Body.002")], [_P("body"), _P("bod")]) == [[0]]
    got = match_parts(parse_match({"wheel_*": ["wheel_high*", "hub"], "body_low": "body_h*"}),
                      lows, highs)
    assert got == [[0, 1, 2, 4], [], [], []]


def test_no_low_part_matching_is_refused_naming_the_parts(tmp_path, run_cli):
    _scene(tmp_path, high_names=("x_high", "y_high"))
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "n.png", "--size", "16", "--match", "suffix")
    assert res.code == 5 and "a_low" in res.err and "x_high" in res.err, res.err
    assert not (tmp_path / "n.png").exists()


def test_gltf_node_names_match(tmp_path, run_cli):
    trimesh = pytest.importorskip("trimesh")
    from bakery.io.meshes import load_mesh, subset

    _scene(tmp_path, high_names=("one", "two"))
    high = load_mesh(tmp_path / "high.obj")
    scene = trimesh.Scene()
    for i, node in enumerate(("a_high.001", "b_high")):
        part = subset(high, high.triangle_part == i)
        scene.add_geometry(trimesh.Trimesh(part.positions, part.faces, process=False),
                           node_name=node, geom_name=f"mesh{i}")
    scene.export(tmp_path / "high.glb")
    (tmp_path / "high.obj").unlink()
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.glb", "-o",
                  tmp_path / "h.exr", "--map", "height", "--depth", "float", "--size",
                  str(SIZE), "--max-front", REACH, "--max-rear", REACH, "--padding", "0",
                  "--match", "suffix", "-q")
    assert res.code == 0, res.err
    height = images.read_image(tmp_path / "h.exr")[0][..., 0]
    a, b, xa, xb = _inner()
    assert np.abs(height[b] - (0.05 - 0.02 * (xb[b] - 0.5))).max() < 1e-4
    assert np.abs(height[a] - (0.07 + 0.02 * (xa[a] - 0.5))).max() < 1e-4


def test_udim_tiles_report_the_high_parts_no_tile_takes_once(tmp_path, run_cli):
    """Low A on tile 1001 and low B on 1002, each with its high part, and a high part C no
    low part matches: C is counted and named once for the whole bake; A and B, each taken
    by one tile only, are not."""
    low = [("a_low", (0.0, 1.0, 0.0, 0.0, 0.02, 0.48)),
           ("b_low", (0.0, 1.0, 0.1, 0.0, 1.52, 1.98))]
    high = [("a_high", (-0.1, 1.1, 0.07, 0.02)), ("b_high", (-0.1, 1.1, 0.15, -0.02)),
            ("c_high", (-0.1, 1.1, 5.0, 0.0))]
    (tmp_path / "low.obj").write_text(_obj(low))
    (tmp_path / "high.obj").write_text(_obj(high))
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "h.<UDIM>.exr", "--map", "height", "--size", str(SIZE),
                  "--max-front", REACH, "--max-rear", REACH, "--match", "suffix",
                  "--udim-tiles", "1001,1002", "--report", tmp_path / "r.json", "-q")
    assert res.code == 0, res.err
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["counts"]["unmatched_high_parts"] == 1
    lonely = [w for w in report["warnings"] if "no low part takes rays" in w]
    assert len(lonely) == 1 and "c_high" in lonely[0] and "a_high" not in lonely[0]
    groups = report["settings"]["tile_1002"]["bake_groups"]
    assert len(groups) == 1 and groups[0].startswith("b_low <- b_high: ")
