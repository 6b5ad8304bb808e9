"""The mesh commands end to end: unwrap, object-space normal maps, displace, real meshes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import assets_or_skip, plane, run_subprocess, sines, uv_sphere

from bakery.io import images
from bakery.io.meshes import load_mesh, save_mesh
from bakery.ops.vectors import angle_deg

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
    err = angle_deg(px[cov], exact[cov].astype(np.float32))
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


@pytest.mark.parametrize("xy_ext", [".png", ".exr"])
def test_an_xy_tangent_map_converts_like_the_full_one(tmp_path, run_cli, sphere_obj, xy_ext):
    # one decoder: an X/Y-only map (PNG with blue 0, or a two-channel EXR) gets z rebuilt
    hgt, _, _ = sines(64, 64, amp=0.02)
    images.write_image(tmp_path / "h.exr", hgt.astype(np.float32)[..., None], depth="float")
    full, xy = tmp_path / f"full{xy_ext}", tmp_path / f"xy{xy_ext}"
    assert run_cli("normal", tmp_path / "h.exr", "-o", full, "--border", "wrap").code == 0
    assert run_cli("normal", tmp_path / "h.exr", "-o", xy, "--border", "wrap", "--xy").code == 0
    outs = []
    for name, src in (("a", full), ("b", xy)):
        res = run_cli("normal", "--space", "object", "--mesh", sphere_obj, "--tangent-map", src,
                      "-o", tmp_path / f"{name}.exr", "--depth", "float")
        assert res.code == 0, res.err
        outs.append(images.read_image(tmp_path / f"{name}.exr")[0])
    covered = np.linalg.norm(outs[0], axis=-1) > 0.5
    ang = angle_deg(outs[0][covered], outs[1][covered])
    assert ang.max() < 0.5  # quantisation of the stored X and Y only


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


@pytest.mark.parametrize("ext, expected", [(".obj", "['numba']"),
                                           (".ply", "['numba', 'trimesh']")])
def test_mesh_bakes_import_only_what_their_file_needs(tmp_path, sphere_obj, ext, expected):
    # OBJ has bakery's own reader (quads kept); other formats go through trimesh
    src = sphere_obj
    if ext != ".obj":
        src = tmp_path / f"s{ext}"
        save_mesh(src, load_mesh(sphere_obj))
    code = ("import sys; from bakery.cli import main\n"
            f"try:\n    main(['normal', '--space', 'object', '--mesh', {str(src)!r}, "
            f"'-o', {str(tmp_path / 'o.png')!r}, '--size', '16', '-q'])\n"
            "except SystemExit as e:\n    assert e.code == 0, e.code\n"
            "print(sorted(m for m in ('trimesh', 'numba') if m in sys.modules))")
    res = run_subprocess("-c", code)
    assert res.stdout.strip().splitlines()[-1] == expected, res.stderr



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
