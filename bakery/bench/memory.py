"""Peak memory per texel of the three big bakes, each a fresh ``bakery`` process measured
by its own resource usage (``wait4``: the child's peak resident set):

* normal: a ``size``^2 16-bit PNG height to an 8-bit PNG normal map (per output texel);
* cubemap: a ``size`` x ``size / 2`` half-float EXR panorama to six ``size / 4`` faces in
  half EXR (per source texel);
* object-space: a ``size``^2 object-space map of a 99,904-triangle sphere's own normals,
  8-bit PNG (per output texel);
* transfer: a ``size``^2 8-bit PNG normal map baked from the demo pebble's high mesh
  (``recipes/demo/pebble_high.ply``, 20,480 triangles) onto the pebble (per output texel;
  the row is left out where the checkout's ``recipes/demo`` is absent).

Also the bare interpreter's peak (``python -c "import numpy, OpenImageIO"``), the floor
every command starts from.
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

from bakery.bench.common import measure_child, write_json
from bakery.bench.mesh import uv_sphere

#: The demo's meshes in a checkout (the transfer row's inputs).
DEMO = Path(__file__).resolve().parents[2] / "recipes" / "demo"


def _inputs(folder: Path, size: int) -> dict:
    from bakery.io import images
    from bakery.io.meshes import Mesh, save_mesh

    x = np.linspace(0, 40, size, dtype=np.float32)
    h = (np.sin(x)[None, :] * np.cos(x)[:, None] * 0.5 + 0.5).astype(np.float32)
    images.write_image(folder / "h.png", h[..., None], depth="uint16")
    del h
    w, hh = size, size // 2
    lat = np.linspace(0, 1, hh, dtype=np.float32)[:, None, None]
    lon = np.linspace(0, 1, w, dtype=np.float32)[None, :, None]
    pano = (lat * np.array([1, 0.5, 0.2], np.float32) + lon * np.array([0, 0.3, 0.6],
                                                                        np.float32))
    images.write_image(folder / "pano.exr", pano.astype(np.float32), depth="half",
                       colorspace="linear")
    del pano
    p, f, uv, n = uv_sphere(224, 224)
    save_mesh(folder / "sphere.obj", Mesh(p, f, uv, n, "sphere"))
    return {"height": folder / "h.png", "pano": folder / "pano.exr",
            "mesh": folder / "sphere.obj"}


def run(sizes=(2048, 8192), progress=None) -> dict:
    say = progress or (lambda _m: None)
    exe = [sys.executable, "-m", "bakery"]
    floor = measure_child([sys.executable, "-c", "import numpy, OpenImageIO"])
    rows = []
    for size in sizes:
        with tempfile.TemporaryDirectory(prefix="bakery-bench-memory-") as tmp:
            folder = Path(tmp)
            files = _inputs(folder, size)
            cases = [
                ("normal", size * size,
                 exe + ["normal", str(files["height"]), "-o", str(folder / "n.png"), "-q"]),
                ("cubemap", size * (size // 2),
                 exe + ["cubemap", str(files["pano"]), "-o", str(folder / "c.exr"),
                        "--size", str(size // 4), "-q"]),
                ("object-space", size * size,
                 exe + ["normal", "--space", "object", "--mesh", str(files["mesh"]), "-o",
                        str(folder / "o.png"), "--size", str(size), "-q"]),
            ]
            if (DEMO / "pebble_high.ply").is_file():
                cases.append(("transfer", size * size,
                              exe + ["transfer", str(DEMO / "pebble.obj"),
                                     str(DEMO / "pebble_high.ply"), "-o", str(folder / "t.png"),
                                     "--size", str(size), "-q"]))
            for name, texels, cmd in cases:
                if name in ("object-space", "transfer"):
                    measure_child(cmd[:-3] + ["--size", "64", "-q"])   # numba's cache, once
                r = measure_child(cmd)
                r.update({"bake": name, "size": size, "texels": texels,
                          "bytes_per_texel": r["peak_mib"] * 2**20 / texels})
                rows.append(r)
                say(f"{name} {size}: peak {r['peak_mib']:.0f} MiB, "
                    f"{r['bytes_per_texel']:.1f} bytes per texel, {r['wall_s']:.1f}s")
    return {"benchmark": "memory", "floor_mib": floor["peak_mib"], "rows": rows}


def render(result: dict) -> str:
    lines = [(f"peak memory per texel, fresh processes (bare interpreter with numpy and "
             f"OpenImageIO: {result['floor_mib']:.0f} MiB)"),
             f"{'bake':<14}{'size':>6}{'peak MiB':>10}{'bytes/texel':>13}{'wall s':>8}"]
    for r in result["rows"]:
        lines.append(f"{r['bake']:<14}{r['size']:>6}{r['peak_mib']:>10.0f}"
                     f"{r['bytes_per_texel']:>13.1f}{r['wall_s']:>8.1f}")
    lines.append("normal, object-space and transfer: per output texel; cubemap: per source "
                 "texel")
    return "\n".join(lines)


def plot(result: dict, path: str) -> bool:
    from bakery.bench.common import axes_plot

    def draw(ax):
        for bake in ("normal", "cubemap", "object-space", "transfer"):
            rs = [r for r in result["rows"] if r["bake"] == bake]
            ax.plot([r["size"] for r in rs], [r["bytes_per_texel"] for r in rs], "o-",
                    label=bake)
        ax.set_xlabel("size")
        ax.set_ylabel("bytes per texel")
        ax.legend()

    return axes_plot(path, draw)


__all__ = ["plot", "render", "run", "write_json"]
