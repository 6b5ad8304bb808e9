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
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from bakery.bench.common import axes_plot, measure_child, median_time, write_json
from bakery.ops import objectspace, raster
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
    compiled = not raster.kernels_cached()
    compile_s = raster.compile_kernels()

    def bake():
        frames = compute_tangents(positions, faces, uvs, normals)
        r = raster.rasterize(uvs, faces, size, size)
        t, b, n = objectspace.texel_frames(r, frames)
        return r, objectspace.tangent_to_object(ts, t, b, n, r.coverage)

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


def _bench_fresh(size: int, n_lon: int, n_lat: int, say) -> dict:
    """``bakery normal --space object`` of a ~100k-triangle OBJ as a fresh process (wall,
    CPU, peak memory), against Blender's Cycles object-space normal bake of the same mesh
    at the same size (where ``bpy`` is installed), the two maps compared."""
    import sys
    import tempfile

    from bakery.bench.blender import blender_python, cycles_bake
    from bakery.io.meshes import Mesh, save_mesh

    p, f, uv, n = uv_sphere(n_lon, n_lat)
    out: dict = {"size": size, "faces": len(f)}
    with tempfile.TemporaryDirectory(prefix="bakery-bench-mesh-") as tmp:
        folder = Path(tmp)
        save_mesh(folder / "sphere.obj", Mesh(p, f, uv, n, "sphere"))
        cmd = [sys.executable, "-m", "bakery", "normal", "--space", "object", "--mesh",
               str(folder / "sphere.obj"), "-o", str(folder / "bakery.png"), "--size",
               str(size), "--padding", "16", "-q"]
        measure_child(cmd)            # the first run on a machine fills numba's cache
        out["bakery"] = measure_child(cmd)
        b = out["bakery"]
        say(f"fresh process: bakery {b['wall_s']:.2f}s wall, {b['cpu_s']:.2f}s CPU, "
            f"{b['peak_mib']:.0f} MiB")
        python = blender_python()
        if python is None:
            out["cycles"] = None
            say("Blender (bpy) not installed: set BAKERY_BPY_PYTHON; Cycles skipped")
            return out
        c = cycles_bake(python, folder / "sphere.obj", None, size, folder / "cycles",
                        normal_space="OBJECT")
        c["maps_differ"] = _object_maps_differ(folder / "bakery.png",
                                               folder / "cycles" / "normal.png")
        out["cycles"] = c
        say(f"fresh process: Cycles {c['version']} {c['wall_s']:.2f}s wall, "
            f"{c['cpu_s']:.2f}s CPU, {c['peak_mib']:.0f} MiB; maps differ by "
            f"{c['maps_differ']['mean_deg']:.3f} deg mean")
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
        result["fresh"] = _bench_fresh(size, sphere[0], sphere[1], say)
    p, f, uv, _ = uv_sphere(64, 32)
    result["unwrap"].append(_bench_unwrap("uv sphere 4k", p, f, repeat, say))
    # the rasteriser's two implementations on the same small job
    t_numba = median_time(lambda: raster.rasterize(uv, f, 512, 512), repeat)
    t_numpy = median_time(lambda: raster.rasterize(uv, f, 512, 512, use_numba=False), 1)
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
        b = fr["bakery"]
        lines.insert(2, f"fresh process, {fr['size']}^2 from {fr['faces']:,} triangles: bakery "
                        f"{b['wall_s']:.2f}s wall, {b['cpu_s']:.2f}s CPU, {b['peak_mib']:.0f} MiB")
        c = fr.get("cycles")
        if c:
            lines.insert(3, f"  Cycles {c['version']}: {c['wall_s']:.2f}s wall, "
                            f"{c['cpu_s']:.2f}s CPU ({c['cpu_s'] / b['cpu_s']:.1f}x bakery's), "
                            f"{c['peak_mib']:.0f} MiB; maps differ by "
                            f"{c['maps_differ']['mean_deg']:.3f} deg mean, "
                            f"{c['maps_differ']['p99_deg']:.3f} p99")
        else:
            lines.insert(3, "  Cycles skipped (bpy not installed: BAKERY_BPY_PYTHON)")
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
