"""``--html DIR`` of ``bakery bake`` and ``bakery test``: the page names only images it wrote,
each under the product it shows, at most 256 texels a side; a failing golden shows its
expected, actual and difference images with the metric and threshold; the folder never
lands on a recipe's files."""

from __future__ import annotations

import shutil
import textwrap
from html.parser import HTMLParser
from pathlib import Path

import numpy as np

from bakery.io import images
from bakery.io.html_report import THUMB_SIDE, thumbnail

ROOT = Path(__file__).resolve().parents[1]

RECIPE = """\
    version: 1
    inputs: {sky: sky.exr, height: height.png, pebble: pebble.obj}
    products:
      n:
        op: normal
        height: height
        scale: 0.05
        mips: true
        output: out/n<&>.png
        expect: {golden: goldens/n.png, max_deg: 0.5}
      cube:
        op: cubemap
        latlong: sky
        size: 8
        output: out/sky.exr
      strip:
        op: cubemap
        latlong: sky
        size: 8
        layout: strip
        output: out/sky_strip.exr
        expect: {golden: goldens/sky_strip.exr, max_log: 1.0e-3}
      engine:
        op: cubemap
        latlong: sky
        size: 8
        format: bc6h
        output: out/sky.ktx2
      uv:
        op: unwrap
        mesh: pebble
        resolution: 64
        preview: out/uv.png
        output: out/uv.obj
    """


class _Page(HTMLParser):
    """The page's images: (their section's product, the image's attributes)."""

    def __init__(self):
        super().__init__()
        self.section: str | None = None
        self.images: list[tuple[str | None, dict]] = []
        self.text: dict[str, str] = {}

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "section":
            self.section = attrs.get("data-product")
        elif tag == "img":
            self.images.append((self.section, attrs))

    def handle_endtag(self, tag):
        if tag == "section":
            self.section = None

    def handle_data(self, data):
        if self.section is not None:
            self.text[self.section] = self.text.get(self.section, "") + data


def _parse(folder: Path) -> _Page:
    page = _Page()
    page.feed((folder / "index.html").read_text(encoding="utf-8"))
    return page


def _project(folder: Path) -> Path:
    folder.mkdir(parents=True)
    shutil.copy(ROOT / "recipes" / "demo" / "sky.exr", folder / "sky.exr")
    shutil.copy(ROOT / "recipes" / "demo" / "pebble.obj", folder / "pebble.obj")
    px = images.read_image(ROOT / "recipes" / "demo" / "height.png")[0][:64, :64]
    images.write_image(folder / "height.png", px, depth="uint16")
    path = folder / "r.yaml"
    path.write_text(textwrap.dedent(RECIPE))
    return path


def _check_images(folder: Path, page: _Page) -> None:
    """Every image the page names is a file of ``folder``, within its product's section, of
    the size the page gives and at most THUMB_SIDE a side."""
    assert page.images
    for section, attrs in page.images:
        assert section is not None and attrs["data-product"] == section, attrs
        file = folder / attrs["src"]
        assert file.parent == folder and file.is_file(), attrs
        px, _ = images.read_image(file)
        assert (int(attrs["height"]), int(attrs["width"])) == px.shape[:2], attrs
        assert max(px.shape[:2]) <= THUMB_SIDE


def test_bake_html_draws_each_output_of_each_product(tmp_path, run_cli):
    recipe = _project(tmp_path / "p")
    report = tmp_path / "report"
    res = run_cli("bake", recipe, "--html", report, "-q")
    assert res.code == 0, res.err
    page = _parse(report)
    _check_images(report, page)
    drawn = {(s, a["data-role"]): a for s, a in page.images}
    assert set(drawn) == {("n", "output"), ("cube", "output"), ("strip", "output"),
                          ("engine", "output"), ("uv", "output"), ("uv", "preview")}
    assert drawn[("n", "output")]["data-file"].endswith("out/n<&>.png")   # escaped, read back
    for cube in ("cube", "strip", "engine"):   # cube maps as a horizontal cross, 4 x 3 faces
        attrs = drawn[(cube, "output")]
        assert (int(attrs["width"]), int(attrs["height"])) == (32, 24), attrs
    assert "exposure" in page.text["cube"] and "Reinhard" in page.text["cube"]
    assert "UV layout" in page.text["uv"]
    assert "stage times" in page.text["n"]
    assert len(list(report.glob("*.png"))) == len(page.images)
    res = run_cli("bake", recipe, "n", "--html", report, "-q")   # only n: earlier images go
    assert res.code == 0, res.err
    page = _parse(report)
    _check_images(report, page)
    assert len(list(report.glob("*.png"))) == len(page.images)


def test_test_html_shows_a_failing_golden_expected_actual_and_difference(tmp_path, run_cli):
    recipe = _project(tmp_path / "p")
    assert run_cli("test", recipe, "--update-goldens").code == 0
    golden = tmp_path / "p" / "goldens" / "n.png"
    px, _ = images.read_image(golden)
    px[:8, :8] = [1.0, 0.5, 0.5]
    images.write_image(golden, px)
    report = tmp_path / "report"
    res = run_cli("test", recipe, "--html", report)
    assert res.code == 7 and "1 failed" in res.out, res.out + res.err
    page = _parse(report)
    _check_images(report, page)
    roles = [a["data-role"] for s, a in page.images if s == "n"]
    assert roles == ["output", "expected", "actual", "difference"], roles
    assert "max_deg" in page.text["n"] and "angle" in page.text["n"]
    assert "threshold max_deg = 0.5" in page.text["n"]
    assert not any(a["data-role"] == "difference" for s, a in page.images if s == "strip")
    assert "PASS" in page.text["strip"]


def test_html_folder_holding_a_recipe_file_is_refused_before_baking(tmp_path, run_cli):
    recipe = _project(tmp_path / "p")
    res = run_cli("bake", recipe, "--html", tmp_path / "p")
    assert res.code == 2 and "--html" in res.err, res.err
    assert not (tmp_path / "p" / "out").exists()
    res = run_cli("bake", recipe, "--html", tmp_path / "p" / "out")   # holds outputs
    assert res.code == 2 and "output of product" in res.err, res.err
    (tmp_path / "file").write_text("x")
    res = run_cli("bake", recipe, "--html", tmp_path / "file")
    assert res.code == 2, res.err
    res = run_cli("test", recipe, "--html", tmp_path / "p" / "goldens")
    assert res.code == 2 and "golden" in res.err, res.err
    res = run_cli("bake", recipe, "--html", tmp_path / "file" / "sub")   # under a file
    assert res.code == 2 and "cannot be made under" in res.err, res.err
    assert not (tmp_path / "p" / "out").exists()


def test_thumbnail_shrinks_and_tone_maps(tmp_path):
    path = tmp_path / "big.exr"
    images.write_image(path, np.full((600, 300, 3), 3.0, np.float32), depth="half")
    pic, how = thumbnail(path, "radiance")
    assert pic.shape == (200, 100, 3) and pic.dtype == np.uint8
    assert "Reinhard" in how
    assert abs(int(pic[0, 0, 0]) - round(255 * (1.055 * 0.75 ** (1 / 2.4) - 0.055))) <= 1
