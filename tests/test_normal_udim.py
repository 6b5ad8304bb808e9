"""``normal --space object`` and ``object-to-tangent`` over UDIM tiles, and ``udim_tiles``
as a recipe list: one image per tile of ``udim_tiles``, each the bake of the triangles in
that tile with their UVs shifted into the unit square; object-to-tangent reads one object
map per tile (``object.<UDIM>.exr`` -> ``tangent.<UDIM>.png``)."""

from __future__ import annotations

import numpy as np
import pytest

from bakery.io import images
from bakery.io.meshes import Mesh, save_mesh
from bakery.recipe import load_recipe
from bakery.registry import OPS, ParamError

SIZE = 16
COLUMNS, ROWS = 24, 16       # the band's quads per tile (7.5 degrees of longitude each)
LAT = np.radians(60.0)       # the band spans latitudes -60 .. 60 degrees
#: tangent-space normals the object maps of the two tiles are made from
TANGENT = {1001: (0.3, -0.2, 1.0), 1002: (-0.25, 0.35, 1.0)}


def point(lon, lat):
    """The unit sphere's point (its normal) at longitude ``lon``, latitude ``lat``."""
    return np.stack([np.cos(lat) * np.cos(lon), np.sin(lat), np.cos(lat) * np.sin(lon)], -1)


def band() -> Mesh:
    """A band of the unit sphere (latitudes -60 .. 60 degrees) over two UDIM tiles: the half
    at longitudes 0 .. 180 degrees on UVs [0, 1]^2 (tile 1001), the other half on u 1 .. 2
    (tile 1002); u = longitude / 180 degrees, v from -60 to 60 degrees of latitude. The
    vertices at 180 degrees (u = 1) are shared by both tiles."""
    i, j = np.meshgrid(np.arange(2 * COLUMNS + 1), np.arange(ROWS + 1), indexing="ij")
    u, v = i.ravel() / COLUMNS, j.ravel() / ROWS
    positions = point(np.pi * u, LAT * (2 * v - 1))
    def k(a, b):                                 # the vertex of (column, row)
        return a * (ROWS + 1) + b

    faces = [f for a in range(2 * COLUMNS) for b in range(ROWS)
             for f in ((k(a, b), k(a, b + 1), k(a + 1, b)),
                       (k(a + 1, b), k(a, b + 1), k(a + 1, b + 1)))]
    return Mesh(positions, np.asarray(faces, np.int64), np.stack([u, v], -1), positions,
                "band")


def texels(tile: int):
    """Longitude and latitude of the texel centres of ``tile``'s image (row 0 at the top)."""
    c = (np.arange(SIZE) + 0.5) / SIZE
    u, v = np.meshgrid(c, c[::-1])
    return np.pi * (u + (tile - 1001)), LAT * (2 * v - 1)


def frame(tile: int):
    """The analytic tangent frame at ``tile``'s texels: T along +u (east), B along +v
    (north), N outward."""
    lon, lat = texels(tile)
    t = np.stack([-np.sin(lon), np.zeros_like(lon), np.cos(lon)], -1)
    b = np.stack([-np.sin(lat) * np.cos(lon), np.cos(lat), -np.sin(lat) * np.sin(lon)], -1)
    return t, b, point(lon, lat)


def angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1.0, 1.0)))


@pytest.fixture
def mesh(tmp_path):
    save_mesh(tmp_path / "band.obj", band())
    return tmp_path / "band.obj"


def test_object_normals_of_two_tiles_are_the_sphere_normals_of_each(tmp_path, mesh, run_cli):
    res = run_cli("normal", "--space", "object", "--mesh", mesh, "-o", tmp_path / "n.<UDIM>.exr",
                  "--coverage", tmp_path / "c.<UDIM>.png", "--size", str(SIZE), "--depth",
                  "float", "--udim-tiles", "1001,1002", "--padding", "0", "-q")
    assert res.code == 0, res.err
    assert sorted(p.name for p in tmp_path.glob("[nc].*")) == [
        "c.1001.png", "c.1002.png", "n.1001.exr", "n.1002.exr"]
    for tile in (1001, 1002):
        n, _ = images.read_image(tmp_path / f"n.{tile}.exr")
        # 0.2 degrees: the vertex normals interpolated over the facets (measured 0.11)
        assert angle_deg(n[..., :3], point(*texels(tile))).max() < 0.2, tile
        cov, _ = images.read_image(tmp_path / f"c.{tile}.png")
        assert cov.min() == 1.0              # each half of the band fills its tile


