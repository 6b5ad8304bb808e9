"""Benchmark of lat-long -> cube: time and error per filter, against py360convert's e2c.

``time`` is the median of warm runs (both tools cache their coordinate grids
per geometry); ``first`` is the cold first call at that size.

Both tools get the same float32 4096 x 2048 source with the ``cmft``
longitude (the one py360convert uses) and bake the same face sizes in the
same run. Errors are RMS over all texels of all faces:

* ``smooth``: an analytic smooth environment, against its exact value along
  the direction each tool's texel centre looks (py360convert's grid spans the
  face edge to edge, bakery's sits at texel centres; each is judged at its own
  directions);
* ``box``: a high-frequency environment (about 2 texels per cycle on 64-texel
  faces), against its integral over each bakery texel's solid angle
  (k x k analytic samples per texel weighted by solid angle, k = 1024 / N
  between 8 and 32): this is what a downsampling filter should deliver, and
  where point sampling aliases. It is computed for bakery's filters at faces
  of at most 128.
"""

from __future__ import annotations

import os
from functools import partial

import numpy as np

from bakery.bench.common import error_time_plot, first_time, median_time, write_json
from bakery.ops import cube

SOURCE = (2048, 4096)
LONGITUDE = "cmft"


def smooth_env(d: np.ndarray) -> np.ndarray:
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    r = 0.5 + 0.3 * x + 0.2 * y * z + 0.1 * np.sin(3 * x + 2 * z)
    g = 0.5 + 0.25 * y - 0.1 * x * x
    b = 0.6 + 0.2 * z * x + 0.1 * np.cos(4 * y)
    return np.stack([r, g, b], axis=-1).astype(np.float32)


def hf_env(d: np.ndarray) -> np.ndarray:
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    v = 0.5 + 0.5 * np.sin(90 * x) * np.sin(90 * y) * np.sin(90 * z)
    return np.repeat(v[..., None], 3, axis=-1).astype(np.float32)


def _source(fn, shape=SOURCE) -> np.ndarray:
    h, w = shape
    out = np.empty((h, w, 3), np.float32)
    rows = 128
    for r0 in range(0, h, rows):
        u = (np.arange(w) + 0.5) / w
        v = (np.arange(r0, min(h, r0 + rows)) + 0.5) / h
        out[r0:r0 + len(v)] = fn(cube.latlong_to_direction(u[None, :], v[:, None], LONGITUDE))
    return out


def _unit(d):
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def _bakery_truth_point(fn, n: int) -> np.ndarray:
    return np.stack([fn(_unit(cube.face_directions(f, n))) for f in range(6)])


def _bakery_truth_box(fn, n: int, sub: int = 8) -> np.ndarray:
    acc = np.zeros((6, n, n, 3), np.float64)
    wsum = np.zeros((n, n, 1), np.float64)
    for oy in (np.arange(sub) + 0.5) / sub:
        for ox in (np.arange(sub) + 0.5) / sub:
            sc = (2 * (np.arange(n) + ox) / n - 1)[None, :]
            tc = (2 * (np.arange(n) + oy) / n - 1)[:, None]
            w = ((1 + sc * sc + tc * tc) ** -1.5)[..., None]
            wsum += w
            for f in range(6):
                acc[f] += w * fn(_unit(cube.face_directions(f, n, sc, tc)))
    return (acc / wsum).astype(np.float32)


def _rms(a, b) -> float:
    return float(np.sqrt(np.mean((a.astype(np.float64) - b) ** 2)))




def _py360(src, n):
    import py360convert

    return py360convert.e2c(src, face_w=n, mode="bilinear", cube_format="horizon")


def _py360_truth(fn, n):
    from py360convert import utils

    xyz = utils.xyzcube(n).astype(np.float64)  # horizon layout (n, 6n, 3), y up
    return fn(_unit(xyz))


FILTERS = [("bilinear", None), ("supersample", 2), ("supersample", 4), ("area", None),
           ("auto", None)]


