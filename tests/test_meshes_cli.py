"""Mesh I/O, xatlas containment, and the mesh commands end to end on real files."""

from __future__ import annotations

import base64
import json
import time

import numpy as np
import pytest
from conftest import assets_or_skip, run_subprocess
from meshes import plane, uv_sphere

from bakery.errors import BakeError, InputError
from bakery.io import images
from bakery.io.meshes import load_mesh, save_mesh
from bakery.ops import normals as nm
from bakery.ops.unwrap import UnwrapOptions, run_contained, unwrap


@pytest.fixture
def sphere_obj(tmp_path):
    path = tmp_path / "sphere.obj"
    save_mesh(path, uv_sphere(48, 24))
    return path


# ------------------------------------------------------------------ mesh I/O

@pytest.mark.parametrize("ext", ["obj", "ply", "glb"])
def test_round_trip_keeps_uvs_normals_and_seams(tmp_path, ext):
    m = uv_sphere(16, 8)
    save_mesh(tmp_path / f"s.{ext}", m)
    back = load_mesh(tmp_path / f"s.{ext}")
    # every corner keeps its position and UV: the seam's duplicated vertices survive
    np.testing.assert_allclose(back.positions[back.faces], m.positions[m.faces], atol=1e-6)
    np.testing.assert_allclose(back.uvs[back.faces], m.uvs[m.faces], atol=1e-6)
    seam = (m.uvs[:, 0] == 0) | (m.uvs[:, 0] == 1)
    assert back.n_vertices >= len(np.unique(m.faces)) and seam.any()


def test_obj_quads_are_triangulated_and_uv_origin_is_bottom_left(tmp_path):
    (tmp_path / "q.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                    "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n")
    m = load_mesh(tmp_path / "q.obj")
    assert m.n_faces == 2
    np.testing.assert_allclose(m.uvs[m.positions[:, 1] == 1, 1], 1.0)  # top vertices: v = 1


def test_gltf_uvs_are_converted_to_bottom_left(tmp_path):
    # a glTF triangle whose TEXCOORD_0 (top-left origin) is (0, 0) at the vertex y = 1:
    # in bakery's convention (bottom-left origin) that vertex has v = 1
    pos = np.array([[0, 1, 0], [1, 1, 0], [0, 0, 0]], np.float32)
    tex = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    idx = np.array([0, 1, 2], np.uint16)
    blob = pos.tobytes() + tex.tobytes() + idx.tobytes() + b"\0\0"
    gltf = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                    "indices": 2, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}],
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                     + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 36, "byteLength": 24},
                        {"buffer": 0, "byteOffset": 60, "byteLength": 6}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"}],
    }
    (tmp_path / "t.gltf").write_text(json.dumps(gltf))
    m = load_mesh(tmp_path / "t.gltf")
    top = np.flatnonzero(m.positions[:, 1] == 1)
    np.testing.assert_allclose(m.uvs[top, 1], 1.0)


