"""The README's demo command works on the files the project ships."""

from __future__ import annotations

import os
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
    images.write_image(tmp_path / "height.png", mk.height(), depth="uint16")
    assert (tmp_path / "height.png").read_bytes() == (ROOT / "recipes/demo/height.png").read_bytes()
