"""``bakery test``: goldens of multi-file outputs (a cube map's faces), and nothing left in
the temporary folder whatever the result."""

from __future__ import annotations

import shutil
import tempfile
import textwrap
from pathlib import Path

import pytest

from bakery.io import images

ROOT = Path(__file__).resolve().parents[1]
FACES = ("px", "nx", "py", "ny", "pz", "nz")

RECIPE = """\
    version: 1
    inputs: {sky: sky.exr, height: height.png}
    products:
      cube:
        op: cubemap
        latlong: sky
        size: 8
        output: out/sky.exr
        expect: {golden: goldens/sky.exr, max_log: 1.0e-3}
      n:
        op: normal
        height: height
        scale: 0.05
        output: out/n.png
        expect: {golden: goldens/n.png, max_deg: 0.5}
    """


@pytest.fixture
def own_tmpdir(tmp_path, monkeypatch):
    folder = tmp_path / "tmpdir"
    folder.mkdir()
    monkeypatch.setenv("TMPDIR", str(folder))
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def _project(folder: Path, cube: bool = True) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(ROOT / "recipes" / "demo" / "sky.exr", folder / "sky.exr")
    px = images.read_image(ROOT / "recipes" / "demo" / "height.png")[0][:64, :64]
    images.write_image(folder / "height.png", px, depth="uint16")
    path = folder / "r.yaml"
    text = textwrap.dedent(RECIPE)
    if not cube:
        text = text.split("  cube:")[0] + "  n:" + text.split("  n:")[1]
    path.write_text(text)
    return path


def test_update_goldens_of_a_cube_in_the_faces_layout_writes_one_golden_per_face(
        tmp_path, run_cli, own_tmpdir):
    path = _project(tmp_path / "p")
    res = run_cli("test", path, "--update-goldens")
    assert res.code == 0, res.out + res.err
    goldens = tmp_path / "p" / "goldens"
    assert sorted(p.name for p in goldens.iterdir()) == sorted(
        ["n.png"] + [f"sky_{f}.exr" for f in FACES])   # the products after it too
    res = run_cli("test", path)
    assert res.code == 0 and "2 passed, 0 failed" in res.out, res.out + res.err
    # each face is compared with its own golden
    px, _ = images.read_image(goldens / "sky_py.exr")
    images.write_image(goldens / "sky_py.exr", px * 4 + 1, depth="half")
    res = run_cli("test", path, "--diff-dir", tmp_path / "diffs")
    assert res.code == 7 and "FAIL" in res.out and "sky_py.exr:" in res.out, res.out
    assert "sky_px.exr:" not in res.out
    assert (tmp_path / "diffs" / "cube_py.diff.png").exists()
    assert list(own_tmpdir.iterdir()) == []


def test_a_failing_bakery_test_leaves_nothing_in_the_temporary_folder(tmp_path, run_cli,
                                                                       own_tmpdir):
    path = _project(tmp_path / "p", cube=False)
    assert run_cli("test", path, "--update-goldens").code == 0
    golden = tmp_path / "p" / "goldens" / "n.png"
    px, _ = images.read_image(golden)
    px[:8, :8] = [1.0, 0.5, 0.5]
    images.write_image(golden, px)
    res = run_cli("test", path)
    assert res.code == 7, res.out
    assert list(own_tmpdir.iterdir()) == []
    assert "--diff-dir" in res.out, res.out
    (tmp_path / "p" / "height.png").write_bytes(b"broken")   # a product that cannot bake
    res = run_cli("test", path)
    assert res.code == 7 and "not baked" in res.out, res.out
    _project(tmp_path / "p", cube=False)
    images.write_image(golden, px)
    res = run_cli("test", path, "--diff-dir", tmp_path / "diffs")
    assert res.code == 7 and "difference image" in res.out, res.out
    assert (tmp_path / "diffs" / "n.diff.png").exists()
    assert list(own_tmpdir.iterdir()) == []