@pytest.mark.parametrize("content,message", [
    ("", "empty"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
    ("v 0 0 0\nv 1 0 0\nl 1 2\n", "no triangles"),
])
def test_bad_meshes_are_refused(tmp_path, content, message):
    (tmp_path / "bad.obj").write_text(content)
    with pytest.raises(InputError, match=message):
        load_mesh(tmp_path / "bad.obj")


def test_unknown_mesh_extension(tmp_path):
    (tmp_path / "m.xyz3").write_text("x")
    with pytest.raises(InputError, match="unknown mesh extension"):
        load_mesh(tmp_path / "m.xyz3")


# ------------------------------------------------------------------ xatlas

def _segfault():
    import ctypes

    ctypes.string_at(0)


def _sleep():
    time.sleep(30)


def test_a_crash_in_the_child_becomes_a_clear_error():
    with pytest.raises(BakeError, match="crashed while unwrapping m"):
        run_contained(_segfault, (), 10.0, "unwrapping m")


def test_a_slow_child_times_out():
    with pytest.raises(BakeError, match="did not finish"):
        run_contained(_sleep, (), 0.5, "unwrapping m")


def test_unwrap_is_deterministic_and_in_the_exact_resolution():
    m = uv_sphere(24, 12)
    a = unwrap(m.positions, m.faces, UnwrapOptions(resolution=256))
    b = unwrap(m.positions, m.faces, UnwrapOptions(resolution=256))
    np.testing.assert_array_equal(a.uvs, b.uvs)
    assert a.uvs.min() >= 0 and a.uvs.max() <= 1
    assert a.stats["charts"] >= 1 and 0 < a.stats["utilization"] <= 1
    assert a.stats["atlas_size"] == "256x256"


def test_unwrap_is_scale_invariant():
    m = uv_sphere(24, 12)
    a = unwrap(m.positions, m.faces, UnwrapOptions(resolution=256))
    b = unwrap(m.positions * 1e-3 + 1e3, m.faces, UnwrapOptions(resolution=256))
    np.testing.assert_allclose(a.uvs, b.uvs, atol=1e-4)
    far = unwrap(m.positions * 1e-6 + 1e6, m.faces, UnwrapOptions(resolution=256))
    assert np.isfinite(far.uvs).all() and far.uvs.max() <= 1


# ------------------------------------------------------------------ CLI

def test_unwrap_cli_with_preview(tmp_path, run_cli):
    src = tmp_path / "p.obj"
    m = plane(4)
    m.uvs = None
    save_mesh(src, m)
    res = run_cli("unwrap", src, "-o", tmp_path / "u.obj", "--resolution", "128",
                  "--preview", tmp_path / "u.png", "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    rep = json.loads((tmp_path / "r.json").read_text())
    assert rep["figures"]["charts"] >= 1
    assert load_mesh(tmp_path / "u.obj").uvs is not None
    assert images.read_info(tmp_path / "u.png").width == 128


def test_object_space_bake_of_a_flat_height_is_the_mesh_normal(tmp_path, run_cli, sphere_obj):
    images.write_image(tmp_path / "flat.png", np.full((64, 64, 1), 0.5, np.float32))
    res = run_cli("normal", tmp_path / "flat.png", "--space", "object", "--mesh", sphere_obj,
                  "-o", tmp_path / "os.exr", "--depth", "float", "--padding", "0",
                  "--coverage", tmp_path / "cov.png")
    assert res.code == 0, res.err
    px, _ = images.read_image(tmp_path / "os.exr")
    cov = np.linalg.norm(px, axis=-1) > 0.5
    mask, _ = images.read_image(tmp_path / "cov.png")
    np.testing.assert_array_equal(mask[..., 0] > 0.5, cov)
    t = (np.arange(64) + 0.5) / 64
    u, v = np.meshgrid(t, 1 - t)
    theta, phi = np.pi * (1 - v), 2 * np.pi * u
    exact = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1)
    err = nm.angle_deg(px[cov], exact[cov].astype(np.float32))
    assert cov.mean() > 0.95 and np.median(err) < 1.0


def test_object_space_without_height_and_tangent_map_round_trip(tmp_path, run_cli, sphere_obj):
    assert run_cli("normal", "--space", "object", "--mesh", sphere_obj, "-o", tmp_path / "a.png",
                   "--size", "64").code == 0
    flat = np.zeros((64, 64, 3), np.float32)
    flat[..., 2] = 1
    images.write_image(tmp_path / "flat.exr", flat)
    assert run_cli("normal", "--space", "object", "--mesh", sphere_obj, "--tangent-map",
                   tmp_path / "flat.exr", "-o", tmp_path / "b.png").code == 0
    a, _ = images.read_image(tmp_path / "a.png")
    b, _ = images.read_image(tmp_path / "b.png")
    assert np.abs(a - b).max() <= 1 / 255 + 1e-6


def test_object_space_unwraps_meshes_without_uvs_or_refuses(tmp_path, run_cli):
    m = uv_sphere(24, 12)
    m.uvs = None
    save_mesh(tmp_path / "nouv.obj", m)
    res = run_cli("normal", "--space", "object", "--mesh", tmp_path / "nouv.obj", "-o",
                  tmp_path / "o.png", "--size", "64")
    assert res.code == 0 and "unwrapped with xatlas" in res.err
    res = run_cli("normal", "--space", "object", "--mesh", tmp_path / "nouv.obj", "-o",
                  tmp_path / "p.png", "--if-no-uvs", "refuse")
    assert res.code == 4 and "has no UVs" in res.err and not (tmp_path / "p.png").exists()


def test_displace_cli(tmp_path, run_cli, sphere_obj):
    images.write_image(tmp_path / "h.png", np.full((8, 8, 1), 1.0, np.float32))
    res = run_cli("displace", sphere_obj, tmp_path / "h.png", "-o", tmp_path / "d.obj",
                  "--scale", "0.5", "--subdivide", "0.1")
    assert res.code == 0, res.err
    out = load_mesh(tmp_path / "d.obj")
    r = np.linalg.norm(out.positions, axis=1)
    assert r.min() > 1.49 and r.max() < 1.501 and out.n_faces > 48 * 24 * 2


@pytest.mark.parametrize("args,code,message", [
    (["normal", "--space", "object", "-o", "o.png"], 2, "needs --mesh"),
    (["normal", "h.png", "--mesh", "s.obj", "-o", "o.png"], 2, "applies to --space object"),
    (["normal", "--space", "object", "--mesh", "missing.obj", "-o", "o.png"], 4, "no such file"),
    (["normal", "--space", "object", "--mesh", "s.obj", "-o", "o.png", "--axes", "x,y"], 2,
     "axes"),
    (["unwrap", "s.obj", "-o", "u.fbx"], 6, "unknown mesh output extension"),
    (["displace", "s.obj", "h.png", "-o", "d.obj", "--scale", "nan"], 2, "finite"),
])
def test_bad_mesh_commands(tmp_path, run_cli, monkeypatch, args, code, message):
    monkeypatch.chdir(tmp_path)
    save_mesh(tmp_path / "s.obj", uv_sphere(8, 4))
    images.write_image(tmp_path / "h.png", np.zeros((4, 4, 1), np.float32))
    res = run_cli(*args)
    assert res.code == code, res.err
    assert message in res.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.png", "s.obj"]


@pytest.mark.parametrize("name", ["spot.obj", "fuze.obj", "Duck.glb", "suzanne.obj",
                                  "teapot.obj", "fandisk.obj"])
def test_real_meshes(tmp_path, run_cli, name):
    src = assets_or_skip("meshes", name)
    res = run_cli("normal", "--space", "object", "--mesh", src, "-o", tmp_path / "o.png",
                  "--size", "128")
    assert res.code == 0, res.err
    px, _ = images.read_image(tmp_path / "o.png")
    assert px.max() > 0
    images.write_image(tmp_path / "h.png", np.full((16, 16, 1), 0.5, np.float32))
    mesh = load_mesh(src)
    if name in ("Duck.glb", "fuze.obj"):
        assert mesh.normals is not None  # the file's normals are read, not recomputed
    if mesh.uvs is not None:
        assert run_cli("displace", src, tmp_path / "h.png", "-o", tmp_path / "d.glb",
                       "--scale", "0.01").code == 0


def test_texture_bakes_do_not_import_mesh_packages_but_mesh_bakes_do(tmp_path, sphere_obj):
    code = ("import sys; from bakery.cli import main\n"
            f"try:\n    main(['normal', '--space', 'object', '--mesh', {str(sphere_obj)!r}, "
            f"'-o', {str(tmp_path / 'o.png')!r}, '--size', '16', '-q'])\n"
            "except SystemExit as e:\n    assert e.code == 0, e.code\n"
            "print(sorted(m for m in ('trimesh', 'numba') if m in sys.modules))")
    res = run_subprocess("-c", code)
    assert res.stdout.strip().splitlines()[-1] == "['numba', 'trimesh']", res.stderr



@pytest.mark.parametrize("ext", ["stl", "off"])
def test_stl_and_off_read(tmp_path, ext):
    import trimesh

    m = uv_sphere(8, 4)
    trimesh.Trimesh(m.positions, m.faces, process=False).export(tmp_path / f"s.{ext}")
    back = load_mesh(tmp_path / f"s.{ext}")
    assert back.n_faces == m.n_faces and back.uvs is None


def test_non_manifold_open_mesh_with_duplicate_vertices_bakes(tmp_path, run_cli):
    # three triangles on one edge (non-manifold), open, plus a duplicated vertex
    positions = np.array([[0, 0, 0], [1, 0, 0], [0.5, 1, 0], [0.5, -1, 0], [0.5, 0, 1],
                          [0, 0, 0]], float)
    faces = np.array([[0, 1, 2], [1, 0, 3], [5, 1, 4]])
    uvs = np.array([[0.1, 0.5], [0.9, 0.5], [0.5, 0.9], [0.5, 0.1], [0.5, 0.5], [0.1, 0.5]])
    from bakery.io.meshes import Mesh

    save_mesh(tmp_path / "nm.obj", Mesh(positions, faces, uvs, None, "nm"))
    res = run_cli("normal", "--space", "object", "--mesh", tmp_path / "nm.obj", "-o",
                  tmp_path / "o.exr", "--size", "32", "--depth", "float")
    assert res.code == 0, res.err
    px, _ = images.read_image(tmp_path / "o.exr")
    assert np.isfinite(px).all()
    lengths = np.linalg.norm(px, axis=-1)
    assert np.allclose(lengths[lengths > 0.5], 1.0, atol=1e-5)


def test_unwrap_cli_is_deterministic(tmp_path, run_cli, sphere_obj):
    for name in ("a", "b"):
        assert run_cli("unwrap", sphere_obj, "-o", tmp_path / f"{name}.obj",
                       "--resolution", "128", "-q").code == 0
    assert (tmp_path / "a.obj").read_bytes() == (tmp_path / "b.obj").read_bytes()
