"""Benchmark of batch runs: executors and the shared cache against direct calls.

A ``for_each`` recipe of ``products`` (default 40) small normal-map bakes (``size``^2
16-bit heights), each case the whole command as a user runs it (a fresh ``bakery bake``
process, start-up and Dask's local cluster included):

* direct: the same bakes as calls of the op in one process (the floor);
* local ``-j 1`` and ``-j 2``;
* Dask with 2 workers (a local cluster started by the run);
* a cache fill (``-j 2 --cache``) and a full cache hit in a fresh clone in another folder,
  against a no-op run of that clone (everything up to date);
* every case's outputs compared byte for byte with local ``-j 1``;
* scale (``--scale N``, default 10,000; 0 skips it): a no-op run of an N-product recipe
  (fresh process) and the runner's cost per product at N / 10 and N (the state's update
  cost must not grow with the recipe).

Overhead per product = (case time - direct time) / products.
"""

from __future__ import annotations

import hashlib
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bakery.bench.common import axes_plot, big_recipe, write_json


def _project(folder: Path, products: int, size: int) -> Path:
    from bakery.io import images

    rng = np.random.default_rng(0)
    (folder / "h").mkdir(parents=True)
    for i in range(products):
        images.write_image(folder / "h" / f"t{i:03d}.png",
                           rng.random((size, size, 1), dtype=np.float32), depth="uint16")
    path = folder / "batch.yaml"
    path.write_text("version: 1\nproducts:\n  tiles:\n    op: normal\n"
                    "    for_each: {glob: 'h/*.png'}\n    height: '{item}'\n"
                    "    output: 'out/{stem}_n.png'\n")
    return path


def _timed(args) -> float:
    t = time.perf_counter()
    subprocess.run(args, check=True, capture_output=True)
    return time.perf_counter() - t


def _digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted((folder / "out").iterdir()):
        h.update(p.name.encode() + p.read_bytes())
    return h.hexdigest()


def _scale(n: int, say) -> dict:
    exe = [sys.executable, "-m", "bakery"]
    out: dict = {"products": n}
    with tempfile.TemporaryDirectory() as tmp:
        for count in (n // 10, n):
            folder = Path(tmp) / str(count)
            folder.mkdir()
            recipe = big_recipe(folder, count)
            t = _timed(exe + ["bake", str(recipe), "-q"])
            out[f"bake_{count}_per_product_ms"] = t / count * 1e3
            out[f"noop_{count}_s"] = _timed(exe + ["bake", str(recipe), "-q"])
            say(f"{count} tiny products: {out[f'bake_{count}_per_product_ms']:.2f} ms each, "
                f"no-op run {out[f'noop_{count}_s']:.2f}s")
    return out


def run(products: int = 40, size: int = 128, scale: int = 10_000, progress=None) -> dict:
    say = progress or (lambda _m: None)
    from bakery.registry import get_op

    exe = [sys.executable, "-m", "bakery", "bake"]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = _project(tmp / "direct", products, size)
        op = get_op("normal")
        heights = sorted((base.parent / "h").iterdir())
        op(output=tmp / "warm.png", inputs={"height": heights[0]}, params={})
        t = time.perf_counter()
        for h in heights:
            op(output=base.parent / "out" / f"{h.stem}_n.png", inputs={"height": h}, params={})
        direct = time.perf_counter() - t
        reference = _digest(base.parent)
        say(f"direct calls: {direct:.2f}s")

        def case(name: str, folder: str, *flags) -> dict:
            where = tmp / folder
            recipe = where / "batch.yaml"
            if not recipe.exists():
                shutil.copytree(tmp / "direct" / "h", where / "h")
                shutil.copy(base, recipe)
            seconds = _timed(exe + [str(recipe), "-q", *flags])
            row = {"case": name, "seconds": seconds,
                   "overhead_per_product_ms": (seconds - direct) / products * 1e3,
                   "identical": _digest(where) == reference}
            say(f"{name}: {seconds:.2f}s ({row['overhead_per_product_ms']:.1f} ms/product over "
                f"direct calls), identical bytes: {row['identical']}")
            rows.append(row)
            return row

        cache = str(tmp / "cache")
        case("local -j1", "j1")
        case("local -j2", "j2", "-j", "2")
        dask_ok = True
        try:
            import distributed  # noqa: F401
        except ImportError:
            dask_ok = False
            say("dask: not installed (pip install 'bakery[dask]'); skipped")
        if dask_ok:
            case("dask, 2 workers", "dask", "--executor", "dask", "-j", "2")
        case("cache fill (-j2)", "fill", "-j", "2", "--cache", cache)
        hit = case("cache hit, fresh clone", "clone/elsewhere", "--cache", cache)
        noop = case("no-op run of that clone", "clone/elsewhere", "--cache", cache)
    result = {"benchmark": "batch", "products": products, "size": size, "direct_s": direct,
              "rows": rows, "cache_hit_vs_noop": hit["seconds"] / noop["seconds"]}
    if scale:
        result["scale"] = _scale(scale, say)
    return result


def render(result: dict) -> str:
    lines = [(f"batch benchmark: {result['products']} normal maps of {result['size']}^2, "
              "each case a fresh bakery process"),
             f"{'case':<26}{'seconds':>9}{'ms/product over direct':>25}  identical bytes",
             f"{'direct calls (floor)':<26}{result['direct_s']:>9.2f}{'-':>25}  -"]
    for r in result["rows"]:
        lines.append(f"{r['case']:<26}{r['seconds']:>9.2f}{r['overhead_per_product_ms']:>25.1f}"
                     f"  {'yes' if r['identical'] else 'NO'}")
    lines.append(f"cache hit / no-op run: {result['cache_hit_vs_noop']:.2f}")
    sc = result.get("scale")
    if sc:
        n = sc["products"]
        lines.append(f"scale: no-op run of {n} products {sc[f'noop_{n}_s']:.2f}s "
                     f"({n // 10}: {sc[f'noop_{n // 10}_s']:.2f}s); bake per tiny product "
                     f"{sc[f'bake_{n // 10}_per_product_ms']:.2f} ms at {n // 10}, "
                     f"{sc[f'bake_{n}_per_product_ms']:.2f} ms at {n}")
    return "\n".join(lines)


def plot(result: dict, path: str) -> bool:
    def draw(ax):
        names = ["direct"] + [r["case"] for r in result["rows"]]
        ax.barh(names, [result["direct_s"]] + [r["seconds"] for r in result["rows"]])
        ax.set_xlabel("seconds (whole command)")
        ax.invert_yaxis()

    return axes_plot(path, draw, size=(7, 3.5))


__all__ = ["plot", "render", "run", "write_json"]
