"""Benchmark of a build pipeline: a Makefile of per-file rules run with ``make -j N``, every
command in its own process (``BAKERY_WORKER=off``) against the same commands served by the
resident worker, and single commands as a user types them, cold and with the worker warm.

* The Makefile: 160 tangent-space normal maps from 256^2 16-bit heights, 20 object-space
  normal maps (256^2, a 1,800-triangle UV sphere), 20 cube maps (64^2 faces from 256 x 128
  lat-long panoramas): 200 rules, each one ``bakery`` command.
* Three runs of it from clean: worker off (the baseline); worker on from none running (the
  first commands start it and run in their own process meanwhile, as on a user's first
  build); worker on and warm (a second build). Outputs of every run are compared byte for
  byte with the baseline's.
* Single commands, fresh as a user runs them: object-space 2048^2 from 100,352 triangles
  (aim: 1.5 s warm), a normal map from a 4096^2 16-bit PNG (against the plain numpy +
  OpenImageIO script of ``bench normals``: aim 0.25x), and a 4096 x 2048 ``.hdr`` to six
  1024^2 faces, bilinear and area (against cmft's plain conversion, where cmft is on PATH
  or ``BAKERY_CMFT``: aims 1x and 2x), each with the worker off and warm (wall time of the
  whole command).

Times are wall clock of the whole ``make`` or command; the ratio is against the worker-off
run measured in the same call.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bakery.bench.common import write_json

#: Rules of each kind in the Makefile.
NORMALS, OBJECTS, CUBES = 160, 20, 20


def _bakery_command() -> str:
    """How the Makefile calls bakery: the ``bakery`` script beside this interpreter, as an
    installed console script is called."""
    script = Path(sys.executable).parent / "bakery"
    return str(script) if script.is_file() else f"{sys.executable} -m bakery"


def _inputs(folder: Path) -> None:
    from bakery.bench.mesh import uv_sphere
    from bakery.io.images import write_image
    from bakery.io.meshes import Mesh, save_mesh

    y, x = np.mgrid[0:256, 0:256].astype(np.float32) / 256.0
    for i in range(NORMALS + OBJECTS):
        fu, fv = 1 + i % 7, 1 + (i // 7) % 5
        h = 0.5 + 0.25 * np.sin(2 * np.pi * fu * x) * np.cos(2 * np.pi * fv * y)
        write_image(folder / f"h{i}.png", h.astype(np.float32), depth="uint16")
    p, f, uv, n = uv_sphere(32, 30)
    save_mesh(folder / "sphere.obj", Mesh(p, f, uv, n, "sphere"))
    v, u = np.mgrid[0:128, 0:256].astype(np.float32)
    for i in range(CUBES):
        sky = np.stack([u / 256.0, v / 128.0, np.full_like(u, (i + 1) / CUBES)], -1)
        sky[10:14, (12 * i) % 256:(12 * i) % 256 + 4] = 50.0   # a sun
        write_image(folder / f"sky{i}.exr", sky.astype(np.float32), depth="float")


def _makefile(folder: Path) -> int:
    bakery = _bakery_command()
    targets, rules = [], []
    for i in range(NORMALS):
        targets.append(f"out/n{i}.png")
        rules.append(f"out/n{i}.png: h{i}.png\n\t$(BAKERY) normal h{i}.png -o $@ --scale 2 "
                     "--border wrap -q\n")
    for k in range(OBJECTS):
        i = NORMALS + k
        targets.append(f"out/o{k}.png")
        rules.append(f"out/o{k}.png: sphere.obj h{i}.png\n\t$(BAKERY) normal --space object "
                     f"--mesh sphere.obj h{i}.png -o $@ --size 256 -q\n")
    for i in range(CUBES):
        targets.append(f"out/c{i}.exr")
        rules.append(f"out/c{i}.exr: sky{i}.exr\n\t$(BAKERY) cubemap sky{i}.exr -o $@ "
                     "--size 64 --layout hcross -q\n")
    text = (f"BAKERY = {bakery}\n.PHONY: all\nall: {' '.join(targets)}\n"
            f"{' '.join(targets)}: | out\nout:\n\tmkdir -p out\n" + "".join(rules))
    (folder / "Makefile").write_text(text)
    return len(targets)


def _digests(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted((folder / "out").iterdir())}


def _make(folder: Path, jobs: int, env: dict) -> float:
    shutil.rmtree(folder / "out", ignore_errors=True)
    started = time.perf_counter()
    res = subprocess.run(["make", "-s", f"-j{jobs}", "-C", str(folder)], env=env,
                         capture_output=True, text=True, check=False)
    wall = time.perf_counter() - started
    if res.returncode:
        raise RuntimeError(f"make failed ({res.returncode}): {res.stderr[-2000:]}")
    return wall


def _worker_env(base: dict, folder: str) -> dict:
    return dict(base, BAKERY_WORKER="on", BAKERY_WORKER_DIR=folder)


def _stop_worker(env: dict) -> None:
    subprocess.run([sys.executable, "-m", "bakery", "worker", "stop"], env=env,
                   capture_output=True, check=False)


def _start_worker(env: dict) -> None:
    subprocess.run([sys.executable, "-m", "bakery", "worker", "start"], env=env,
                   capture_output=True, check=True)


def _pipeline(jobs: int, say) -> dict:
    off = dict(os.environ, BAKERY_WORKER="off")
    with tempfile.TemporaryDirectory(prefix="bakery-pipeline-") as tmp:
        folder = Path(tmp) / "build"
        folder.mkdir()
        _inputs(folder)
        rules = _makefile(folder)
        worker_dir = tempfile.mkdtemp(prefix="bw-")
        on = _worker_env(off, worker_dir)
        try:
            _make(folder, jobs, off)   # fills numba's cache: no run below compiles
            off_s = _make(folder, jobs, off)
            want = _digests(folder)
            say(f"pipeline: {rules} rules, make -j{jobs}, worker off: {off_s:.2f} s")
            cold_s = _make(folder, jobs, on)
            cold_same = _digests(folder) == want
            say(f"pipeline: worker on, none running at the start: {cold_s:.2f} s")
            warm_s = _make(folder, jobs, on)
            warm_same = _digests(folder) == want
            say(f"pipeline: worker on, warm: {warm_s:.2f} s")
        finally:
            _stop_worker(on)
            shutil.rmtree(worker_dir, ignore_errors=True)
    return {"rules": rules, "jobs": jobs, "off_s": off_s, "cold_s": cold_s,
            "warm_s": warm_s, "outputs": len(want),
            "identical": bool(cold_same and warm_same)}


def _cmft() -> str | None:
    return os.environ.get("BAKERY_CMFT") or shutil.which("cmft")


def _single_inputs(folder: Path) -> list[dict]:
    """The single commands, each with its baseline command (None: the aim is absolute) and
    its aim as a ratio to that baseline (or seconds)."""
    from bakery.bench.mesh import uv_sphere
    from bakery.bench.normals import PLAIN_SCRIPT
    from bakery.io.images import write_image
    from bakery.io.meshes import Mesh, save_mesh

    p, f, uv, n = uv_sphere(224, 224)
    save_mesh(folder / "sphere.obj", Mesh(p, f, uv, n, "sphere"))
    y, x = np.mgrid[0:4096, 0:4096].astype(np.float32) / 4096.0
    h = 0.5 + 0.25 * np.sin(2 * np.pi * 5 * x) * np.cos(2 * np.pi * 3 * y)
    write_image(folder / "h4096.png", h, depth="uint16")
    del h, x, y
    v, u = np.mgrid[0:2048, 0:4096].astype(np.float32)
    sky = np.stack([u / 4096.0, v / 2048.0, np.full_like(u, 0.5)], -1)
    write_image(folder / "sky.hdr", sky)
    del sky, u, v
    (folder / "plain_script.py").write_text(PLAIN_SCRIPT)
    cmft = _cmft()
    cmft_run = ([cmft, "--input", "sky.hdr", "--filter", "none", "--dstFaceSize", "1024",
                 "--outputNum", "1", "--output0", "cmft", "--output0params",
                 "hdr,rgbe,facelist"] if cmft else None)
    return [
        {"command": f"object-space 2048^2, {len(f):,} triangles",
         "args": ["normal", "--space", "object", "--mesh", "sphere.obj", "-o", "object.png",
                  "--size", "2048", "--padding", "16", "-q"],
         "baseline": None, "aim": "1.5 s"},
        {"command": "normal map 4096^2 16-bit PNG -> 8-bit PNG",
         "args": ["normal", "h4096.png", "-o", "normal.png", "-q"],
         "baseline": ("numpy + OpenImageIO script",
                      [sys.executable, "plain_script.py", "h4096.png", "script.png"]),
         "aim": 0.25},
        {"command": "cube map 4096x2048 .hdr -> 6 x 1024^2, bilinear",
         "args": ["cubemap", "sky.hdr", "-o", "cube.hdr", "--size", "1024", "--layout",
                  "faces", "--filter", "bilinear", "-q"],
         "baseline": ("cmft", cmft_run) if cmft_run else None, "aim": 1.0},
        {"command": "cube map 4096x2048 .hdr -> 6 x 1024^2, area",
         "args": ["cubemap", "sky.hdr", "-o", "cube.hdr", "--size", "1024", "--layout",
                  "faces", "--filter", "area", "-q"],
         "baseline": ("cmft", cmft_run) if cmft_run else None, "aim": 2.0},
    ]


def _wall(command: list[str], env: dict, cwd: Path, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        started = time.perf_counter()
        subprocess.run(command, env=env, cwd=cwd, check=True, capture_output=True)
        best = min(best, time.perf_counter() - started)
    return best


def _singles(repeat: int, say) -> list[dict]:
    off = dict(os.environ, BAKERY_WORKER="off")
    rows = []
    bakery = _bakery_command().split()
    with tempfile.TemporaryDirectory(prefix="bakery-commands-") as tmp:
        folder = Path(tmp)
        commands = _single_inputs(folder)
        worker_dir = tempfile.mkdtemp(prefix="bw-")
        on = _worker_env(off, worker_dir)
        try:
            _start_worker(on)
            for case in commands:
                command = [*bakery, *case["args"]]
                _wall(command, off, folder, 1)            # numba's cache filled
                _wall(command, on, folder, 1)             # the worker holds the kernels
                row = {"command": case["command"], "aim": case["aim"],
                       "off_s": _wall(command, off, folder, repeat),
                       "warm_s": _wall(command, on, folder, repeat)}
                if case["baseline"]:
                    name, baseline = case["baseline"]
                    row["baseline"] = name
                    row["baseline_s"] = _wall(baseline, off, folder, repeat)
                rows.append(row)
                say(f"{case['command']}: worker off {row['off_s']:.2f} s, warm "
                    f"{row['warm_s']:.2f} s" + (f", {row['baseline']} {row['baseline_s']:.2f} s"
                                               if "baseline" in row else ""))
        finally:
            _stop_worker(on)
            shutil.rmtree(worker_dir, ignore_errors=True)
    return rows


def run(jobs: int = 2, repeat: int = 3, singles: bool = True, progress=None) -> dict:
    """The pipeline and, with ``singles``, the single commands (best of ``repeat``)."""
    if shutil.which("make") is None:
        raise RuntimeError("make is not installed: the pipeline benchmark runs a Makefile")
    say = progress or (lambda _m: None)
    result = {"pipeline": _pipeline(jobs, say)}
    result["singles"] = _singles(repeat, say) if singles else []
    return result


def render(result: dict) -> str:
    p = result["pipeline"]
    title = (f"pipeline: {p['rules']} Makefile rules ({NORMALS} normal maps 256^2, "
             f"{OBJECTS} object-space 256^2, {CUBES} cube maps 64^2), make -j{p['jobs']}")
    runs = [("worker off (every command its own process)", p["off_s"], ""),
            ("worker on, none running at the start", p["cold_s"], ""),
            ("worker on, warm", p["warm_s"], "   (aim 0.30)")]
    lines = [title, f"{'run':<44}{'wall s':>9}{'x off':>8}"]
    lines += [f"{name:<44}{wall:>9.2f}{wall / p['off_s']:>8.2f}{aim}"
              for name, wall, aim in runs]
    same = "yes" if p["identical"] else "NO"
    lines.append(f"outputs: {p['outputs']} files, byte-identical to the worker-off run: {same}")
    if result["singles"]:
        lines += ["", "single commands, whole process, wall seconds (best of runs)",
                  (f"{'command':<50}{'off':>7}{'warm':>7}{'baseline':>34}{'warm x':>8}"
                   f"{'aim':>7}")]
        for r in result["singles"]:
            if "baseline" in r:
                base = f"{r['baseline']} {r['baseline_s']:.2f}"
                ratio, aim = f"{r['warm_s'] / r['baseline_s']:.2f}", f"{r['aim']:.2f}"
            else:
                base, ratio, aim = "-", "-", str(r["aim"])
            lines.append(f"{r['command']:<50}{r['off_s']:>7.2f}{r['warm_s']:>7.2f}"
                         f"{base:>34}{ratio:>8}{aim:>7}")
    return "\n".join(lines)


def plot(_result: dict, _path: str) -> bool:
    return False


__all__ = ["plot", "render", "run", "write_json"]
