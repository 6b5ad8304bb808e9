"""Benchmark of the mesh bakes: unwrap against bare xatlas, raster + bake, padding, error.

* unwrap: ``bakery.ops.unwrap.unwrap`` (child process, unit-box normalisation,
  statistics) against a bare in-process ``xatlas.Atlas.generate`` of the same
  normalised mesh, same options, same run, the two alternating and each the best of
  its runs; on an analytic UV sphere and, when
  the optional real-asset folder is present (``BAKERY_ASSETS``, see docs/reliability.md), Spot and
  Suzanne.
* bake: a 2048 x 2048 object-space map of a UV sphere of about 100k
  triangles with an analytic height: rasterisation, tangent frames and the
  bake timed warm, numba's compile time reported separately; error against
  the analytic perturbed normal (mean and max angle, away from the poles).
* padding: 8 texels of edge padding on that map.
* as a user runs it (:func:`_bench_fresh`): the cold CPU of a fresh process against the I/O
  floor, the kernels' cache load against numba's own loading, the second run in one
  process against the in-process I/O floor, and Cycles where ``bpy`` is installed.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import numpy as np

from bakery.bench.common import axes_plot, measure_child, median_time, write_json
from bakery.ops import objectspace, raster, tangents
from bakery.ops.meshgeom import normalise_to_unit_box
from bakery.ops.normals import height_to_normals
from bakery.ops.padding import pad
from bakery.ops.tangents import compute_tangents
from bakery.ops.unwrap import unwrap, xatlas_run
from bakery.ops.vectors import angle_deg
from bakery.registry import OPS

ASSETS = Path(os.environ.get("BAKERY_ASSETS") or
              Path(__file__).resolve().parents[2].parent / "shared" / "assets") / "meshes"


def uv_sphere(n_lon: int, n_lat: int):
    """Positions, faces, lat-long UVs (u from +Z towards +X, v up) and normals of a unit sphere."""
    u = np.linspace(0.0, 1.0, n_lon + 1)
    v = np.linspace(0.0, 1.0, n_lat + 1)
    uu, vv = np.meshgrid(u, v)
    theta, phi = np.pi * (1.0 - vv), 2 * np.pi * uu
    p = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1)
    j, i = np.meshgrid(np.arange(n_lat), np.arange(n_lon), indexing="ij")
    a = (j * (n_lon + 1) + i).ravel()
    jj = j.ravel()
    upper = np.stack([a, a + 1, a + n_lon + 2], 1)[jj != 0]
    lower = np.stack([a, a + n_lon + 2, a + n_lon + 1], 1)[jj != n_lat - 1]
    faces = np.concatenate([upper, lower]).astype(np.int64)
    positions = p.reshape(-1, 3)
    return positions, faces, np.stack([uu, vv], -1).reshape(-1, 2), positions.copy()


def _bench_unwrap(name, positions, faces, repeat, say) -> dict:
    """``unwrap`` against the bare xatlas call, the two alternating (so that a change of the
    machine's load falls on both), each the best of ``repeat`` + 2 runs after a warm-up."""
    import time

    opts = OPS["unwrap"].parameters(resolution=1024)
    unit, _, _ = normalise_to_unit_box(positions)
    calls = {"bare": lambda: xatlas_run(unit, faces, opts.values()),
             "ours": lambda: unwrap(positions, faces, opts, name=name)}
    best = {k: float("inf") for k in calls}
    for fn in calls.values():
        fn()                                     # warm up
    for _ in range(max(1, repeat) + 2):
        for k, fn in calls.items():
            t = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t)
    bare, ours = best["bare"], best["ours"]
    res = unwrap(positions, faces, opts, name=name)
    say(f"unwrap {name}: {ours:.3f}s vs bare xatlas {bare:.3f}s (best of {repeat + 2})")
    return {"mesh": name, "faces": len(faces), "unwrap_s": ours, "bare_xatlas_s": bare,
            "ratio": ours / bare, "charts": res.stats["charts"],
            "utilization": res.stats["utilization"], "stretch_mean": res.stats["stretch_mean"]}


