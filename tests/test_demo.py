"""The README's demo command works on the files the project ships."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

from bakery.io import images
from bakery.io.meshes import load_mesh

ROOT = Path(__file__).resolve().parents[1]


def test_demo_script_bakes_every_output(tmp_path):
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    res = subprocess.run(["bash", str(ROOT / "recipes" / "demo.sh"), str(tmp_path / "out")],
                         capture_output=True, text=True, env=env, check=False)
    assert res.returncode == 0, res.stderr
    out = tmp_path / "out"
    normal, _ = images.read_image(out / "normal.png")
    n = normal * 2 - 1
    assert np.allclose(np.linalg.norm(n, axis=-1), 1, atol=0.01)
    assert images.read_info(out / "sky.exr").width == 4 * 64
    assert (out / "preview.png").exists() and (out / "sky_latlong.exr").exists()
    assert load_mesh(out / "pebble_displaced.obj").n_faces > load_mesh(
        ROOT / "recipes" / "demo" / "pebble.obj").n_faces
    assert load_mesh(out / "pebble_unwrapped.obj").uvs is not None


def test_demo_inputs_are_reproducible(tmp_path):
    sys.path.insert(0, str(ROOT / "recipes"))
    try:
        import make_demo_inputs as mk
    finally:
        sys.path.pop(0)
    # the shipped file holds what the script makes (decoded pixels: the encoder's bytes may
    # change with its library version), and the script writes the same bytes twice
    for name in ("a.png", "b.png"):
        images.write_image(tmp_path / name, mk.height(), depth="uint16")
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
    made, _ = images.read_image(tmp_path / "a.png")
    shipped, info = images.read_image(ROOT / "recipes/demo/height.png")
    assert info.depth == "uint16"
    np.testing.assert_array_equal(made, shipped)


def test_readme_demo_recipe_bakes_and_is_then_up_to_date(tmp_path):
    shutil.copytree(ROOT / "recipes", tmp_path / "recipes",
                    ignore=shutil.ignore_patterns("out", "*.bakery-state.json"))
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}")
    cmd = ["bakery", "bake", str(tmp_path / "recipes" / "demo.yaml")]
    first = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    assert first.returncode == 0, first.stderr
    out = tmp_path / "recipes" / "out"
    for name in ("normal.png", "object_normal.png", "pebble_uv.obj", "pebble_displaced.glb",
                 "sky.exr", "sky_latlong.exr", "preview.png"):
        assert (out / name).exists(), name
    second = subprocess.run(cmd, capture_output=True, text=True, env=env, check=False)
    assert second.returncode == 0 and "ran" not in second.stderr.split()
    # everything the bakes left beside the recipe is ignored by git, and make clean removes it
    shipped = {p.relative_to(ROOT).as_posix() for p in (ROOT / "recipes").rglob("*")
               if p.is_file() and "out" not in p.relative_to(ROOT / "recipes").parts
               and ".bakery-state.json" not in p.name}
    made = sorted(f"recipes/{p.relative_to(tmp_path / 'recipes').as_posix()}"
                  for p in (tmp_path / "recipes").rglob("*") if p.is_file())
    made = [p for p in made if p not in shipped]
    assert "recipes/.demo.yaml.bakery-state.json.lock" in made
    if shutil.which("git") and (ROOT / ".git").exists():
        res = subprocess.run(["git", "-C", str(ROOT), "check-ignore", "--no-index", "--stdin"],
                             input="\n".join(made), capture_output=True, text=True, check=False)
        assert sorted(res.stdout.split()) == made, set(made) - set(res.stdout.split())
    if shutil.which("make"):
        res = subprocess.run(["make", "-C", str(tmp_path / "recipes"), "clean"],
                             capture_output=True, text=True, check=False)
        assert res.returncode == 0, res.stderr
        left = {f"recipes/{p.relative_to(tmp_path / 'recipes').as_posix()}"
                for p in (tmp_path / "recipes").rglob("*") if p.is_file()}
        assert left <= shipped, left - shipped