def test_object_to_tangent_reads_one_object_map_per_tile(tmp_path, mesh, run_cli):
    for tile, ts in TANGENT.items():
        t, b, n = frame(tile)
        want = np.asarray(ts) / np.linalg.norm(ts)
        obj = want[0] * t + want[1] * b + want[2] * n
        images.write_image(tmp_path / f"obj.{tile}.exr", obj.astype(np.float32), depth="float")
    res = run_cli("object-to-tangent", tmp_path / "obj.<UDIM>.exr", "--mesh", mesh, "-o",
                  tmp_path / "ts.<UDIM>.exr", "--depth", "float", "--udim-tiles", "1001,1002",
                  "-q")
    assert res.code == 0, res.err
    for tile, ts in TANGENT.items():
        got, _ = images.read_image(tmp_path / f"ts.{tile}.exr")
        # 0.3 degrees: MikkTSpace's frames of the 15-degree facets against the sphere's
        # (measured 0.17)
        # 0.6 degrees: MikkTSpace's frames of the facets against the sphere's (measured
        # 0.38 and 0.42; 1.8 and 2.0 with facets twice as wide)
        want = np.broadcast_to(ts, got[..., :3].shape)
        assert angle_deg(got[..., :3], want).max() < 0.6, tile
    # and back: normal --space object of each tile's tangent map is its object map
    res = run_cli("normal", "--space", "object", "--mesh", mesh, "--tangent-map",
                  tmp_path / "ts.<UDIM>.exr", "-o", tmp_path / "back.<UDIM>.exr", "--depth",
                  "float", "--udim-tiles", "1001,1002", "--padding", "0", "-q")
    assert res.code == 0, res.err
    for tile in TANGENT:
        back, _ = images.read_image(tmp_path / f"back.{tile}.exr")
        obj, _ = images.read_image(tmp_path / f"obj.{tile}.exr")
        # the same frames both ways: 0.05 degrees (measured 0.02)
        assert angle_deg(back[..., :3], obj[..., :3]).max() < 0.05, tile


def test_a_missing_tile_or_token_is_refused_before_any_tile_is_written(tmp_path, mesh,
                                                                        run_cli):
    images.write_image(tmp_path / "obj.1001.exr", np.zeros((4, 4, 3), np.float32) + 0.5)
    base = ("object-to-tangent", "--mesh", mesh, "-o", tmp_path / "ts.<UDIM>.png", "-q")
    res = run_cli(*base, tmp_path / "obj.<UDIM>.exr", "--udim-tiles", "1001,1002")
    assert res.code == 4 and "obj.1002.exr" in res.err and "tile 1002" in res.err, res.err
    assert not list(tmp_path.glob("ts.*"))
    res = run_cli(*base, tmp_path / "obj.1001.exr", "--udim-tiles", "1001,1002")
    assert res.code == 2 and "OBJECT_MAP" in res.err and "<UDIM>" in res.err, res.err
    res = run_cli(*base, tmp_path / "obj.<UDIM>.exr")
    assert res.code == 2 and "--udim-tiles" in res.err, res.err
    res = run_cli("object-to-tangent", tmp_path / "obj.<UDIM>.exr", "--mesh", mesh, "-o",
                  tmp_path / "ts.png", "--udim-tiles", "1001", "-q")
    assert res.code == 2 and "ts.png needs <UDIM>" in res.err, res.err
    res = run_cli("normal", "--space", "object", "--mesh", mesh, "-o", tmp_path / "n.<UDIM>.png",
                  "--coverage", tmp_path / "c.png", "--udim-tiles", "1001,1002", "-q")
    assert res.code == 2 and "c.png needs <UDIM>" in res.err, res.err
    res = run_cli("normal", "--space", "object", "--mesh", mesh, "-o", tmp_path / "n.<UDIM>.png",
                  "--udim-tiles", "1001", "-q")
    assert res.code == 4 and "UDIM tile 1002" in res.err, res.err
    assert not list(tmp_path.glob("n.*"))