def _analytic_height(size: int, amp=0.002, k=6):
    t = (np.arange(size) + 0.5) / size
    h = amp * np.sin(2 * np.pi * k * t)[None, :] * np.ones((size, 1))
    return h.astype(np.float32), amp, k


def _bench_bake(size: int, n_lon: int, n_lat: int, repeat: int, say) -> dict:
    positions, faces, uvs, normals = uv_sphere(n_lon, n_lat)
    height, amp, k = _analytic_height(size)
    ts, _ = height_to_normals(height, OPS["normal"].parameters(scale=1.0, border="wrap"))
    compiled = not (raster.kernels_cached() and tangents.kernels_cached())
    compile_s = raster.compile_kernels() + tangents.compile_kernels()

    def bake():
        frames = compute_tangents(positions, faces, uvs, normals)
        r = raster.rasterize(uvs, faces, size, size)
        return r, objectspace.tangent_to_object(ts, r, frames)

    t_frames = median_time(lambda: compute_tangents(positions, faces, uvs, normals), repeat)
    t_raster = median_time(lambda: raster.rasterize(uvs, faces, size, size), repeat)
    t_total = median_time(bake, repeat)
    r, obj = bake()
    t_pad = median_time(lambda: pad(obj, r.coverage, 8), repeat)
    uv = raster.interpolate(r, uvs[faces]).astype(np.float64)
    theta, phi = np.pi * (1 - uv[..., 1]), 2 * np.pi * uv[..., 0]
    nn = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1)
    tt = np.stack([np.cos(phi), np.zeros_like(phi), -np.sin(phi)], -1)
    bb = np.cross(nn, tt)
    dhdu = amp * 2 * np.pi * k * np.cos(2 * np.pi * k * uv[..., 0])
    exact = -dhdu[..., None] * tt + nn
    band = r.coverage & (uv[..., 1] > 0.1) & (uv[..., 1] < 0.9)
    err = angle_deg(obj[band], exact[band].astype(np.float32))
    _ = bb
    say(f"bake {size}: {t_total:.3f}s (raster {t_raster:.3f}s, frames {t_frames:.3f}s), "
        f"compile {compile_s:.2f}s, error {err.mean():.3f} deg")
    return {"size": size, "faces": len(faces), "bake_s": t_total, "raster_s": t_raster,
            "frames_s": t_frames, "padding_s": t_pad, "numba_compile_s": compile_s,
            "kernels_compiled": compiled,
            "mean_deg": float(err.mean()), "max_deg": float(err.max())}


_FLOOR = r"""
import sys
from pathlib import Path
import numpy as np
from bakery.io import images
from bakery.io.meshes import load_mesh
mesh, height, out, size = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
load_mesh(Path(mesh))
images.read_image(Path(height))
images.write_image(Path(out), np.zeros((size, size, 3), np.uint8), depth="uint8", alpha=False)
"""

_NUMBA_LOAD = r"""
import json, time
import numba                              # the import counts in both figures
from bakery.ops import _kernels, _mikktspace, raster, tangents
start = time.process_time()
for group in (raster.RASTER_KERNELS, raster.TEXEL_KERNELS, tangents.KERNELS):
    group.warm(_kernels if group is not tangents.KERNELS else _mikktspace)
print(json.dumps({"load_s": time.process_time() - start}))
"""

_JIT_LOAD = r"""
import json, time
import numba
from bakery.ops import _kernels, _mikktspace, raster, tangents
start = time.process_time()
raster.compile_kernels()
tangents.compile_kernels()
print(json.dumps({"load_s": time.process_time() - start}))
"""


def _best(runs: list[dict], key: str) -> tuple[float, float]:
    """The best of the repeats' ``key`` and their spread ((max - min) / best)."""
    values = [r[key] for r in runs]
    best = min(values)
    return best, (max(values) - best) / best if best > 0 else 0.0


