"""bakery transfer against analytic cases: a sphere on a sphere (normals), a ball over a
plane (AO's closed form), a slab (thickness), curvature of planes and spheres, a displaced
plane (height), rays that miss, meshes that do not overlap, degenerate and huge meshes."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import uv_sphere

from bakery.io import images
from bakery.io.meshes import Mesh, save_mesh
from bakery.registry import OPS

pytest.importorskip("embreex")

ICO_CACHE: dict = {}


def icosphere(level: int, radius: float = 1.0, centre=(0.0, 0.0, 0.0)) -> Mesh:
    """A subdivided icosahedron with exact radial normals."""
    if level not in ICO_CACHE:
        import trimesh

        ico = trimesh.creation.icosphere(subdivisions=level)
        ICO_CACHE[level] = (np.asarray(ico.vertices, np.float64), np.asarray(ico.faces))
    v, f = ICO_CACHE[level]
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    return Mesh(v * radius + np.asarray(centre), f.astype(np.int64), None, v.copy(), "ico")


def grid(n: int, half: float, height=None, z: float = 0.0) -> Mesh:
    """The square [-half, half]^2 at z (or z = height(x, y)), UVs u = (x + half) / 2 half,
    v likewise, normal +Z (or the surface's)."""
    t = np.linspace(-half, half, n + 1)
    xx, yy = np.meshgrid(t, t)
    zz = np.full_like(xx, z) if height is None else height(xx, yy)
    pos = np.stack([xx, yy, zz], -1).reshape(-1, 3)
    uvs = np.stack([(xx + half) / (2 * half), (yy + half) / (2 * half)], -1).reshape(-1, 2)
    faces = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            faces += [(a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)]
    return Mesh(pos, np.array(faces, np.int64), uvs, None, "grid")


def merged(*meshes: Mesh) -> Mesh:
    pos, faces, normals, offset = [], [], [], 0
    for m in meshes:
        pos.append(m.positions)
        faces.append(m.faces + offset)
        nm = m.normals if m.normals is not None else np.tile([0.0, 0.0, 1.0],
                                                             (m.n_vertices, 1))
        normals.append(nm)
        offset += m.n_vertices
    return Mesh(np.concatenate(pos), np.concatenate(faces), None, np.concatenate(normals), "m")


def box(lo, hi) -> Mesh:
    """A closed box with hard edges (each face its own vertices and normal)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    pos, faces, normals = [], [], []
    for axis in range(3):
        for side in (0, 1):
            n = np.zeros(3)
            n[axis] = 1 if side else -1
            u, v = (a for a in range(3) if a != axis)
            corners = []
            for cu, cv in [(0, 0), (1, 0), (1, 1), (0, 1)]:
                p = np.zeros(3)
                p[axis] = hi[axis] if side else lo[axis]
                p[u] = hi[u] if cu else lo[u]
                p[v] = hi[v] if cv else lo[v]
                corners.append(p)
            quad = [(0, 1, 2), (0, 2, 3)]
            a, b, c = corners[0], corners[1], corners[2]
            if np.dot(np.cross(b - a, c - a), n) < 0:    # wind outwards
                quad = [(x, z, y) for x, y, z in quad]
            base = len(pos)
            pos += corners
            normals += [n] * 4
            faces += [(base + x, base + y, base + z) for x, y, z in quad]
    return Mesh(np.array(pos), np.array(faces, np.int64), None, np.array(normals), "box")


def run_transfer(run_cli, tmp_path, low: Mesh, high: Mesh, *args, low_name="low.obj",
                 high_name="high.obj"):
    save_mesh(tmp_path / low_name, low)
    save_mesh(tmp_path / high_name, high)
    res = run_cli("transfer", tmp_path / low_name, tmp_path / high_name, *args,
                  "--report", tmp_path / "report.json", "-q")
    report = json.loads((tmp_path / "report.json").read_text()) if res.code == 0 else None
    return res, report


def angle_deg(a, b):
    cos = np.clip(np.sum(a * b, -1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1)),
                  -1, 1)
    return np.degrees(np.arccos(cos))


def test_sphere_normals_equal_the_analytic_normals_and_the_tangent_map_the_low_frames(
        tmp_path, run_cli):
    from bakery.bakes.normals import mesh_frames
    from bakery.ops import objectspace as osp
    from bakery.ops import raster as rs
    from bakery.report import Report

    low = uv_sphere(32, 16)
    # normals that are not the sphere's (as exporters' smoothing groups give): the rays
    # leave along them, and the tangent-space map is far from flat
    x, y, _z = low.positions.T
    tilt = low.positions + 0.25 * np.stack([np.sin(3 * y), np.zeros_like(x), np.cos(2 * x)], 1)
    low.normals = tilt / np.linalg.norm(tilt, axis=1, keepdims=True)
    res, rep = run_transfer(run_cli, tmp_path, low, icosphere(6), "-o", tmp_path / "t.exr",
                            "--map", "normal", "--map", f"object-normal={tmp_path / 'o.exr'}",
                            "--map", f"position={tmp_path / 'p.exr'}", "--size", "512",
                            "--depth", "float")
    assert res.code == 0, res.err
    assert rep["figures"]["miss_rate"] == 0.0
    obj, _ = images.read_image(tmp_path / "o.exr")
    pos, _ = images.read_image(tmp_path / "p.exr")
    tan, _ = images.read_image(tmp_path / "t.exr")
    r = rs.rasterize(low.uvs, low.faces, 512, 512)
    cov = r.coverage
    radius = np.linalg.norm(pos[cov], axis=1)
    assert radius.min() > 0.998 and radius.max() <= 1.0 + 1e-5   # on the high sphere
    err = angle_deg(obj[cov], pos[cov])
    assert err.mean() < 0.05 and err.max() < 0.2, (err.mean(), err.max())
    # the tangent-space map is the object-space one through the low mesh's frames
    model, frames = mesh_frames(tmp_path / "low.obj",
                                OPS["transfer"].parameters(if_no_uvs="refuse"),
                                report=Report("t"))
    back = osp.tangent_to_object(tan, rs.rasterize(model.uvs, model.faces, 512, 512), frames,
                                 "pixel")
    diff = angle_deg(back[cov], obj[cov])
    assert diff.max() < 0.05, diff.max()
    # and it is not trivially flat
    assert angle_deg(tan[cov], np.array([0, 0, 1.0])).mean() > 5.0


def test_ao_of_a_plane_under_a_ball_matches_the_closed_form(tmp_path, run_cli):
    big_r, h = 0.5, 1.0
    ground = grid(8, 2.0)
    ball = icosphere(5, big_r, (0.0, 0.0, h))
    res, rep = run_transfer(run_cli, tmp_path, ground, merged(ground, ball), "-o",
                            tmp_path / "ao.exr", "--map", "ao", "--map",
                            f"position={tmp_path / 'p.exr'}", "--size", "64", "--ao-rays",
                            "256", "--ao-distance", "10", "--depth", "float", "--padding", "0")
    assert res.code == 0, res.err
    ao, _ = images.read_image(tmp_path / "ao.exr")
    pos, _ = images.read_image(tmp_path / "p.exr")
    d = np.sqrt(pos[..., 0] ** 2 + pos[..., 1] ** 2 + h ** 2)
    expected = 1.0 - h * big_r ** 2 / d ** 3          # a sphere's form factor, fully above
    err = ao[..., 0] - expected
    sigma = np.sqrt(expected * (1 - expected) / 256)
    assert abs(err.mean()) < 0.005, err.mean()
    assert np.abs(err).max() < 4 * sigma.max() + 0.01, (np.abs(err).max(), sigma.max())
    centre = ao[31:33, 31:33, 0].mean()
    assert abs(centre - 0.75) < 0.03, centre
    assert rep["figures"]["ao_stderr_max"] <= 0.5 / 16 + 1e-6
    assert rep["figures"]["ao_self_hit_fraction"] == 0.0


def test_thickness_of_a_slab_is_constant_within_sampling_error(tmp_path, run_cli):
    t, dist = 0.2, 1.0
    top = grid(4, 3.0)
    slab = box((-3, -3, -t), (3, 3, 0))
    res, _rep = run_transfer(run_cli, tmp_path, top, slab, "-o", tmp_path / "th.exr",
                            "--map", "thickness", "--size", "64", "--thickness-rays", "128",
                            "--thickness-distance", str(dist), "--depth", "float",
                            "--padding", "0")
    assert res.code == 0, res.err
    th, _ = images.read_image(tmp_path / "th.exr")
    inner = th[16:48, 16:48, 0] * dist        # |x|, |y| < 1.5: the walls are out of reach
    expected = 2 * t - t * t / dist            # E[min(t / cos, D)] for cosine-weighted rays
    assert abs(inner.mean() - expected) < 0.01, (inner.mean(), expected)
    assert inner.std() < 0.02, inner.std()


def test_curvature_is_zero_on_a_plane_and_one_over_r_on_a_sphere(tmp_path, run_cli):
    res, rep = run_transfer(run_cli, tmp_path, uv_sphere(32, 16, 2.0), icosphere(5, 2.0),
                            "-o", tmp_path / "k.exr", "--map", "curvature", "--size", "128",
                            "--depth", "float")
    assert res.code == 0, res.err
    k, _ = images.read_image(tmp_path / "k.exr")
    cov = k[..., 0] != 0
    assert cov.mean() > 0.8
    np.testing.assert_allclose(k[cov, 0], 0.5, rtol=0.01)
    assert rep["figures"]["curvature_max"] == pytest.approx(0.5, rel=0.01)
    (tmp_path / "plane").mkdir()
    res, _rep = run_transfer(run_cli, tmp_path / "plane", grid(8, 1.0), grid(40, 1.0), "-o",
                            tmp_path / "plane" / "k.exr", "--map", "curvature", "--size",
                            "64", "--depth", "float")
    assert res.code == 0, res.err
    k, _ = images.read_image(tmp_path / "plane" / "k.exr")
    assert np.abs(k).max() < 1e-5


def test_height_of_a_displaced_plane_is_the_displacement(tmp_path, run_cli):
    amp = 0.05

    def f(x, y):
        return amp * np.sin(np.pi * x) * np.cos(np.pi * y)

    res, rep = run_transfer(run_cli, tmp_path, grid(8, 1.0), grid(200, 1.0, f), "-o",
                            tmp_path / "h.exr", "--map", "height", "--size", "128",
                            "--depth", "float", "--max-front", "0.1", "--max-rear", "0.1")
    assert res.code == 0, res.err
    h, _ = images.read_image(tmp_path / "h.exr")
    c = (np.arange(128) + 0.5) / 128 * 2 - 1
    xx, yy = np.meshgrid(c, c[::-1])
    np.testing.assert_allclose(h[..., 0], f(xx, yy), atol=2e-4)
    assert rep["figures"]["height_max"] == pytest.approx(amp, abs=2e-3)
    assert rep["figures"]["height_min"] == pytest.approx(-amp, abs=2e-3)
    # 8-bit PNG: 0.5 + 0.5 h / range, range the ray reach (in the report)
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "h.png", "--map", "height", "--size", "32", "--max-front", "0.1",
                  "--max-rear", "0.1", "-q")
    assert res.code == 0, res.err
    png, _ = images.read_image(tmp_path / "h.png")
    assert abs(png.max() - (0.5 + 0.5 * amp / 0.1)) < 0.02


def test_rays_that_miss_are_counted_and_filled_by_the_rule(tmp_path, run_cli):
    low = uv_sphere(32, 16)
    upper = icosphere(5, 1.02)
    keep = (upper.positions[upper.faces][:, :, 1] > 0).all(axis=1)   # the upper half only
    upper = Mesh(upper.positions, upper.faces[keep], None, upper.normals, "half")
    res, rep = run_transfer(run_cli, tmp_path, low, upper, "-o", tmp_path / "o.exr", "--map",
                            "object-normal", "--map", f"ao={tmp_path / 'ao.png'}",
                            "--map", f"height={tmp_path / 'h.exr'}", "--size", "128",
                            "--depth", "float", "--padding", "0", "--ao-rays", "8")
    assert res.code == 0, res.err
    miss = rep["figures"]["miss_rate"]
    assert 0.3 < miss < 0.7 and rep["counts"]["missed_texels"] > 0
    assert any("found no high surface" in w for w in rep["warnings"])
    obj, _ = images.read_image(tmp_path / "o.exr")
    h, _ = images.read_image(tmp_path / "h.exr")
    ao, _ = images.read_image(tmp_path / "ao.png")
    assert np.isfinite(obj).all() and np.isfinite(h).all()
    from bakery.ops import raster as rs

    cov = rs.rasterize(low.uvs, low.faces, 128, 128).coverage
    below = cov & (np.arange(128)[:, None] > 100)   # v near 0: the lower pole, all missed
    np.testing.assert_allclose(np.linalg.norm(obj[below], axis=-1), 1.0, atol=1e-3)
    assert obj[below][:, 1].max() < -0.5           # the low surface's own normal
    assert np.all(h[below] == 0.0) and np.all(ao[below] == 1.0)
    assert np.all(obj[~cov] == 0.0)                # background of object-space maps


def test_a_high_mesh_that_does_not_overlap_is_a_clear_error(tmp_path, run_cli):
    far = icosphere(3, 1.0, (10.0, 0.0, 0.0))
    res, _ = run_transfer(run_cli, tmp_path, uv_sphere(16, 8), far, "-o", tmp_path / "n.png",
                          "--size", "32")
    assert res.code == 5
    assert "every texel missed" in res.err and "--max-front" in res.err
    assert not (tmp_path / "n.png").exists()


def test_a_cage_too_small_misses_everything_and_a_large_one_hits(tmp_path, run_cli):
    low, high = uv_sphere(24, 12), icosphere(5, 1.05)
    res, _ = run_transfer(run_cli, tmp_path, low, high, "-o", tmp_path / "n.png", "--size",
                          "32", "--cage-offset", "0.01", "--max-rear", "0")
    assert res.code == 5 and "every texel missed" in res.err
    res, rep = run_transfer(run_cli, tmp_path, low, high, "-o", tmp_path / "n.png", "--size",
                            "32", "--cage-offset", "0.1", "--max-rear", "0")
    assert res.code == 0 and rep["figures"]["miss_rate"] == 0.0, res.err
    assert rep["settings"]["cage"] == "offset"
    # a cage mesh: the low mesh pushed out, same topology
    cage = uv_sphere(24, 12, 1.1)
    save_mesh(tmp_path / "cage.obj", cage)
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "--cage",
                  tmp_path / "cage.obj", "-o", tmp_path / "c.png", "--size", "32",
                  "--max-rear", "0", "-q")
    assert res.code == 0, res.err
    assert images.read_image(tmp_path / "c.png")[0].shape == (32, 32, 3)
    save_mesh(tmp_path / "other.obj", uv_sphere(8, 4, 1.1))
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "--cage",
                  tmp_path / "other.obj", "-o", tmp_path / "d.png", "--size", "32")
    assert res.code == 4 and "does not have the low mesh's topology" in res.err


def test_degenerate_triangles_and_holes_in_the_high_mesh(tmp_path, run_cli):
    high = icosphere(4, 1.01)
    faces = high.faces.copy()
    faces[::7, 1] = faces[::7, 0]                   # zero-area triangles
    faces = faces[np.arange(len(faces)) % 11 != 0]  # holes
    high = Mesh(high.positions, np.concatenate([faces, faces[:5]]), None, high.normals, "bad")
    res, rep = run_transfer(run_cli, tmp_path, uv_sphere(24, 12), high, "-o",
                            tmp_path / "n.png", "--size", "64", "--map",
                            f"ao={tmp_path / 'ao.png'}", "--ao-rays", "4")
    assert res.code == 0, res.err
    assert 0.0 < rep["figures"]["miss_rate"] < 0.3   # the holes are counted misses
    assert np.isfinite(images.read_image(tmp_path / "n.png")[0]).all()


def test_a_two_million_triangle_high_mesh(tmp_path, run_cli):
    n = 1000                                          # 2,000,000 triangles
    res, rep = run_transfer(run_cli, tmp_path, grid(2, 1.0),
                            grid(n, 1.0, lambda x, y: 0.01 * np.sin(9 * x) * np.sin(7 * y)),
                            "-o", tmp_path / "h.exr", "--map", "height", "--size", "64",
                            "--depth", "float", low_name="low.obj", high_name="high.ply")
    assert res.code == 0, res.err
    assert rep["settings"]["high_faces"] == 2 * n * n
    assert rep["figures"]["miss_rate"] == 0.0


def test_map_options_and_rules(tmp_path, run_cli):
    low, high = uv_sphere(16, 8), icosphere(3, 1.01)
    save_mesh(tmp_path / "low.obj", low)
    save_mesh(tmp_path / "high.obj", high)
    args = ["transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o", tmp_path / "n.png",
            "--size", "16"]
    res = run_cli(*args, "--map", "aoo=x.png")
    assert res.code == 2 and "unknown map 'aoo'" in res.err and "did you mean 'ao'" in res.err
    res = run_cli(*args, "--map", "normal", "--map", "ao")
    assert res.code == 2 and "two maps for -o/--output" in res.err
    res = run_cli(*args, "--map", f"normal={tmp_path / 'x.png'}")
    assert res.code == 2 and "goes to the output already" in res.err
    res = run_cli(*args, "--map", f"height={tmp_path / 'h.hdr'}")
    assert res.code == 2 and "map 'height'" in res.err
    res = run_cli(*args, "--map", f"ao={tmp_path / 'n.png'}")
    assert res.code == 2 and "are one file" in res.err
    res = run_cli(*args, "--cage-offset", "0.1", "--cage", tmp_path / "low.obj")
    assert res.code == 2 and "not both" in res.err


def test_same_inputs_same_bytes_and_a_recipe(tmp_path, run_cli):
    low, high = uv_sphere(16, 8), icosphere(4, 1.02)
    save_mesh(tmp_path / "low.obj", low)
    save_mesh(tmp_path / "high.obj", high)
    recipe = tmp_path / "r.yaml"
    recipe.write_text(
        "version: 1\ninputs: {low: low.obj, high: high.obj}\nproducts:\n"
        "  maps:\n    op: transfer\n    low: low\n    high: high\n    size: 64\n"
        "    ao_rays: 16\n    output: out/normal.png\n    ao_output: out/ao.png\n"
        "    bent_normal_output: out/bent.png\n")
    res = run_cli("bake", recipe)
    assert res.code == 0, res.err
    first = {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir()}
    assert sorted(first) == ["ao.png", "bent.png", "normal.png"]
    res = run_cli("bake", recipe, "--force")
    assert res.code == 0
    assert {p.name: p.read_bytes() for p in (tmp_path / "out").iterdir()} == first
    res = run_cli("plan", recipe)
    assert "up to date" in res.out


def test_seam_figures_find_the_seams_and_what_disagrees_across_them(tmp_path, run_cli):
    # a smooth sphere: its UV seam (u = 0 / 1) is sampled and both sides agree
    res, rep = run_transfer(run_cli, tmp_path, uv_sphere(32, 16), icosphere(5), "-o",
                            tmp_path / "n.png", "--size", "128")
    assert res.code == 0, res.err
    assert rep["counts"]["seam_pairs"] > 50 and rep["counts"]["seam_disagreeing"] == 0
    # a cube whose faces are UV islands, baked from itself with hard edges: across every
    # seam (a cube edge) the normals differ by 90 degrees
    cube = box((-1, -1, -1), (1, 1, 1))
    uvs = np.zeros((24, 2))
    for f in range(6):
        col, row = f % 3, f // 3
        quad = np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * 0.3 + [0.03 + col / 3, 0.1 + row / 2]
        uvs[4 * f:4 * f + 4] = quad
    low = Mesh(cube.positions, cube.faces, uvs, cube.normals, "cube")
    (tmp_path / "cube").mkdir()
    res, rep = run_transfer(run_cli, tmp_path / "cube", low, cube, "-o",
                            tmp_path / "cube" / "n.png", "--size", "128",
                            "--map", "object-normal")
    assert res.code == 0, res.err
    assert rep["counts"]["seam_pairs"] > 100
    assert rep["figures"]["seam_disagree_fraction"] > 0.9


def test_a_texture_of_the_high_mesh_is_carried_over_to_the_low_uvs(tmp_path, run_cli):
    # high: a plane whose UVs run with x; its texture a ramp in u (red) and v (green).
    # low: the same plane with u mirrored: the carried texture is the ramp mirrored
    high = grid(16, 1.0)
    low = grid(4, 1.0)
    low.uvs[:, 0] = 1.0 - low.uvs[:, 0]
    c = (np.arange(64) + 0.5) / 64
    u, v = np.meshgrid(c, c[::-1])
    ramp = np.stack([u, v, np.full_like(u, 0.25)], -1).astype(np.float32)
    images.write_image(tmp_path / "tex.exr", ramp, depth="float")
    save_mesh(tmp_path / "low.obj", low)
    save_mesh(tmp_path / "high.obj", high)
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "--texture",
                  tmp_path / "tex.exr", "-o", tmp_path / "t.exr", "--map", "texture",
                  "--size", "32", "--depth", "float", "-q")
    assert res.code == 0, res.err
    out, _ = images.read_image(tmp_path / "t.exr")
    lc = (np.arange(32) + 0.5) / 32
    lu, lv = np.meshgrid(lc, lc[::-1])
    np.testing.assert_allclose(out[..., 0], 1.0 - lu, atol=0.01)   # high u at the same point
    np.testing.assert_allclose(out[..., 1], lv, atol=0.01)
    np.testing.assert_allclose(out[..., 2], 0.25, atol=1e-6)
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "t.png", "--map", "texture", "--size", "8")
    assert res.code == 2 and "--texture" in res.err


def test_a_bake_beyond_the_ray_budget_is_refused_up_front(tmp_path, run_cli, monkeypatch):
    monkeypatch.setenv("BAKERY_MAX_RAYS", "10000")
    res, _ = run_transfer(run_cli, tmp_path, uv_sphere(16, 8), icosphere(3, 1.01), "-o",
                          tmp_path / "ao.png", "--map", "ao", "--size", "64",
                          "--ao-rays", "64")
    assert res.code == 5 and "rays" in res.err and "BAKERY_MAX_RAYS" in res.err
    assert not (tmp_path / "ao.png").exists()


def test_bad_files_are_refused_cleanly(tmp_path, run_cli):
    low, high = uv_sphere(16, 8), icosphere(3, 1.01)
    save_mesh(tmp_path / "low.obj", low)
    save_mesh(tmp_path / "high.ply", high)
    (tmp_path / "trunc.ply").write_bytes((tmp_path / "high.ply").read_bytes()[:600])
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "trunc.ply", "-o",
                  tmp_path / "n.png", "--size", "16")
    assert res.code == 4 and "trunc.ply" in res.err
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.ply", "-o",
                  tmp_path / "low.obj", "--size", "16")
    assert res.code == 6 and "image extension" in res.err
    before = (tmp_path / "low.obj").read_bytes()
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.ply", "-o",
                  tmp_path / "n.png", "--map", f"ao={tmp_path / 'high.ply'}", "--size", "16")
    assert res.code == 6 and (tmp_path / "low.obj").read_bytes() == before
    assert not (tmp_path / "n.png").exists()
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


@pytest.mark.parametrize("value", ["inf", "nan", "-1", "0", "1e400", "abc", "2.5"])
def test_a_bad_ray_limit_is_a_usage_error_naming_the_variable(tmp_path, run_cli, monkeypatch,
                                                               value):
    monkeypatch.setenv("BAKERY_MAX_RAYS", value)
    res, _ = run_transfer(run_cli, tmp_path, uv_sphere(8, 4), icosphere(2, 1.01), "-o",
                          tmp_path / "n.png", "--size", "8")
    assert res.code == 2, (res.code, res.err)
    assert "BAKERY_MAX_RAYS" in res.err and repr(value) in res.err.replace('"', "'")
    assert "internal error" not in res.err
    assert not (tmp_path / "n.png").exists()


def test_a_ray_limit_in_float_notation_is_taken(tmp_path, run_cli, monkeypatch):
    from bakery.bakes.transfer import max_rays

    monkeypatch.setenv("BAKERY_MAX_RAYS", "2e10")
    assert max_rays() == 20_000_000_000
    monkeypatch.setenv("BAKERY_MAX_RAYS", " 1000 ")
    assert max_rays() == 1000


def _no_raster(*_args, **_kwargs):
    raise AssertionError("the map was rasterised before the ray budget was checked")


def test_the_ray_budget_is_checked_before_the_map_is_rasterised(tmp_path, run_cli,
                                                                monkeypatch):
    import tracemalloc

    from bakery.ops import raster as rs

    save_mesh(tmp_path / "low.obj", uv_sphere(16, 8))
    save_mesh(tmp_path / "high.obj", icosphere(3, 1.01))
    monkeypatch.setattr(rs, "rasterize", _no_raster)
    # 16384^2 texels x 4096 rays: refused from a count made a band of rows at a time (the
    # full raster would hold some 4.5 GB), naming the count and the variable
    tracemalloc.start()
    try:
        res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                      tmp_path / "ao.png", "--map", "ao", "--size", "16384", "--ao-rays",
                      "4096", "-q")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert res.code == 5, res.err
    assert "rays" in res.err and "BAKERY_MAX_RAYS" in res.err and "texels" in res.err
    assert peak < 400e6, peak
    assert not (tmp_path / "ao.png").exists()
    # the exact count (the raster's, made a band of rows at a time) refuses what the lower
    # bound lets through
    monkeypatch.undo()
    low = uv_sphere(16, 8)
    covered = int(rs.rasterize(low.uvs, low.faces, 64, 64).coverage.sum())
    bound = rs.covered_lower_bound(low.uvs, low.faces, 64, 64)
    assert 0 < bound < covered
    monkeypatch.setenv("BAKERY_MAX_RAYS", str((bound + covered) // 2 * 66))
    monkeypatch.setattr(rs, "rasterize", _no_raster)
    res = run_cli("transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "ao.png", "--map", "ao", "--size", "64", "--ao-rays", "64")
    assert res.code == 5 and f"(about {covered:,} texels)" in res.err, res.err


@pytest.mark.parametrize("size", [1, 7, 64, 300, 1024, 2500])
def test_the_budget_counts_bound_and_equal_the_raster_coverage(size):
    from bakery.ops import raster as rs

    rng = np.random.default_rng(size)
    sphere = uv_sphere(24, 12)
    # overlapping charts (a mirrored copy), slivers, zero-area and non-finite triangles,
    # triangles beyond the map
    uvs = np.concatenate([sphere.uvs, sphere.uvs * [-1, 1] + [1, 0], rng.uniform(-0.5, 1.5,
                                                                                 (60, 2))])
    uvs[-1] = np.nan
    n = len(sphere.uvs)
    extra = rng.integers(2 * n, len(uvs) - 1, (20, 3))
    # and a triangle over the whole map with a corner too far out for the kernels
    uvs = np.concatenate([uvs, [[-1.0, -1.0], [3.0, -1.0], [-1.0, 1e5]]])
    faces = np.concatenate([sphere.faces, sphere.faces + n, extra, [[0, 0, 1]],
                            [[0, 1, len(uvs) - 4]], [[len(uvs) - 3, len(uvs) - 2,
                                                      len(uvs) - 1]]])
    covered = int(rs.rasterize(uvs, faces, size, size).coverage.sum())
    assert rs.covered_count(uvs, faces, size, size) == covered
    bound = rs.covered_lower_bound(uvs, faces, size, size)
    assert bound <= covered
    if size >= 300:
        assert bound > 0.1 * covered


def test_a_bake_under_the_ray_budget_runs_whatever_the_map_size(tmp_path, run_cli,
                                                               monkeypatch):
    # a low mesh covering a quarter of the map: size^2 x rays is over the limit, the covered
    # texels x rays are not: the bake runs
    low = grid(4, 1.0)
    low.uvs = low.uvs * 0.5
    monkeypatch.setenv("BAKERY_MAX_RAYS", "1000")
    res, rep = run_transfer(run_cli, tmp_path, low, grid(16, 1.0), "-o", tmp_path / "h.exr",
                            "--map", "height", "--size", "32", "--padding", "0")
    assert res.code == 0, res.err
    assert 32 * 32 * 2 > 1000 >= rep["counts"]["rays"], rep["counts"]


def test_the_maps_do_not_depend_on_the_meshes_scale(tmp_path, run_cli):
    # the same spheres at radius 1e-12, 1, 1e6 and 1e12 (the low one with float32 positions
    # in GLB, the high one float64 in PLY), the high one behind an inside-out shell whose
    # back faces the rays pass through; without and with a cage: the same normal maps,
    # heights and positions in proportion, the same AO and thickness
    maps = {}
    for radius in (1.0, 1e-12, 1e6, 1e12):
        shell = icosphere(3, 1.005 * radius)
        shell = Mesh(shell.positions, shell.faces[:, ::-1].copy(), None, -shell.normals, "in")
        high = merged(shell, icosphere(4, 1.01 * radius))
        for cage in ((), ("--cage-offset", str(0.1 * radius), "--max-rear", "0")):
            d = tmp_path / f"r{radius:g}{'c' if cage else ''}"
            d.mkdir()
            res, rep = run_transfer(run_cli, d, uv_sphere(16, 8, radius), high, "-o",
                                    d / "o.exr", "--map", "object-normal", "--map",
                                    f"normal={d / 't.exr'}", "--map", f"height={d / 'h.exr'}",
                                    "--map", f"position={d / 'p.exr'}", "--map",
                                    f"ao={d / 'a.exr'}", "--map", f"thickness={d / 'k.exr'}",
                                    "--ao-rays", "16", "--thickness-rays", "8", "--size", "64",
                                    "--depth", "float", *cage, low_name="low.glb",
                                    high_name="high.ply")
            assert res.code == 0, res.err
            assert rep["figures"]["miss_rate"] == 0.0, (radius, cage)
            assert cage or rep["counts"]["backfaces_passed"] > 0
            maps[radius, bool(cage)] = {k: images.read_image(d / f"{k}.exr")[0]
                                        for k in "othpak"}
    for (radius, cage), m in maps.items():
        ref = maps[1.0, cage]
        cov = np.linalg.norm(ref["o"], axis=-1) > 0.5
        for k in "ot":
            err = angle_deg(m[k][cov], ref[k][cov])
            assert err.mean() < 0.01 and err.max() < 0.05, (radius, cage, k, err.mean(),
                                                             err.max())
        np.testing.assert_allclose(m["h"][cov] / radius, ref["h"][cov], atol=2e-5)
        np.testing.assert_allclose(m["p"][cov] / radius, ref["p"][cov], atol=2e-5)
        for k in "ak":      # AO and thickness (a fraction of its distance)
            diff = np.abs(m[k][cov] - ref[k][cov])
            assert diff.mean() < 1e-4 and diff.max() < 1e-2, (radius, cage, k, diff.max())


@pytest.mark.parametrize("which", ["all", "one"])
def test_non_finite_low_uvs_are_refused_naming_the_file(tmp_path, run_cli, which):
    low = uv_sphere(16, 8)
    if which == "all":
        low.uvs = np.full_like(low.uvs, np.nan)
    else:
        low.uvs[5] = (np.inf, 0.5)
    save_mesh(tmp_path / "low.obj", low)
    save_mesh(tmp_path / "high.obj", icosphere(3, 1.01))
    for args in (["transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "n.png", "--size", "16"],
                 ["transfer", tmp_path / "low.obj", tmp_path / "high.obj", "-o",
                  tmp_path / "n.png", "--map", "ao", "--size", "16"],
                 ["normal", "--space", "object", "--mesh", tmp_path / "low.obj", "-o",
                  tmp_path / "n.png", "--size", "16"]):
        res = run_cli(*args)
        assert res.code == 4, (args, res.code, res.err)
        assert "low.obj" in res.err and "NaN or infinite" in res.err, res.err
        assert not (tmp_path / "n.png").exists()


def test_non_finite_high_uvs_are_named_when_a_texture_is_carried(tmp_path, run_cli):
    high = grid(4, 1.0)
    high.uvs[3] = np.nan
    images.write_image(tmp_path / "tex.exr", np.ones((4, 4, 3), np.float32), depth="float")
    res, _ = run_transfer(run_cli, tmp_path, grid(2, 1.0), high, "--texture",
                          tmp_path / "tex.exr", "-o", tmp_path / "t.exr", "--map", "texture",
                          "--size", "8")
    assert res.code == 4 and "high.obj" in res.err and "NaN or infinite" in res.err, res.err


@pytest.mark.parametrize("which", ["low", "high"])
def test_a_mesh_of_no_size_is_refused_naming_the_file(tmp_path, run_cli, which):
    low, high = uv_sphere(16, 8), icosphere(3, 1.01)
    flat = low if which == "low" else high
    flat.positions = np.zeros_like(flat.positions) + 0.5      # every vertex at one point
    res, _ = run_transfer(run_cli, tmp_path, low, high, "-o", tmp_path / "n.png", "--size", "16")
    assert res.code == 4, (res.code, res.err)
    assert f"{which}.obj" in res.err and "has an area" in res.err, res.err
    assert not (tmp_path / "n.png").exists()


def test_the_rays_do_not_depend_on_the_threads_or_the_blocks(monkeypatch):
    """Projection, AO / bent normals and thickness from the ops, at 1 and 2 threads and two
    block sizes (one that splits a sample's packets across blocks): the same values."""
    from bakery.ops import raycast, transfer

    ball = icosphere(3, 0.4, (0.0, 0.0, 0.5))
    plane = grid(8, 1.0)
    high = merged(plane, ball)
    scene = raycast.RayScene(high.positions, high.faces)
    hn = high.normals.astype(np.float32)
    rng = np.random.default_rng(3)
    points = np.c_[rng.uniform(-0.9, 0.9, (3000, 2)), np.zeros(3000)].astype(np.float32)
    normals = np.tile(np.float32([0.0, 0.0, 1.0]), (len(points), 1))

    def bake():
        proj = transfer.project(scene, hn, points, normals, front=0.1, rear=0.1, offset=1e-5)
        hit = proj.hits.hit
        index = np.flatnonzero(hit) * 7 + 1
        ao = transfer.hemisphere(scene, proj.position[hit], normals[hit], normals[hit], index,
                                 rays=11, distance=1.0, offset=1e-5, seed=2)
        th = transfer.hemisphere(scene, proj.position[hit], -normals[hit], -normals[hit],
                                 index, rays=5, distance=1.0, offset=1e-5,
                                 measure="distance")
        return [proj.hits.t, proj.hits.triangle, proj.position, proj.distance, ao.open,
                ao.bent, th.mean_distance, np.float32(ao.self_hit_fraction)]

    transfer.compile_kernels()
    reference = bake()
    assert 0.0 < reference[4].min() < 1.0 == reference[4].max()   # some texels under the ball
    for threads, chunk in ((1, raycast.CHUNK), (2, 96), (1, 7 * 11)):
        monkeypatch.setattr(raycast, "THREADS", threads)
        monkeypatch.setattr(raycast, "CHUNK", chunk)
        for got, want in zip(bake(), reference):
            assert np.array_equal(got, want), (threads, chunk)
