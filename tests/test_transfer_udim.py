"""``bakery transfer`` over UDIM tiles: one image per tile of ``udim_tiles``, each the bake of
the triangles in that tile with their UVs shifted into the unit square."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from test_transfer import grid

from bakery.io import images
from bakery.io.meshes import Mesh, save_mesh
from bakery.recipe import load_recipe

SIZE = 16
REACH = ("--max-front", "0.2", "--max-rear", "0.2")


def height(x, y):
    """The high surface above the planes: a different value at every x over both tiles."""
    return 0.02 * x + 0.01 * np.sin(np.pi * y)


def two_tiles(tile_2=(1, 0)) -> Mesh:
    """Plane A (x in [-1, 1]) on UVs [0, 1]^2, plane B (x in [1, 3]) on the unit square at
    ``tile_2`` (UDIM 1002 for (1, 0)); both y in [-1, 1], z = 0, normal +Z."""
    a, b = grid(2, 1.0), grid(2, 1.0)
    b.positions[:, 0] += 2.0
    return Mesh(np.concatenate([a.positions, b.positions]),
                np.concatenate([a.faces, b.faces + a.n_vertices]),
                np.concatenate([a.uvs, b.uvs + np.asarray(tile_2, float)]),
                np.tile([0.0, 0.0, 1.0], (a.n_vertices + b.n_vertices, 1)), "udim")


def high() -> Mesh:
    h = grid(40, 2.0, lambda x, y: height(x + 1.0, y))
    h.positions[:, 0] += 1.0                 # x in [-1, 3]
    return h


def write(tmp_path, low: Mesh):
    save_mesh(tmp_path / "low.obj", low)
    save_mesh(tmp_path / "high.obj", high())
    return tmp_path / "low.obj", tmp_path / "high.obj"


def texel_xy(x0: float):
    c = (np.arange(SIZE) + 0.5) / SIZE
    u, v = np.meshgrid(c, c[::-1])           # row 0 is the top (v near 1)
    return x0 + 2.0 * u, -1.0 + 2.0 * v


def test_two_tiles_give_two_images_each_the_height_above_its_plane(tmp_path, run_cli):
    low, hi = write(tmp_path, two_tiles())
    res = run_cli("transfer", low, hi, "-o", tmp_path / "h.<UDIM>.exr", "--map", "height",
                  "--map", f"normal={tmp_path / 'n.<UDIM>.png'}", "--size", str(SIZE),
                  "--depth", "float", "--udim-tiles", "1001,1002", "--padding", "0", *REACH,
                  "-q")
    assert res.code == 0, res.err
    assert sorted(p.name for p in tmp_path.glob("[hn].*")) == [
        "h.1001.exr", "h.1002.exr", "n.1001.png", "n.1002.png"]
    for tile, x0 in ((1001, -1.0), (1002, 1.0)):
        h, _ = images.read_image(tmp_path / f"h.{tile}.exr")
        # 3e-4: the high grid's linear facets against the sine (0.1 apart: 1.2e-4)
        np.testing.assert_allclose(h[..., 0], height(*texel_xy(x0)), atol=3e-4)
        # the normal of the tilted plane: (-dz/dx, -dz/dy, 1), in tangent space (T = +x)
        n, _ = images.read_image(tmp_path / f"n.{tile}.png")
        x, y = texel_xy(x0)
        want = np.stack([np.full_like(x, -0.02), -0.01 * np.pi * np.cos(np.pi * y),
                         np.ones_like(x)], -1)
        want /= np.linalg.norm(want, axis=-1, keepdims=True)
        np.testing.assert_allclose(n[..., :3] * 2 - 1, want, atol=0.02)


def test_without_the_token_the_bake_is_the_whole_unit_square(tmp_path, run_cli):
    low, hi = write(tmp_path, two_tiles())
    args = ("--map", "height", "--size", str(SIZE), "--depth", "float", *REACH, "-q")
    assert run_cli("transfer", low, hi, "-o", tmp_path / "h.exr", *args).code == 0
    h, _ = images.read_image(tmp_path / "h.exr")
    np.testing.assert_allclose(h[..., 0], height(*texel_xy(-1.0)), atol=3e-4)


def test_tiles_are_refused_unless_they_match_the_uvs_and_the_names(tmp_path, run_cli):
    low, hi = write(tmp_path, two_tiles(tile_2=(0, 1)))      # UDIM 1011
    base = ("transfer", low, hi, "--map", "height", "--size", str(SIZE), *REACH, "-q")
    res = run_cli(*base, "-o", tmp_path / "h.<UDIM>.png", "--udim-tiles", "1001,1002")
    assert res.code == 4 and "UDIM tile 1011" in res.err and "low.obj" in res.err, res.err
    assert not list(tmp_path.glob("h.*"))
    res = run_cli(*base, "-o", tmp_path / "h.<UDIM>.png", "--udim-tiles", "1001,1011,1012")
    assert res.code == 4 and "no triangle lies in UDIM tile 1012" in res.err, res.err
    res = run_cli(*base, "-o", tmp_path / "h.<UDIM>.png")
    assert res.code == 2 and "--udim-tiles" in res.err, res.err
    res = run_cli(*base, "-o", tmp_path / "h.png", "--udim-tiles", "1001")
    assert res.code == 2 and "<UDIM>" in res.err, res.err
    res = run_cli(*base, "-o", tmp_path / "h.<UDIM>.png", "--udim-tiles", "1000")
    assert res.code == 2 and "out of range" in res.err, res.err
    res = run_cli(*base, "-o", tmp_path / "h.<UDIM>.png", "--udim-tiles", "1001,1011",
                  "--map", f"ao={tmp_path / 'ao.png'}")
    assert res.code == 2 and "ao.png needs <UDIM>" in res.err, res.err


def test_every_tile_is_a_file_of_the_product_for_plan_depfile_and_state(tmp_path, run_cli):
    write(tmp_path, two_tiles())
    recipe = tmp_path / "r.yaml"
    recipe.write_text(
        "version: 1\ninputs: {low: low.obj, high: high.obj}\nproducts:\n"
        "  maps:\n    op: transfer\n    low: low\n    high: high\n    map: height\n"
        f"    size: {SIZE}\n    max_front: 0.2\n    max_rear: 0.2\n"
        "    udim_tiles: 1001,1002\n    output: out/h.<UDIM>.png\n")
    out = tmp_path / "out"
    listed = run_cli("plan", recipe, "--files").out.split()   # bakery plan lists both tiles
    assert str(out / "h.1001.png") in listed and str(out / "h.1002.png") in listed
    declared = load_recipe(recipe).products["maps"].all_outputs
    assert [Path(p) for p in declared] == [out / "h.1001.png", out / "h.1002.png"]
    res = run_cli("bake", recipe, "--depfile", tmp_path / "d.d")
    assert res.code == 0, res.err
    assert sorted(p.name for p in out.iterdir()) == ["h.1001.png", "h.1002.png"]
    targets = (tmp_path / "d.d").read_text().split(":")[0].split()
    assert targets == [str(out / "h.1001.png"), str(out / "h.1002.png")]
    assert "up to date" in run_cli("plan", recipe).out
    (out / "h.1002.png").unlink()
    assert "(output missing)" in run_cli("plan", recipe).out


def test_a_tiled_bake_with_an_id_map_is_served_from_the_cache(tmp_path, run_cli):
    """Its report (each tile's figures and settings under ``tile_NNNN``, the id colours) is
    one the cache stores and serves: a fresh copy of the recipe restores every tile."""
    import shutil

    first = tmp_path / "first"
    first.mkdir()
    write(first, two_tiles())
    (first / "r.yaml").write_text(
        "version: 1\ninputs: {low: low.obj, high: high.obj}\nproducts:\n"
        "  maps:\n    op: transfer\n    low: low\n    high: high\n    map: height\n"
        f"    size: {SIZE}\n    max_front: 0.2\n    max_rear: 0.2\n"
        "    udim_tiles: [1001, 1002]\n    output: out/h.<UDIM>.png\n"
        "    id_output: out/id.<UDIM>.png\n")
    second = tmp_path / "second"
    shutil.copytree(first, second)
    cache = tmp_path / "cache"
    assert run_cli("bake", first / "r.yaml", "--cache", cache).code == 0
    res = run_cli("bake", second / "r.yaml", "--cache", cache)
    assert res.code == 0, res.err
    assert "from cache  maps" in res.err, res.err
    for name in ("h.1001.png", "h.1002.png", "id.1001.png", "id.1002.png"):
        assert (second / "out" / name).read_bytes() == (first / "out" / name).read_bytes()