def _bench_fresh(size: int, n_lon: int, n_lat: int, repeat: int, say) -> dict:
    """``bakery normal --space object`` of a ~100k-triangle OBJ with an analytic height
    (MikkTSpace frames, raster, bake, write), as a user runs it:

    * cold: a fresh process (no resident worker): CPU and wall, against the I/O floor, a
      fresh process that only reads the same mesh and height and writes a PNG of the
      map's size (imports included in both);
    * the kernels' cache load (the report's stage, wall) and its CPU against loading the
      same kernels through numba's own dispatcher in a fresh process;
    * warm: the bake run twice in this process (imports and kernels loaded, as in a
      resident worker), the second run's wall against the in-process I/O floor;
    * the mesh's own normals against Blender's Cycles object-space normal bake of the same
      OBJ at the same size (where ``bpy`` is installed), the two maps compared.

    Best of ``repeat`` runs each, with the spread of the repeats."""
    import json
    import sys
    import tempfile
    import time

    from bakery.bench.blender import blender_python, cycles_bake
    from bakery.io import images
    from bakery.io.meshes import Mesh, load_mesh, save_mesh
    from bakery.registry import get_op

    p, f, uv, n = uv_sphere(n_lon, n_lat)
    out: dict = {"size": size, "faces": len(f), "repeat": repeat}
    repeat = max(1, repeat)
    with tempfile.TemporaryDirectory(prefix="bakery-bench-mesh-") as tmp:
        folder = Path(tmp)
        mesh, hgt = folder / "sphere.obj", folder / "h.exr"
        save_mesh(mesh, Mesh(p, f, uv, n, "sphere"))
        height, _, _ = _analytic_height(size)
        images.write_image(hgt, height[..., None])
        exe = [sys.executable, "-m", "bakery"]
        cmd = exe + ["normal", "--space", "object", "--mesh", str(mesh), str(hgt), "--border",
                     "wrap", "-o", str(folder / "bakery.png"), "--report",
                     str(folder / "r.json"), "-q"]
        measure_child(cmd)            # the first run on a machine fills numba's cache
        cold, floor, jit_load, numba_load = [], [], [], []
        for _ in range(repeat):
            run = measure_child(cmd)
            run["cache_load_s"] = json.loads((folder / "r.json").read_text())["timings"].get(
                "kernel cache load", 0.0)
            cold.append(run)
            floor.append(measure_child([sys.executable, "-c", _FLOOR, mesh, hgt,
                                        folder / "floor.png", size]))
            for code, into in ((_JIT_LOAD, jit_load), (_NUMBA_LOAD, numba_load)):
                res = subprocess.run([sys.executable, "-c", code], capture_output=True,
                                     text=True, check=True)
                into.append(json.loads(res.stdout.strip().splitlines()[-1]))
        c_cpu, c_err = _best(cold, "cpu_s")
        c_wall, _ = _best(cold, "wall_s")
        f_cpu, _ = _best(floor, "cpu_s")
        load, load_err = _best(cold, "cache_load_s")
        j_load, _ = _best(jit_load, "load_s")
        n_load, _ = _best(numba_load, "load_s")
        out["cold"] = {"cpu_s": c_cpu, "wall_s": c_wall, "spread": c_err,
                       "peak_mib": min(r["peak_mib"] for r in cold), "floor_cpu_s": f_cpu,
                       "ratio": c_cpu / f_cpu}
        out["cache_load"] = {"report_s": load, "spread": load_err, "jit_s": j_load,
                             "numba_s": n_load, "ratio": j_load / n_load}
        say(f"cold: {c_cpu:.2f}s CPU ({c_wall:.2f}s wall), I/O floor {f_cpu:.2f}s CPU: "
            f"{c_cpu / f_cpu:.2f}x (spread {c_err:.0%}); kernel cache load {load:.3f}s, "
            f"{j_load:.3f}s CPU against numba's own {n_load:.3f}s")
        # warm: one process, the second run (a resident worker's case)
        op = get_op("normal_object")
        inputs = {"mesh": mesh, "height": hgt}

        def bake():
            op(output=folder / "warm.png", inputs=inputs, params={"border": "wrap"})

        def io_floor():
            load_mesh(mesh)
            images.read_image(hgt)
            images.write_image(folder / "floor.png", np.zeros((size, size, 3), np.uint8),
                               depth="uint8", alpha=False)

        bake()
        warm, warm_floor = [], []
        for _ in range(repeat):
            for fn, into in ((bake, warm), (io_floor, warm_floor)):
                t, c = time.perf_counter(), time.process_time()
                fn()
                into.append({"wall_s": time.perf_counter() - t, "cpu_s": time.process_time() - c})
        w_wall, w_err = _best(warm, "wall_s")
        w_cpu, _ = _best(warm, "cpu_s")
        wf_wall, _ = _best(warm_floor, "wall_s")
        out["warm"] = {"wall_s": w_wall, "cpu_s": w_cpu, "spread": w_err,
                       "floor_wall_s": wf_wall, "ratio": w_wall / wf_wall}
        say(f"warm (second run in one process): {w_wall:.2f}s wall ({w_cpu:.2f}s CPU), I/O "
            f"floor {wf_wall:.2f}s: {w_wall / wf_wall:.2f}x (spread {w_err:.0%})")
        python = blender_python()
        if python is None:
            out["cycles"] = None
            say("Blender (bpy) not installed: set BAKERY_BPY_PYTHON; Cycles skipped")
            return out
        normals = exe + ["normal", "--space", "object", "--mesh", str(mesh), "-o",
                         str(folder / "normals.png"), "--size", str(size), "--padding", "16",
                         "-q"]
        out["bakery"] = measure_child(normals)
        c = cycles_bake(python, mesh, None, size, folder / "cycles", normal_space="OBJECT")
        c["maps_differ"] = _object_maps_differ(folder / "normals.png",
                                               folder / "cycles" / "normal.png")
        out["cycles"] = c
        b = out["bakery"]
        say(f"mesh normals, fresh process: bakery {b['cpu_s']:.2f}s CPU, Cycles {c['version']} "
            f"{c['cpu_s']:.2f}s CPU; maps differ by {c['maps_differ']['mean_deg']:.3f} deg mean")
    return out


