"""Progress on a terminal only: bars for transfer rays, ibl mips and recipe batches, the
one-time kernel-compile notice, and nothing when stderr is not a terminal or with -q."""

from __future__ import annotations

import io
import json
import os
import re
import select
import subprocess
import sys
from pathlib import Path

import pytest
from support import run_subprocess, uv_sphere

from bakery.io.meshes import save_mesh

DEMO = Path(__file__).resolve().parents[1] / "recipes" / "demo"


def _on_pty(args, cwd=None, env=None) -> tuple[int, str]:
    """``python -m bakery ARGS`` with stderr on a pseudo-terminal (stdout piped): the exit
    code and what the terminal showed."""
    master, slave = os.openpty()
    proc = subprocess.Popen([sys.executable, "-m", "bakery", *map(str, args)], cwd=cwd,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=slave,
                            env=dict(os.environ, **(env or {})))
    os.close(slave)
    shown = b""
    while True:
        if not select.select([master], [], [], 600)[0]:     # a hang, not a slow machine
            proc.kill()
            break
        try:
            chunk = os.read(master, 65536)
        except OSError:          # the child closed the terminal
            break
        if not chunk:
            break
        shown += chunk
    os.close(master)
    proc.stdout.read()
    proc.stdout.close()
    return proc.wait(timeout=600), shown.decode(errors="replace")


@pytest.fixture
def meshes(tmp_path):
    low, high = tmp_path / "low.obj", tmp_path / "high.obj"
    save_mesh(low, uv_sphere(24, 12))
    save_mesh(high, uv_sphere(48, 24, radius=1.01))
    return low, high


def _transfer(meshes, tmp_path, *extra):
    low, high = meshes
    return ["transfer", low, high, "-o", tmp_path / "n.png", "--map",
            f"ao={tmp_path / 'ao.png'}", "--ao-rays", "8", "--size", "64", *extra]


def test_transfer_on_a_terminal_shows_rays_done_of_total(meshes, tmp_path):
    code, shown = _on_pty(_transfer(meshes, tmp_path))
    assert code == 0, shown
    bars = re.findall(r"bakery: transfer rays .*?(\d+)/(\d+)", shown)
    assert len(bars) > 1, shown
    done, total = bars[-1]
    assert done == total and int(total) > 0


def test_transfer_with_stderr_to_a_pipe_or_quiet_shows_no_progress(meshes, tmp_path):
    report = tmp_path / "r.json"
    res = run_subprocess("-m", "bakery", *map(str, _transfer(meshes, tmp_path, "--report",
                                                             report)))
    assert res.returncode == 0, res.stderr
    assert "transfer rays" not in res.stderr and "\r" not in res.stderr
    assert "transfer: wrote" in res.stderr          # the summary still is
    # the stage names say what they measure (the suite's kernels are in the cache by now,
    # or this run compiled them)
    timings = json.loads(report.read_text())["timings"]
    assert "numba compile" not in timings
    assert {"kernel cache load", "kernel compile"} & set(timings), timings
    code, shown = _on_pty(_transfer(meshes, tmp_path, "-q"))
    assert code == 0 and shown == "", shown


def test_ibl_on_a_terminal_shows_its_mips(tmp_path):
    code, shown = _on_pty(["ibl", DEMO / "sky.exr", "-o", tmp_path / "s.ktx2", "--size", "16"])
    assert code == 0, shown
    assert "bakery: ibl mips" in shown and "5/5" in shown, shown


def test_a_recipe_run_on_a_terminal_counts_the_products_done(tmp_path):
    import numpy as np

    from bakery.io import images

    for i in range(3):
        images.write_image(tmp_path / f"h{i}.png", np.full((8, 8, 1), i / 4, np.float32),
                           depth="uint16")
    (tmp_path / "r.yaml").write_text(
        "version: 1\nproducts:\n  n:\n    op: normal\n    for_each: {glob: 'h*.png'}\n"
        "    height: '{item}'\n    output: out/{stem}_n.png\n")
    code, shown = _on_pty(["bake", tmp_path / "r.yaml"])
    assert code == 0, shown
    assert "[0/3 done]" in shown and "[2/3 done, about" in shown, shown
    res = run_subprocess("-m", "bakery", "bake", "--force", str(tmp_path / "r.yaml"))
    assert res.returncode == 0 and "done" not in res.stderr and "baking" not in res.stderr


def test_help_imports_no_progress():
    code = ("import sys; from bakery.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print([m for m in ('bakery.progress', 'click._termui_impl') if m in sys.modules])")
    res = run_subprocess("-c", code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "[]"


# ----------------------------------------------------------------------------- kernel cache

def test_a_kernel_is_cached_once_compiled_and_not_before(tmp_path):
    """:func:`bakery.ops.jit.cached` reads numba's index files: an empty cache folder says
    not cached; after one call, a fresh process finds the kernel there."""
    (tmp_path / "tiny_kernel.py").write_text(
        "from numba import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    probe = ("import sys; sys.path.insert(0, sys.argv[1]); import tiny_kernel\n"
             "from bakery.ops import jit\n"
             "print(jit.cached(tiny_kernel.twice)); tiny_kernel.twice(1.0)\n"
             "print(jit.cached(tiny_kernel.twice))\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"))
    first = subprocess.run([sys.executable, "-c", probe, str(tmp_path)], env=env,
                           capture_output=True, text=True, check=False, timeout=600)
    assert first.returncode == 0, first.stderr
    assert first.stdout.split() == ["False", "True"]
    again = subprocess.run([sys.executable, "-c", probe, str(tmp_path)], env=env,
                           capture_output=True, text=True, check=False, timeout=600)
    assert again.stdout.split() == ["True", "True"]


def test_every_mesh_ibl_and_cube_kernel_counts_as_not_cached_in_an_empty_cache(tmp_path):
    probe = ("from bakery.ops import ibl, raster, tangents\n"
             "from bakery.ops.cube import from_latlong, sampler\n"
             "print(raster.kernels_cached(), tangents.kernels_cached(), ibl.kernels_cached(),"
             " from_latlong.kernels_cached(), sampler.kernels_cached())")
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         env=dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path)), check=False,
                         timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["False"] * 5


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


class _Kernels:
    def __init__(self, cached: bool) -> None:
        self.cached, self.compiled = cached, 0

    def kernels_cached(self) -> bool:
        return self.cached

    def compile_kernels(self) -> float:
        self.compiled += 1
        return 0.25


@pytest.mark.parametrize("cached", [False, True])
def test_the_compile_notice_comes_once_and_only_for_an_empty_cache(monkeypatch, cached):
    from bakery import progress
    from bakery.bakes import common
    from bakery.report import Report

    monkeypatch.setattr(common, "_ANNOUNCED", set())
    terminal, report, kernels = _Terminal(), Report("test"), _Kernels(cached)
    with progress.shown(True, terminal):
        common.load_kernels(report, kernels)
        common.load_kernels(report, kernels)
    notice = ("bakery: compiling the mesh kernels once (about 15-60 s on 2 cores); later "
              "runs load them from the cache\n")
    assert terminal.getvalue() == ("" if cached else notice)
    stage = "kernel cache load" if cached else "kernel compile"
    assert report.timings == {stage: 0.5} and kernels.compiled == 2
    quiet = _Terminal()
    monkeypatch.setattr(common, "_ANNOUNCED", set())
    with progress.shown(False, quiet):       # -q
        common.load_kernels(Report("test"), _Kernels(False))
    assert quiet.getvalue() == ""
