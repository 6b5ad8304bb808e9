"""The id, vertex-color and cavity maps of bakery transfer, each against an analytic case:
a plane under two named high parts (id), a plane of known vertex colours (vertex-color)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from bakery.io import images
from bakery.ops.transfer import id_colour

pytest.importorskip("embreex")

SIZE = 16


def _quad_obj(parts, uvs: bool) -> str:
    """OBJ text of axis-aligned squares ``(name, x0, x1, z)`` over y in [0, 1], each one
    quad (UVs u = x, v = y when ``uvs``)."""
    out, base = [], 0
    for name, x0, x1, z in parts:
        out.append(f"o {name}")
        for x, y in ((x0, 0.0), (x1, 0.0), (x1, 1.0), (x0, 1.0)):
            out.append(f"v {x} {y} {z}")
            if uvs:
                out.append(f"vt {x} {y}")
        k = [base + i + 1 for i in range(4)]
        out.append("f " + " ".join(f"{i}/{i}" if uvs else str(i) for i in k))
        base += 4
    return "\n".join(out) + "\n"


def _bake(run_cli, tmp_path, high_name: str, *args):
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / high_name, "--size", str(SIZE),
                  "--padding", "0", "--max-front", "0.1", "--max-rear", "0.1",
                  "--report", tmp_path / "report.json", "-q", *args)
    report = json.loads((tmp_path / "report.json").read_text()) if res.code == 0 else None
    return res, report


def test_id_colours_come_from_the_part_names_hash():
    # hue = first two bytes of sha256(name) / 65536, HSV (hue, 1, 1) in 8-bit sRGB codes
    for name in ("left", "right", "body_high.001", ""):
        hue = int.from_bytes(hashlib.sha256(name.encode()).digest()[:2], "big") / 65536
        c = id_colour(name)
        assert max(c) == 255 and min(c) == 0
        h6 = hue * 6
        sector = int(h6)
        f = h6 - sector
        expect = [(1, f, 0), (1 - f, 1, 0), (0, 1, f), (0, 1 - f, 1), (f, 0, 1),
                  (1, 0, 1 - f)][sector]
        assert c == tuple(round(255 * e) for e in expect)
    assert id_colour("left") != id_colour("right")


def test_id_map_colours_each_high_part_by_its_name_misses_black(tmp_path, run_cli):
    (tmp_path / "low.obj").write_text(_quad_obj([("low", 0.0, 1.0, 0.0)], uvs=True))
    # two named high parts, left of x = 0.5 and right of it; the low plane's last quarter
    # (x > 0.75) lies under nothing: its rays miss
    (tmp_path / "high.obj").write_text(_quad_obj([("left", -0.1, 0.5, 0.05),
                                                  ("right", 0.5, 0.75, 0.05)], uvs=False))
    out = tmp_path / "id.png"
    res, report = _bake(run_cli, tmp_path, "high.obj", "--map", "id", "-o", out)
    assert res.code == 0, res.err
    img, info = images.read_image(out)
    assert info.colorspace.lower().startswith("srgb")
    codes = np.round(img * 255).astype(int)
    x = (np.arange(SIZE) + 0.5) / SIZE
    left, right, none = x < 0.5, (x > 0.5) & (x < 0.75), x > 0.75
    assert (codes[:, left] == id_colour("left")).all()
    assert (codes[:, right] == id_colour("right")).all()
    assert (codes[:, none] == 0).all()
    assert report["settings"]["id_by"] == "part"
    assert report["settings"]["id_colours"] == {
        n: "#{:02x}{:02x}{:02x}".format(*id_colour(n)) for n in ("left", "right")}
    first = out.read_bytes()
    # the same names in another file (parts in the other order): the same colours, and a
    # rerun gives the same bytes
    (tmp_path / "high2.obj").write_text(_quad_obj([("right", 0.5, 0.75, 0.05),
                                                   ("left", -0.1, 0.5, 0.05)], uvs=False))
    res, _ = _bake(run_cli, tmp_path, "high2.obj", "--map", "id", "-o", tmp_path / "id2.png")
    assert res.code == 0, res.err
    assert (tmp_path / "id2.png").read_bytes() == first
    res, _ = _bake(run_cli, tmp_path, "high.obj", "--map", "id", "-o", out)
    assert out.read_bytes() == first
    # a float file holds the linear colour
    res, _ = _bake(run_cli, tmp_path, "high.obj", "--map", "id", "-o", tmp_path / "id.exr",
                   "--depth", "float")
    lin = images.read_image(tmp_path / "id.exr")[0]
    from bakery.ops.color import srgb_to_linear

    np.testing.assert_allclose(lin[0, 0], srgb_to_linear(np.array(id_colour("left")) / 255.0),
                               atol=1e-6)


def test_id_map_by_material_colours_each_usemtl_name(tmp_path, run_cli):
    (tmp_path / "low.obj").write_text(_quad_obj([("low", 0.0, 1.0, 0.0)], uvs=True))
    # one high part: a quad of material "paint" left of x = 0.5, a pentagon (fanned into
    # three triangles) of "rubber" right of it
    (tmp_path / "high.obj").write_text(
        "v -0.1 -0.1 0.05\nv 0.5 -0.1 0.05\nv 0.5 1.1 0.05\nv -0.1 1.1 0.05\n"
        "v 1.1 -0.1 0.05\nv 1.1 1.1 0.05\nv 0.8 1.1 0.05\n"
        "o body\nusemtl paint\nf 1 2 3 4\nusemtl rubber\nf 2 5 6 7 3\n")
    out = tmp_path / "id.png"
    res, report = _bake(run_cli, tmp_path, "high.obj", "--map", "id", "--id-by", "material",
                        "-o", out)
    assert res.code == 0, res.err
    codes = np.round(images.read_image(out)[0] * 255).astype(int)
    x = (np.arange(SIZE) + 0.5) / SIZE
    assert (codes[:, x < 0.5] == id_colour("paint")).all()
    assert (codes[:, x > 0.5] == id_colour("rubber")).all()
    assert report["settings"]["id_by"] == "material"
    assert report["settings"]["id_colours"] == {
        n: "#{:02x}{:02x}{:02x}".format(*id_colour(n)) for n in ("paint", "rubber")}
    # by part (the default) the same mesh is one colour, its part's
    res, report = _bake(run_cli, tmp_path, "high.obj", "--map", "id", "-o", out)
    assert res.code == 0, res.err
    codes = np.round(images.read_image(out)[0] * 255).astype(int)
    assert (codes == id_colour("body")).all() and report["settings"]["id_by"] == "part"
    # a high mesh without materials is refused, naming it
    (tmp_path / "plain.obj").write_text(_quad_obj([("plain", -0.1, 1.1, 0.05)], uvs=False))
    res, _ = _bake(run_cli, tmp_path, "plain.obj", "--map", "id", "--id-by", "material",
                   "-o", tmp_path / "refused.png")
    assert res.code == 4
    assert "plain.obj" in res.err and "no materials" in res.err and "--id-by part" in res.err
    assert not (tmp_path / "refused.png").exists()
    # triangles before any usemtl are coloured as "(no material)", and counted
    text = (tmp_path / "high.obj").read_text().replace("usemtl paint\n", "")
    (tmp_path / "some.obj").write_text(text)
    res, report = _bake(run_cli, tmp_path, "some.obj", "--map", "id", "--id-by", "material",
                        "-o", out)
    assert res.code == 0, res.err
    codes = np.round(images.read_image(out)[0] * 255).astype(int)
    assert (codes[:, x < 0.5] == id_colour("(no material)")).all()
    assert (codes[:, x > 0.5] == id_colour("rubber")).all()
    assert report["counts"]["id_triangles_without_material"] == 2
    assert sorted(report["settings"]["id_colours"]) == ["(no material)", "rubber"]


def _colour_plane(path, x0: float, x1: float, left, right) -> None:
    """A PLY square [x0, x1] x [-0.5, 1.5] at z = 0.05, 8-bit vertex colours ``left`` at
    x0 and ``right`` at x1."""
    import trimesh

    v = np.array([[x0, -0.5, 0.05], [x1, -0.5, 0.05], [x1, 1.5, 0.05], [x0, 1.5, 0.05]])
    c = np.array([left, right, right, left], np.uint8)
    c = np.concatenate([c, np.full((4, 1), 255, np.uint8)], 1)
    trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], vertex_colors=c, process=False).export(path)


def _colour_plane_obj(path, x0: float, x1: float, left, right) -> None:
    """As :func:`_colour_plane`, written as OBJ ``v x y z r g b`` lines (sRGB, 0..1)."""
    rows = [(x0, -0.5, left), (x1, -0.5, right), (x1, 1.5, right), (x0, 1.5, left)]
    lines = [f"v {x!r} {y} 0.05 " + " ".join(repr(c / 255.0) for c in col)
             for x, y, col in rows]
    path.write_text("\n".join(lines + ["f 1 2 3", "f 1 3 4"]) + "\n")


@pytest.mark.parametrize("fmt", ["ply", "obj"])
def test_vertex_colours_are_interpolated_in_linear_light_and_stored_srgb(tmp_path, run_cli,
                                                                          fmt):
    from bakery.ops.color import linear_to_srgb

    (tmp_path / "low.obj").write_text(_quad_obj([("low", 0.0, 1.0, 0.0)], uvs=True))
    # red: black at xc - 1, white at xc + 1 (PLY 8-bit colours are sRGB; linear 0 and 1),
    # so linear red = (x - xc + 1) / 2, 0.5 at the texel column of centre xc = 7.5 / 16;
    # green: the reverse; blue: sRGB code 188 at both ends
    xc = 7.5 / SIZE
    (_colour_plane if fmt == "ply" else _colour_plane_obj)(
        tmp_path / f"high.{fmt}", xc - 1, xc + 1, (0, 255, 188), (255, 0, 188))
    out = tmp_path / "vc.png"
    res, report = _bake(run_cli, tmp_path, f"high.{fmt}", "--map", "vertex-color", "-o", out)
    assert res.code == 0, res.err
    img, info = images.read_image(out)
    assert info.colorspace.lower().startswith("srgb")
    codes = np.round(img * 255).astype(int)
    x = (np.arange(SIZE) + 0.5) / SIZE
    red = (x - xc + 1) / 2
    expect_r = np.round(255 * linear_to_srgb(red.astype(np.float32))).astype(int)
    expect_g = np.round(255 * linear_to_srgb((1 - red).astype(np.float32))).astype(int)
    assert (codes[..., 0] == 188).sum() == SIZE and (codes[:, 7, 0] == 188).all()
    assert np.abs(codes[..., 0] - expect_r[None]).max() <= 1
    assert np.abs(codes[..., 1] - expect_g[None]).max() <= 1
    assert (codes[..., 2] == 188).all()
    assert report["settings"]["vertex_colours"].startswith(
        "PLY 8-bit, sRGB" if fmt == "ply" else "OBJ v x y z r g b, sRGB")
    first = out.read_bytes()
    res, _ = _bake(run_cli, tmp_path, f"high.{fmt}", "--map", "vertex-color", "-o", out)
    assert out.read_bytes() == first


def test_a_high_mesh_without_vertex_colours_is_refused_naming_it(tmp_path, run_cli):
    (tmp_path / "low.obj").write_text(_quad_obj([("low", 0.0, 1.0, 0.0)], uvs=True))
    (tmp_path / "high.obj").write_text(_quad_obj([("h", -0.1, 1.1, 0.05)], uvs=False))
    res, _ = _bake(run_cli, tmp_path, "high.obj", "--map", "vertex-color", "-o",
                   tmp_path / "vc.png")
    assert res.code == 4
    assert "high.obj" in res.err and "vertex-color" in res.err
    assert not (tmp_path / "vc.png").exists()


def _gltf_colour_plane(path, colour) -> None:
    """A glTF square [-0.1, 1.1]^2 at z = 0.05, every vertex's COLOR_0 (float VEC4, linear)
    ``colour``, its buffer a data: URI."""
    import base64

    pos = np.array([[-0.1, -0.1, 0.05], [1.1, -0.1, 0.05], [1.1, 1.1, 0.05],
                    [-0.1, 1.1, 0.05]], np.float32)
    col = np.tile(np.array([*colour, 1.0], np.float32), (4, 1))
    idx = np.array([0, 1, 2, 0, 2, 3], np.uint32)
    blob = pos.tobytes() + col.tobytes() + idx.tobytes()
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0, "name": "painted"}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 1},
                                       "indices": 2}]}],
           "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;"
                        "base64," + base64.b64encode(blob).decode()}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                           {"buffer": 0, "byteOffset": 48, "byteLength": 64},
                           {"buffer": 0, "byteOffset": 112, "byteLength": 24}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
                          "min": [-0.1, -0.1, 0.05], "max": [1.1, 1.1, 0.05]},
                         {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC4"},
                         {"bufferView": 2, "componentType": 5125, "count": 6,
                          "type": "SCALAR"}]}
    path.write_text(json.dumps(doc))


def test_gltf_color_0_is_linear_so_a_linear_half_stores_188(tmp_path, run_cli):
    (tmp_path / "low.obj").write_text(_quad_obj([("low", 0.0, 1.0, 0.0)], uvs=True))
    _gltf_colour_plane(tmp_path / "high.gltf", (0.5, 0.0, 1.0))
    out = tmp_path / "vc.png"
    res, report = _bake(run_cli, tmp_path, "high.gltf", "--map", "vertex-color", "-o", out)
    assert res.code == 0, res.err
    codes = np.round(images.read_image(out)[0] * 255).astype(int)
    assert (codes == (188, 0, 255)).all()
    assert report["settings"]["vertex_colours"].startswith("glTF COLOR_0, linear")


@pytest.mark.parametrize("inside_out", [False, True])
def test_cavity_of_a_sphere_is_half_plus_half_scale_over_r(tmp_path, run_cli, inside_out):
    # a sphere of radius 2: mean curvature 1/2 (convex), -1/2 seen from inside (its faces
    # and normals turned over: a concave bowl); scale 1 gives 0.5 +- 0.25
    from support import uv_sphere
    from test_transfer import icosphere, run_transfer

    low, high = uv_sphere(24, 12, 2.0), icosphere(4, 2.0)
    if inside_out:
        for m in (low, high):
            m.faces = m.faces[:, ::-1].copy()
            if m.normals is not None:
                m.normals = -m.normals
    res, rep = run_transfer(run_cli, tmp_path, low, high, "-o", tmp_path / "c.png",
                            "--map", "cavity", "--size", str(2 * SIZE), "--cavity-scale", "1",
                            "--padding", "0")
    assert res.code == 0, res.err
    c = images.read_image(tmp_path / "c.png")[0][..., 0]
    cov = c != 0
    assert cov.mean() > 0.7
    expect = 0.25 if inside_out else 0.75
    assert np.abs(c[cov] - expect).max() < 0.02
    assert rep["settings"]["cavity_scale"] == 1.0
    assert rep["counts"]["missed_texels"] == 0