def _object_maps_differ(a_path: Path, b_path: Path) -> dict:
    from bakery.io import images

    a, _ = images.read_image(a_path)
    b, _ = images.read_image(b_path)
    na, nb = a[..., :3] * 2 - 1, b[..., :3] * 2 - 1
    la, lb = np.linalg.norm(na, axis=-1), np.linalg.norm(nb, axis=-1)
    both = (la > 0.5) & (lb > 0.5)
    cos = np.clip(np.einsum("...i,...i->...", na[both], nb[both]) / (la[both] * lb[both]),
                  -1, 1)
    ang = np.degrees(np.arccos(cos))
    return {"texels": int(both.sum()), "mean_deg": float(ang.mean()),
            "p99_deg": float(np.percentile(ang, 99))}


def run(size: int = 2048, repeat: int = 3, progress=None, sphere=(224, 224),
        fresh: bool = True) -> dict:
    say = progress or (lambda _m: None)
    result = {"benchmark": "mesh", "repeat": repeat,
              "bake": _bench_bake(size, sphere[0], sphere[1], repeat, say), "unwrap": []}
    if fresh:
        result["fresh"] = _bench_fresh(size, sphere[0], sphere[1], repeat, say)
    p, f, uv, _ = uv_sphere(64, 32)
    result["unwrap"].append(_bench_unwrap("uv sphere 4k", p, f, repeat, say))
    # the rasteriser's two implementations on the same small job
    t_numba = median_time(lambda: raster.rasterize(uv, f, 512, 512), repeat)
    from bakery.bench.reference_raster import numpy_rasterize

    t_numpy = median_time(lambda: numpy_rasterize(uv, f, 512, 512), 1)
    result["raster_impl"] = {"faces": len(f), "size": 512, "numba_s": t_numba,
                             "numpy_s": t_numpy, "ratio": t_numpy / t_numba}
    say(f"raster 512 of {len(f)} faces: numba {t_numba:.4f}s, numpy {t_numpy:.3f}s")
    for name in ("suzanne.obj", "spot.obj"):
        path = ASSETS / name
        if path.exists():
            from bakery.io.meshes import load_mesh

            m = load_mesh(path)
            result["unwrap"].append(_bench_unwrap(name, m.positions, m.faces, repeat, say))
    return result