RECIPE = """version: 1
inputs: {band: band.obj, tiles: maps/obj.<UDIM>.exr}
products:
  object:
    op: normal_object
    mesh: band
    size: 8
    depth: float
    udim_tiles: %s
    output: out/obj.<UDIM>.exr
  tangent:
    op: object_to_tangent
    object_map: object
    mesh: band
    udim_tiles: [1001, 1002]
    output: out/ts.<UDIM>.png
  from_files:
    op: object_to_tangent
    object_map: tiles
    mesh: band
    udim_tiles: 1001,1002
    output: out/files.<UDIM>.png
"""


def test_a_recipe_lists_and_reads_every_tile(tmp_path, mesh, run_cli):
    recipe = tmp_path / "r.yaml"
    recipe.write_text(RECIPE % "[1002, 1001]")
    (tmp_path / "maps").mkdir()
    for tile in (1001, 1002):
        images.write_image(tmp_path / "maps" / f"obj.{tile}.exr",
                           np.tile(point(*texels(tile))[:8:2, :8:2], (1, 1, 1))
                           .astype(np.float32), depth="float")
    out = tmp_path / "out"
    listed = run_cli("plan", recipe, "--files").out.split()
    for stem in ("obj", "ts", "files"):
        ext = "exr" if stem == "obj" else "png"
        assert str(out / f"{stem}.1001.{ext}") in listed, stem
        assert str(out / f"{stem}.1002.{ext}") in listed, stem
    products = load_recipe(recipe).products
    assert products["object"].params["udim_tiles"] == "1002,1001"
    assert [p.name for p in products["tangent"].all_outputs] == ["ts.1001.png", "ts.1002.png"]
    res = run_cli("bake", recipe, "--depfile", tmp_path / "d.d", "-q")
    assert res.code == 0, res.err
    assert sorted(p.name for p in out.iterdir()) == [
        "files.1001.png", "files.1002.png", "obj.1001.exr", "obj.1002.exr", "ts.1001.png",
        "ts.1002.png"]
    read = (tmp_path / "d.d").read_text().split(":", 1)[1].split()
    for tile in (1001, 1002):              # each tile's input file is a dependency
        assert str((tmp_path / "maps" / f"obj.{tile}.exr").resolve()) in read
        assert str((out / f"obj.{tile}.exr").resolve()) in read
    assert "up to date" in run_cli("plan", recipe).out
    images.write_image(tmp_path / "maps" / "obj.1002.exr",          # a tile's input changes
                       np.tile([0.0, 0.0, 1.0], (4, 4, 1)).astype(np.float32), depth="float")
    plan = run_cli("plan", recipe).out
    assert "from_files" in plan and "input changed" in plan, plan
    (tmp_path / "maps" / "obj.1002.exr").unlink()
    res = run_cli("plan", recipe)
    assert res.code == 4 and "obj.1002.exr" in res.err, res.err


@pytest.mark.parametrize("tiles, said", [
    ("['1001', '1002']", "must list whole numbers, not str ('1001')"),
    ("[999, 1001]", "UDIM tile 999 is out of range"),
    ("[]", "an empty list"),
    ("[true]", "not bool"),
])
def test_a_bad_tile_list_is_refused_naming_the_line(tmp_path, mesh, run_cli, tiles, said):
    recipe = tmp_path / "r.yaml"
    recipe.write_text(RECIPE % tiles)
    res = run_cli("plan", recipe)
    assert res.code == 3 and said in res.err, res.err
    assert "r.yaml:9" in res.err and "object" in res.err, res.err


def test_every_op_with_udim_tiles_takes_the_list_form():
    for name in ("transfer", "normal_object", "object_to_tangent"):
        assert OPS[name].parameters(udim_tiles=[1002, 1001]).udim_tiles == "1002,1001"
        with pytest.raises(ParamError, match="whole numbers"):
            OPS[name].parameters(udim_tiles=[1001.0])
