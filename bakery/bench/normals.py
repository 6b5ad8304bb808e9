"""Benchmark of height -> normals: time against a plain numpy reference, and error.

For each kernel, each input depth (8-bit, 16-bit, float heights) and each size
it measures the median run time of :func:`bakery.ops.normals.height_to_normals`,
the mean and max angle (degrees) against the analytic normals of the field,
and the angle that storing the result adds (8-bit PNG, half EXR). Rows with a
pre-smoothing sigma of size/512, size/256 and size/128 texels show the remedy
for 8-bit banding. The baseline is
the plain numpy reference (np.roll central differences, stack, normalise)
measured in the same run, and the end-to-end row compares ``bakery normal``
on a 16-bit PNG with the I/O alone (reading that PNG, writing an RGB PNG) and with a
plain numpy + OpenImageIO script (:data:`PLAIN_SCRIPT`), in this process and as fresh
processes the way a user runs them.

The field is a Gaussian bump (amplitude 0.3, sigma 0.1 in UV) plus a ripple
0.01 sin(2 pi 8 u) cos(2 pi 6 v), offset to lie in [0, 1], bump scale 1.
Errors are measured away from a 4-texel border (clamp changes the ripple's
slope there) on at most ~1M texels (an even subsample of rows and columns).
"""

from __future__ import annotations

import math
import tempfile
from functools import partial
from pathlib import Path

import numpy as np

from bakery.bench.common import error_time_plot, median_time, write_json
from bakery.ops import normals
from bakery.ops.quantise import encode_unsigned, quantise
from bakery.ops.vectors import angle_deg, unit_vectors
from bakery.registry import OPS

ERROR_TEXELS = 1 << 20


def field(size: int) -> tuple[np.ndarray, np.ndarray]:
    """Height (float32, in [0, 1]) and its exact unit normals (float32) for scale 1."""
    t = (np.arange(size, dtype=np.float64) + 0.5) / size
    u, v = t[None, :], (1.0 - t)[:, None]
    amp, sig = 0.3, 0.1
    g = amp * np.exp(-((u - 0.5) ** 2 + (v - 0.5) ** 2) / (2 * sig**2))
    rip = 0.01 * np.sin(2 * np.pi * 8 * u) * np.cos(2 * np.pi * 6 * v)
    h = (0.45 + g + rip).astype(np.float32)
    dhdu = (-g * (u - 0.5) / sig**2 + 0.01 * 2 * np.pi * 8 * np.cos(2 * np.pi * 8 * u)
            * np.cos(2 * np.pi * 6 * v)).astype(np.float32)
    dhdv = (-g * (v - 0.5) / sig**2 - 0.01 * 2 * np.pi * 6 * np.sin(2 * np.pi * 8 * u)
            * np.sin(2 * np.pi * 6 * v)).astype(np.float32)
    del g, rip
    n = np.empty((size, size, 3), np.float32)
    n[..., 0] = -dhdu
    n[..., 1] = -dhdv
    n[..., 2] = 1.0
    return h, unit_vectors(n)


def quantise_height(h: np.ndarray, depth: str) -> np.ndarray:
    if depth == "float":
        return h
    return quantise(h, depth)