def render(result: dict) -> str:
    b = result["bake"]
    lines = [(f"mesh benchmark (median of {result['repeat']}; unwrap: best of "
              f"{result['repeat'] + 2}, alternating with bare xatlas)"),
             (f"object-space bake {b['size']}x{b['size']} of a {b['faces']:,}-triangle sphere: "
             f"{b['bake_s']:.3f}s warm (raster {b['raster_s']:.3f}s, frames {b['frames_s']:.3f}s), "
             + (f"kernel compile {b['numba_compile_s']:.2f}s once"
                if b.get("kernels_compiled") else
                f"kernel cache load {b['numba_compile_s']:.2f}s") + "; padding 8 texels "
             f"{b['padding_s']:.3f}s; error vs analytic {b['mean_deg']:.3f} deg mean, "
             f"{b['max_deg']:.3f} deg max"),
             (f"{'mesh':>14} {'faces':>7} {'unwrap s':>9} {'xatlas s':>9} {'ratio':>6} "
             f"{'charts':>6} {'util':>5}")]
    fr = result.get("fresh")
    if fr:
        c, k, w = fr["cold"], fr["cache_load"], fr["warm"]
        lines[2:2] = [
            (f"fresh process, {fr['size']}^2 from {fr['faces']:,} triangles with a height "
             f"(best of {fr['repeat']}): {c['cpu_s']:.2f}s CPU, {c['wall_s']:.2f}s wall, "
             f"{c['peak_mib']:.0f} MiB; the I/O floor (read mesh and height, write the PNG) "
             f"{c['floor_cpu_s']:.2f}s CPU: {c['ratio']:.2f}x (spread {c['spread']:.0%})"),
            (f"  kernel cache load {k['report_s']:.3f}s (spread {k['spread']:.0%}); the same "
             f"kernels {k['jit_s']:.3f}s CPU against {k['numba_s']:.3f}s through numba's own "
             f"loading: {k['ratio']:.2f}x"),
            (f"  warm, the second run in one process: {w['wall_s']:.2f}s wall "
             f"({w['cpu_s']:.2f}s CPU); the in-process I/O floor {w['floor_wall_s']:.2f}s: "
             f"{w['ratio']:.2f}x (spread {w['spread']:.0%})")]
        cy = fr.get("cycles")
        if cy:
            b = fr["bakery"]
            lines.insert(5, f"  mesh normals: bakery {b['wall_s']:.2f}s wall, {b['cpu_s']:.2f}s "
                            f"CPU; Cycles {cy['version']}: {cy['wall_s']:.2f}s wall, "
                            f"{cy['cpu_s']:.2f}s CPU ({cy['cpu_s'] / b['cpu_s']:.1f}x bakery's), "
                            f"{cy['peak_mib']:.0f} MiB; maps differ by "
                            f"{cy['maps_differ']['mean_deg']:.3f} deg mean, "
                            f"{cy['maps_differ']['p99_deg']:.3f} p99")
        else:
            lines.insert(5, "  Cycles skipped (bpy not installed: BAKERY_BPY_PYTHON)")
    ri = result.get("raster_impl")
    if ri:
        lines.insert(2, f"rasteriser at {ri['size']}^2, {ri['faces']:,} faces: numba "
                        f"{ri['numba_s']:.4f}s, vectorised numpy {ri['numpy_s']:.3f}s "
                        f"({ri['ratio']:.0f}x)")
    for u in result["unwrap"]:
        lines.append(f"{u['mesh']:>14} {u['faces']:>7} {u['unwrap_s']:>9.3f} "
                     f"{u['bare_xatlas_s']:>9.3f} {u['ratio']:>6.2f} {u['charts']:>6} "
                     f"{u['utilization']:>5.2f}")
    return "\n".join(lines)


def plot(result: dict, path: str) -> bool:
    def draw(ax):
        ax.bar([u["mesh"] for u in result["unwrap"]], [u["ratio"] for u in result["unwrap"]])
        ax.axhline(1.0, color="k", lw=0.5)
        ax.set_ylabel("unwrap time / bare xatlas")
    return axes_plot(path, draw, (6, 4))


__all__ = ["plot", "render", "run", "write_json"]
