"""Benchmark of the specular prefilter: error against time over sample counts, against the
float64 brute-force reference measured in the same run.

The source is an analytic sky (a gradient, a horizon band and a small, very bright sun) as
a lat-long of ``4 size`` x ``2 size`` ... converted to a cube of faces ``size``. For every
sample count, ``bakery.ops.ibl.specular_cube`` to ``out`` x ``out`` faces is timed, and at
each mip the RMS and 99th-percentile relative error over 64 evenly spread directions against
``bakery.ops.ibl.reference`` (every source texel, solid-angle weighted). The reference's
time is measured on those directions and scaled to all the mip's texels (it is linear in
them): the ratio is that extrapolated brute-force time over the prefilter's. cmft's CPU
radiance filter is compared where a ``cmft`` binary is on PATH (skipped otherwise).
"""

from __future__ import annotations

import shutil
import time

import numpy as np

from bakery.bench.common import axes_plot, write_json


def _sky(size: int) -> np.ndarray:
    from bakery.ops import cube

    w = 2 * size
    x = (np.arange(w) + 0.5) / w
    y = (np.arange(w // 2) + 0.5) / (w // 2)
    u, v = np.meshgrid(x, y)
    sky = np.stack([0.4 + 0.6 * v, 0.6 + 0.4 * v, 1.0 + 0 * v], -1) * (0.3 + 1.5 * v[..., None])
    band = 2.0 * np.exp(-((v - 0.5) / 0.03) ** 2)[..., None]
    sun = 5.0e4 * np.exp(-(((u - 0.3) / 0.004) ** 2 + ((v - 0.75) / 0.008) ** 2))
    env = (sky + band + sun[..., None]).astype(np.float32)
    faces, _ = cube.latlong_to_cube(env, size, longitude="unity", rotate=0.0, filter="auto",
                                    samples=None)
    return faces


def run(size: int = 512, repeat: int = 1, progress=None, out: int = 128,
        sample_counts=(64, 256, 1024, 4096)) -> dict:
    """``size``: the source cube's face; ``out``: the specular cube's face."""
    from bakery.ops import ibl

    say = progress or (lambda _m: None)
    faces = _sky(size)
    ibl.specular_cube(faces[:, :8, :8], 4, samples=4)            # compile / load kernels
    n_levels = int(out).bit_length()
    rough = ibl.mip_roughness("gltf", n_levels)
    picks, refs, ref_s = [], [], 0.0
    for k in range(n_levels):
        n = max(1, out >> k)
        d = ibl.texel_directions(n)
        pick = np.unique(np.linspace(0, len(d) - 1, min(64, len(d))).astype(int))
        start = time.perf_counter()
        refs.append(ibl.reference(faces, d[pick], rough[k]))
        ref_s += (time.perf_counter() - start) * len(d) / len(pick)
        picks.append(pick)
    say(f"brute force, extrapolated to every texel: {ref_s:.1f}s")
    rows = []
    for samples in sample_counts:
        start = time.perf_counter()
        levels, info = ibl.specular_cube(faces, out, samples=samples)
        seconds = time.perf_counter() - start
        per_mip = []
        for k, level in enumerate(levels):
            got = level.reshape(-1, level.shape[-1])[picks[k]]
            rel = (np.abs(got - refs[k]) / np.maximum(np.abs(refs[k]), 1e-6)).max(axis=1)
            per_mip.append({"rms": float(np.sqrt(np.mean(rel ** 2))),
                            "p99": float(np.percentile(rel, 99))})
        rows.append({"samples": samples, "seconds": seconds, "speedup": ref_s / seconds,
                     "worst_rms": max(m["rms"] for m in per_mip[1:]),
                     "worst_p99": max(m["p99"] for m in per_mip[1:]), "mips": per_mip,
                     "bright_texels": info["bright_texels"]})
        say(f"samples {samples}: {seconds:.2f}s, worst mip RMS {rows[-1]['worst_rms']:.4f}")
    return {"benchmark": "ibl", "source_face": size, "out_face": out, "reference_s": ref_s,
            "rows": rows, "cmft": shutil.which("cmft")}


def render(result: dict) -> str:
    lines = [(f"ibl benchmark: GGX specular cube {result['out_face']}^2 from a "
              f"{result['source_face']}^2-face source (a sky with a 5e4 sun); brute force "
              f"{result['reference_s']:.1f}s (extrapolated from 64 directions per mip)"),
             (f"{'samples':>8} {'time s':>8} {'x faster':>9} {'worst RMS':>10} "
              f"{'worst p99':>10}  RMS per mip 1..")]
    for r in result["rows"]:
        lines.append(f"{r['samples']:>8} {r['seconds']:>8.2f} {r['speedup']:>9.0f} "
                     f"{r['worst_rms']:>10.4f} {r['worst_p99']:>10.4f}  "
                     + " ".join(f"{m['rms']:.4f}" for m in r["mips"][1:]))
    lines.append("cmft: " + ("found, but its comparison is not automated yet"
                             if result["cmft"] else "not installed (skipped)"))
    return "\n".join(lines)


def plot(result: dict, path: str) -> bool:
    def draw(ax):
        ax.loglog([r["seconds"] for r in result["rows"]],
                  [r["worst_rms"] for r in result["rows"]], "o-")
        ax.set_xlabel("prefilter time (s)")
        ax.set_ylabel("worst mip RMS relative error")
    return axes_plot(path, draw, (6, 4))


__all__ = ["plot", "render", "run", "write_json"]