def numpy_reference(h: np.ndarray, scale: float = 1.0) -> np.ndarray:
    """The plain numpy baseline: np.roll central differences, stack, normalise."""
    hh, ww = h.shape
    gx = (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1)) * (0.5 * ww)
    gy = (np.roll(h, 1, axis=0) - np.roll(h, -1, axis=0)) * (0.5 * hh)
    n = np.stack([-scale * gx, -scale * gy, np.ones_like(h)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)




def _errors(n: np.ndarray, exact: np.ndarray) -> tuple[float, float]:
    size = n.shape[0]
    step = max(1, math.ceil(math.sqrt((size - 8) ** 2 / ERROR_TEXELS)))
    a = n[4:-4:step, 4:-4:step]
    b = exact[4:-4:step, 4:-4:step]
    ang = angle_deg(a, b)
    return float(ang.mean(dtype=np.float64)), float(ang.max())


def run(sizes=(1024, 4096), repeat: int = 3, *, kernels=normals.KERNELS,
        depths=("uint8", "uint16", "float"), presmooth=(1 / 512, 1 / 256, 1 / 128), end_to_end: bool = True,
        progress=None) -> dict:
    """Run the benchmark; returns a dict with ``rows`` (one per configuration)."""
    say = progress or (lambda _msg: None)
    rows = []
    baselines = {}
    for size in sizes:
        h_exact, exact = field(size)
        ref_time = median_time(partial(numpy_reference, h_exact), repeat)
        ref_err = _errors(numpy_reference(h_exact).astype(np.float32), exact)
        baselines[size] = ref_time
        rows.append({"size": size, "depth": "float", "kernel": "numpy reference",
                     "presmooth": 0.0, "time_s": ref_time, "ratio": 1.0,
                     "mean_deg": ref_err[0], "max_deg": ref_err[1]})
        say(f"{size}: numpy reference {ref_time:.3f}s")
        for depth in depths:
            h = quantise_height(h_exact, depth)
            configs = [(k, 0.0) for k in kernels]
            if depth == "uint8":  # the banding remedy: sigma as a fraction of the size
                sigmas = [f * size for f in presmooth]
                configs += [("central", s) for s in sigmas] + [("sobel", sigmas[1])]
            for kernel, sigma in configs:
                opts = OPS["normal"].parameters(
                    kernel=kernel, presmooth=sigma,
                    border="wrap" if kernel == "spectral" else "clamp")
                t = median_time(partial(normals.height_to_normals, h, opts), repeat)
                n, _ = normals.height_to_normals(h, opts)
                mean, mx = _errors(n, exact)
                row = {"size": size, "depth": depth, "kernel": kernel, "presmooth": sigma,
                       "time_s": t, "ratio": t / ref_time, "mean_deg": mean, "max_deg": mx}
                for enc in ("uint8", "half"):
                    row[f"encode_{enc}_max_deg"] = normals.encoding_error(n, enc)["max_deg"]
                rows.append(row)
                say(f"{size} {depth} {kernel} sigma={sigma}: {t:.3f}s, {mean:.3f} deg")
                del n
        del h_exact, exact
    result = {"benchmark": "normals", "repeat": repeat, "rows": rows,
              "baseline": "numpy reference (np.roll central differences, stack, normalise)"}
    if end_to_end:
        result["end_to_end"] = _end_to_end(max(sizes), repeat, say)
    return result


def _end_to_end(size: int, repeat: int, say) -> dict:
    from bakery.io import images
    from bakery.registry import get_op

    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "height16.png"
        h, _ = field(size)
        images.write_image(src, h, depth="uint16")
        out = Path(tmp) / "normal.png"
        # the same bytes bakery writes, so zlib sees the same content
        encoded = encode_unsigned(normals.height_to_normals(h)[0])

        def io_floor():
            images.read_image(src)
            images.write_image(out, encoded)

        floor = median_time(io_floor, repeat)
        normal = get_op("normal")
        bake = median_time(lambda: normal(output=out, inputs={"height": src}, params={}),
                           repeat)
        script = median_time(lambda: _plain_script(src, Path(tmp) / "script.png"), 1)
        commands = _commands(src, Path(tmp), repeat)
    say(f"end to end {size}: bake {bake:.3f}s, I/O floor {floor:.3f}s, plain script "
        f"{script:.3f}s; fresh processes: bakery normal {commands['command_s']:.3f}s, "
        f"the script {commands['script_command_s']:.3f}s")
    return {"size": size, "bake_s": bake, "io_floor_s": floor, "ratio": bake / floor,
            "script_s": script, "script_ratio": bake / script, **commands,
            "what": "bakery normal on a 16-bit PNG -> 8-bit PNG, against reading that PNG "
                    "and writing an RGB PNG of the same size, and against a plain numpy + "
                    "OpenImageIO script at OpenImageIO's default PNG settings; in this "
                    "process, and as fresh processes the way a user runs them (best of "
                    "the repeats, taken in turn)"}


#: What a user would write: OpenImageIO read, np.gradient, normalise, (n + 1) / 2 to 8 bits,
#: OpenImageIO write at its defaults (run as ``python plain_script.py height.png normal.png``).
PLAIN_SCRIPT = """
import sys
import numpy as np
import OpenImageIO as oiio
src, out = sys.argv[1], sys.argv[2]
inp = oiio.ImageInput.open(src)
h = inp.read_image("float")[..., 0]
inp.close()
dy, dx = np.gradient(h)
n = np.stack([-dx * h.shape[1], dy * h.shape[0], np.ones_like(h)], -1)
n /= np.linalg.norm(n, axis=-1, keepdims=True)
px = np.clip(np.rint((n + 1) * 127.5), 0, 255).astype(np.uint8)
o = oiio.ImageOutput.create(out)
o.open(out, oiio.ImageSpec(px.shape[1], px.shape[0], 3, "uint8"))
o.write_image(px)
o.close()
"""


def _plain_script(src: Path, out: Path) -> None:
    """:data:`PLAIN_SCRIPT` in this process (run from a file beside ``out``)."""
    import runpy
    import sys

    script = out.with_name("plain_script.py")
    script.write_text(PLAIN_SCRIPT)
    argv = sys.argv
    sys.argv = [str(script), str(src), str(out)]
    try:
        runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv = argv


def _commands(src: Path, folder: Path, repeat: int) -> dict:
    """``bakery normal SRC`` and :data:`PLAIN_SCRIPT` as fresh processes, in turn, ``repeat``
    times (after one warm-up each): the best wall and CPU seconds of each, and the ratios."""
    import sys

    from bakery.bench.common import measure_child

    bakery = [sys.executable, "-m", "bakery", "normal", src, "-o", folder / "cmd.png", "-q"]
    plain = folder / "plain_script.py"
    plain.write_text(PLAIN_SCRIPT)
    script = [sys.executable, plain, src, folder / "cmd_script.png"]
    runs: dict[str, list[dict]] = {"bakery": [], "script": []}
    for i in range(max(1, repeat) + 1):
        for name, cmd in (("bakery", bakery), ("script", script)):
            got = measure_child(cmd)
            if i:
                runs[name].append(got)
    best = {name: (min(r["wall_s"] for r in rs), min(r["cpu_s"] for r in rs))
            for name, rs in runs.items()}
    return {"command_s": best["bakery"][0], "command_cpu_s": best["bakery"][1],
            "script_command_s": best["script"][0], "script_command_cpu_s": best["script"][1],
            "command_ratio": best["bakery"][0] / best["script"][0],
            "command_cpu_ratio": best["bakery"][1] / best["script"][1]}


def render(result: dict) -> str:
    lines = [(f"normals benchmark (median of {result['repeat']}); ratio = time / "
              "numpy reference at the same size"),
             (f"{'size':>5} {'height':>6} {'kernel':>16} {'sigma':>5} {'time s':>8} {'ratio':>6}"
              f" {'mean deg':>9} {'max deg':>8} {'+png8 max':>9} {'+half max':>9}")]
    for r in result["rows"]:
        lines.append(
            f"{r['size']:>5} {r['depth']:>6} {r['kernel']:>16} {r['presmooth']:>5.2g} "
            f"{r['time_s']:>8.4f} {r['ratio']:>6.2f} {r['mean_deg']:>9.4f} {r['max_deg']:>8.3f}"
            f" {r.get('encode_uint8_max_deg', float('nan')):>9.3f}"
            f" {r.get('encode_half_max_deg', float('nan')):>9.4f}")
    e2e = result.get("end_to_end")
    if e2e:
        lines.append(f"end to end at {e2e['size']}: bakery normal {e2e['bake_s']:.3f}s, "
                     f"I/O alone {e2e['io_floor_s']:.3f}s, ratio {e2e['ratio']:.2f}")
        if "script_s" in e2e:
            lines.append(f"  against a plain numpy + OpenImageIO script (OIIO's default PNG): "
                         f"{e2e['script_s']:.3f}s, ratio {e2e['script_ratio']:.2f}")
        if "command_s" in e2e:
            lines.append(f"  as fresh processes (best of the repeats): bakery normal "
                         f"{e2e['command_s']:.3f}s ({e2e['command_cpu_s']:.3f}s CPU), the "
                         f"script {e2e['script_command_s']:.3f}s "
                         f"({e2e['script_command_cpu_s']:.3f}s CPU): ratio "
                         f"{e2e['command_ratio']:.2f} (CPU {e2e['command_cpu_ratio']:.2f})")
    return "\n".join(lines)


def plot(result: dict, path: str) -> bool:
    """Error against run time per kernel (PNG); False when matplotlib is missing."""
    markers = {"uint8": "s", "uint16": "^", "float": "o"}

    def label(r):
        sigma = f" s={r['presmooth']:g}" if r["presmooth"] else ""
        return f"{r['kernel']}{sigma} {r['depth']} {r['size']}"

    points = [(r["time_s"], r["mean_deg"], label(r), markers[r["depth"]])
              for r in result["rows"]]
    return error_time_plot(points, path, ylabel="mean angular error (deg)",
                           title="bakery normals: error against run time", floor=1e-5)


__all__ = ["plot", "render", "run", "write_json"]
