"""bakery transfer bakes a map a band of rows at a time (film and hero sizes in bounded
memory): the band size changes no byte of any map, and a band's raster is the whole map's
raster in those rows."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest
from test_transfer_groups import REACH, _scene
from test_transfer_samples import _chart_sphere
from test_transfer_udim import two_tiles
from test_transfer_udim import write as write_udim

from bakery.bakes import transfer as transfer_bake
from bakery.io.meshes import save_mesh
from bakery.ops import raster

pytest.importorskip("embreex")

DEMO = Path(__file__).resolve().parents[1] / "recipes" / "demo"


def _digests(folder: Path) -> dict:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())
            if p.suffix in (".png", ".exr")}


def _bakes(run_cli, root: Path) -> dict:
    """The bakes whose bytes the bands must not change, each into its own folder of
    ``root``: the pebble with every map the projection serves, with a cage and adjacent
    margins; a chart inside the map at 9 sub-samples with AO (edge texels, the
    nearest-point rule across band edges, hemisphere seeds); two bake groups at 4
    sub-samples; two UDIM tiles."""
    root.mkdir()
    sphere = root / "sphere.obj"
    save_mesh(sphere, _chart_sphere())
    g = root / "groups"
    g.mkdir()
    _scene(g)
    u = root / "udim"
    u.mkdir()
    ulow, uhigh = write_udim(u, two_tiles())
    out = root / "out"
    out.mkdir()
    maps = [f"{m}={out / f'p_{m}.png'}" for m in ("object-normal", "ao", "bent-normal",
                                                   "curvature", "position", "ray-fail",
                                                   "cavity", "id")]
    runs = [
        [DEMO / "pebble.obj", DEMO / "pebble_high.ply", "-o", out / "p.png", "--size", "40",
         *[a for m in maps for a in ("--map", m)], "--map", f"height={out / 'p_h.exr'}",
         "--map", f"thickness={out / 'p_t.exr'}", "--ao-rays", "4", "--thickness-rays", "2",
         "--cage-offset", "0.01", "--margin-mode", "adjacent",
         "--padding", "3", "--mips"],
        [sphere, DEMO / "pebble_high.ply", "-o", out / "s.exr", "--map", "object-normal",
         "--size", "24", "--samples", "9", "--max-front", "0.5", "--max-rear", "0.5",
         "--map", f"ray-fail={out / 's_rf.png'}", "--map", f"ao={out / 's_ao.png'}",
         "--ao-rays", "2"],
        [g / "low.obj", g / "high.obj", "-o", out / "g.exr", "--map", "height", "--map",
         f"normal={out / 'g_n.png'}", "--size", "20", "--max-front", REACH, "--max-rear", REACH,
         "--match", "suffix", "--samples", "4"],
        [ulow, uhigh, "-o", out / "u.<UDIM>.exr", "--map", "height", "--size", "16",
         "--udim-tiles", "1001,1002", "--max-front", "0.2", "--max-rear", "0.2"],
    ]
    for args in runs:
        res = run_cli("transfer", *args, "-q")
        assert res.code == 0, res.err
    return _digests(out)


def test_the_band_size_changes_no_byte_of_any_map(tmp_path, run_cli, monkeypatch):
    whole = _bakes(run_cli, tmp_path / "whole")
    monkeypatch.setattr(transfer_bake, "TILE_TEXELS", 50)     # one to three rows a band
    banded = _bakes(run_cli, tmp_path / "banded")
    assert len(whole) >= 20
    assert banded == whole


def test_bands_are_whole_rows_of_about_the_tile_size():
    assert transfer_bake._bands(64, 10) == [range(10)]
    rows = transfer_bake.TILE_TEXELS // 8192
    bands = transfer_bake._bands(8192, 8192)
    assert bands[0] == range(rows) and bands[-1].stop == 8192
    assert sum(len(b) for b in bands) == 8192
    assert transfer_bake._bands(3 * transfer_bake.TILE_TEXELS, 2) == [range(1), range(1, 2)]


def test_a_bands_raster_is_the_whole_maps_raster_in_those_rows():
    low = _chart_sphere()
    whole = raster.rasterize(low.uvs, low.faces, 37, 29)
    for rows in (range(5), range(11, 12), range(20, 29)):
        band = raster.rasterize(low.uvs, low.faces, 37, 29, rows=rows)
        assert (band.row0, band.map_height) == (rows.start, 29)
        np.testing.assert_array_equal(band.triangle, whole.triangle[rows.start:rows.stop])
        np.testing.assert_array_equal(band.bary, whole.bary[rows.start:rows.stop])
        np.testing.assert_array_equal(band.kind, whole.kind[rows.start:rows.stop])
    # the nearest-point rule of a band's texels: the whole map's, at the same texels
    flat = np.flatnonzero(whole.coverage[11:12].ravel())
    band = raster.rasterize(low.uvs, low.faces, 37, 29, rows=range(10, 13))
    got = raster.nearest_points(band, low.uvs, low.faces, flat + 37)
    want = raster.nearest_points(whole, low.uvs, low.faces, flat + 11 * 37)
    np.testing.assert_array_equal(got[0], want[0])
    np.testing.assert_array_equal(got[1], want[1])