def run(sizes=(64, 256, 1024), repeat: int = 3, progress=None, source=SOURCE) -> dict:
    """Run the benchmark on a ``source`` (H, W) lat-long image; returns ``rows``."""
    say = progress or (lambda _m: None)
    smooth = _source(smooth_env, source)
    hf = _source(hf_env, source)
    try:
        import py360convert  # noqa: F401
        have_peer = True
    except ImportError:
        have_peer = False
        say("py360convert is not installed (pip install '.[bench]'): no peer rows")
    rows = []
    for n in sizes:
        truth = _bakery_truth_point(smooth_env, n)
        box = _bakery_truth_box(hf_env, n, sub=min(32, max(8, 1024 // n))) if n <= 128 else None
        peer_time = None
        if have_peer:
            peer_first = first_time(partial(_py360, smooth, n))
            peer_time = median_time(partial(_py360, smooth, n), repeat)
            err = _rms(_py360(smooth, n), _py360_truth(smooth_env, n))
            rows.append({"size": n, "tool": "py360convert e2c", "filter": "bilinear",
                         "time_s": peer_time, "ratio": 1.0, "first_s": peer_first,
                         "smooth_rms": err, "box_rms": None})
            say(f"{n}: py360convert {peer_time:.3f}s rms {err:.2e}")
        for flt, samples in FILTERS:
            bake = partial(cube.latlong_to_cube, size=n, longitude=LONGITUDE, filter=flt,
                             samples=samples)
            first = first_time(partial(bake, smooth))
            t = median_time(partial(bake, smooth), repeat)
            faces, ran = bake(smooth)
            err = _rms(faces, truth)
            box_err = _rms(bake(hf)[0], box) if box is not None else None
            rows.append({"size": n, "tool": "bakery", "filter": ran["filter"],
                         "asked": flt, "samples": ran["samples"], "time_s": t, "first_s": first,
                         "ratio": (t / peer_time) if peer_time else None,
                         "smooth_rms": err, "box_rms": box_err})
            say(f"{n}: bakery {flt}/{ran['filter']} x{ran['samples']} {t:.3f}s rms {err:.2e}")
    return {"benchmark": "cubemap", "source": f"{source[1]}x{source[0]} float32 RGB",
            "repeat": repeat, "rows": rows,
            "baseline": "py360convert.e2c(mode='bilinear') on the same input, same run"}


def render(result: dict) -> str:
    lines = [(f"cubemap benchmark: {result['source']} source, median of {result['repeat']}; "
              "ratio = time / py360convert e2c at the same face size"),
             (f"{'face':>5} {'tool':>17} {'filter (asked)':>22} {'time s':>8} {'ratio':>6} "
              f"{'first s':>8} {'smooth rms':>11} {'box rms':>9}")]
    for r in result["rows"]:
        asked = r.get("asked")
        label = r["filter"] + (f" x{r['samples']}" if r.get("samples", 1) > 1 else "")
        if asked and asked != r["filter"]:
            label += f" ({asked})"
        ratio = f"{r['ratio']:.2f}" if r["ratio"] is not None else "-"
        box = f"{r['box_rms']:.2e}" if r["box_rms"] is not None else "-"
        lines.append(f"{r['size']:>5} {r['tool']:>17} {label:>22} {r['time_s']:>8.3f} "
                     f"{ratio:>6} {r['first_s']:>8.3f} {r['smooth_rms']:>11.2e} {box:>9}")
    return "\n".join(lines)


def _timed_command(cmd: list) -> dict:
    """Wall time, CPU time (user + system) and peak resident memory of a whole command, as
    a user runs it (GNU time when installed, else wall time alone)."""
    import shutil
    import subprocess
    import time

    gnu = shutil.which("time") or ("/usr/bin/time" if os.path.exists("/usr/bin/time") else None)
    start = time.perf_counter()
    if gnu:
        res = subprocess.run([gnu, "-f", "%U %S %M"] + cmd, capture_output=True, text=True,
                             check=False)
        wall = time.perf_counter() - start
        last = res.stderr.strip().splitlines()[-1].split() if res.stderr.strip() else []
        if res.returncode == 0 and len(last) == 3:
            return {"wall_s": wall, "cpu_s": float(last[0]) + float(last[1]),
                    "peak_mib": float(last[2]) / 1024}
        raise RuntimeError(f"{cmd[0]} failed: {res.stderr[-500:]}")
    subprocess.run(cmd, check=True, capture_output=True)
    return {"wall_s": time.perf_counter() - start, "cpu_s": None, "peak_mib": None}


def vs_cmft(cmft: str | None, face: int = 1024, repeat: int = 3, progress=None) -> dict:
    """bakery against cmft's plain conversion (``--filter none``) on the same 4096 x 2048
    .hdr panorama to faces of ``face``: whole-process wall time, CPU time and peak memory,
    median of ``repeat``; bakery bilinear and area. ``cmft`` None: skipped."""
    import shutil
    import statistics
    import sys
    import tempfile

    say = progress or (lambda _m: None)
    cmft = cmft or shutil.which("cmft")
    if not cmft:
        return {"skipped": "no cmft on PATH (build it: see docs/reliability.md)"}
    from bakery.io import images

    with tempfile.TemporaryDirectory(prefix="bakery-cmft-") as tmp:
        x = np.linspace(0, 1, 4 * face, dtype=np.float32)
        u, v = np.meshgrid(x, x[:2 * face])
        pano = np.stack([1 + u, 0.5 + v, 0.3 + 0.2 * np.sin(20 * u)], -1).astype(np.float32)
        src = os.path.join(tmp, "pano.hdr")
        images.write_image(src, pano)
        del pano
        runs = {
            "cmft (none)": [cmft, "--input", src, "--filter", "none", "--dstFaceSize", str(face),
                            "--outputNum", "1", "--output0", os.path.join(tmp, "cmft"),
                            "--output0params", "hdr,rgbe,facelist"],
            "bakery bilinear": [sys.executable, "-m", "bakery", "cubemap", src, "-o",
                                os.path.join(tmp, "b.hdr"), "--size", str(face), "--filter",
                                "bilinear", "-q"],
            "bakery area": [sys.executable, "-m", "bakery", "cubemap", src, "-o",
                            os.path.join(tmp, "a.hdr"), "--size", str(face), "--filter",
                            "area", "-q"]}
        rows = []
        for name, cmd in runs.items():
            results = [_timed_command(cmd) for _ in range(max(1, repeat))]
            row = {"tool": name}
            for key in ("wall_s", "cpu_s", "peak_mib"):
                values = [r[key] for r in results if r[key] is not None]
                row[key] = statistics.median(values) if values else None
            rows.append(row)
            say(f"{name}: {row}")
    base = rows[0]
    for row in rows:
        row["wall_ratio"] = row["wall_s"] / base["wall_s"]
        if row["cpu_s"] and base["cpu_s"]:
            row["cpu_ratio"] = row["cpu_s"] / base["cpu_s"]
    return {"face": face, "repeat": repeat, "rows": rows}


def render_vs_cmft(result: dict) -> str:
    if "skipped" in result:
        return f"vs cmft: skipped ({result['skipped']})"
    lines = [(f"vs cmft: 4096x2048 .hdr -> 6 x {result['face']}^2, whole process, median of "
              f"{result['repeat']}; ratios against cmft"),
             f"{'tool':>16} {'wall s':>7} {'ratio':>6} {'CPU s':>7} {'ratio':>6} {'peak MiB':>9}"]
    for r in result["rows"]:
        lines.append(f"{r['tool']:>16} {r['wall_s']:>7.2f} {r['wall_ratio']:>6.2f} "
                     f"{(r['cpu_s'] or 0):>7.2f} {r.get('cpu_ratio', 0):>6.2f} "
                     f"{(r['peak_mib'] or 0):>9.0f}")
    return "\n".join(lines)


def plot(result: dict, path: str) -> bool:
    """Error against run time per filter and tool (PNG); False when matplotlib is missing."""
    points = [(r["time_s"], r["box_rms"] if r["box_rms"] is not None else r["smooth_rms"],
               f"{r['tool'][:6]} {r['filter']} {r['size']}",
               "o" if r["tool"] == "bakery" else "x") for r in result["rows"]]
    return error_time_plot(points, path, ylabel="RMS error (box where measured, else smooth)",
                           title="bakery cube maps: error against run time", floor=1e-9)


__all__ = ["plot", "render", "run", "write_json"]
