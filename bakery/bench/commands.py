"""The ``bakery bench`` commands: parse, run one benchmark of :mod:`bakery.bench`, print its
table (and write its JSON or plot), exit.

Each command imports its benchmark module (and numpy with it) when it runs: importing this
module costs click alone, so ``bakery --help`` and ``bakery bench --help`` stay fast.
Errors are :mod:`bakery.errors` classes (a bad ``--sizes`` is a
:class:`~bakery.errors.UsageError`, exit 2).
"""

from __future__ import annotations

import click

from bakery.errors import UsageError


@click.group()
def bench() -> None:
    """Benchmarks: time against a baseline measured in the same run, with errors."""
    import os

    # the bakery commands a benchmark runs are fresh processes unless it asks for the
    # resident worker itself (bench pipeline)
    os.environ["BAKERY_WORKER"] = "off"


def _sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(s) for s in text.split(","))
    except ValueError:
        raise UsageError(f"--sizes takes comma-separated integers, not '{text}'") from None
    if not sizes or min(sizes) < 16:
        raise UsageError(f"--sizes must be at least 16, not '{text}'")
    return sizes


def _bench_options(default_sizes: str):
    def wrap(f):
        f = click.option("--sizes", default=default_sizes, show_default=True,
                         help="Comma-separated sizes.")(f)
        f = click.option("--repeat", default=3, show_default=True, help="Runs per timing.")(f)
        f = click.option("--json", "json_path", type=click.Path(),
                         help="Write the results as JSON.")(f)
        f = click.option("--plot", "plot_path", type=click.Path(),
                         help="Plot error against run time (PNG; needs matplotlib).")(f)
        return f
    return wrap


def _finish_bench(module, result, json_path, plot_path) -> None:
    click.echo(module.render(result))
    if json_path:
        module.write_json(result, json_path)
    if plot_path and not module.plot(result, plot_path):
        click.echo("plot skipped: matplotlib is not installed (pip install '.[bench]')", err=True)


@bench.command("normals")
@_bench_options("1024,4096")
def bench_normals(sizes, repeat, json_path, plot_path):
    """Kernels x height depths x sizes: time vs numpy reference, angular error."""
    from bakery.bench import normals

    result = normals.run(_sizes(sizes), repeat, progress=lambda m: click.echo(m, err=True))
    _finish_bench(normals, result, json_path, plot_path)


@bench.command("cubemap")
@_bench_options("64,256,1024")
@click.option("--vs-cmft", "vs_cmft", is_flag=True,
              help="Also run bakery and cmft (on PATH, or BAKERY_CMFT) whole-process on the "
                   "same .hdr panorama: time and peak memory.")
def bench_cubemap(sizes, repeat, json_path, plot_path, vs_cmft):
    """Filters x face sizes: time vs py360convert's e2c, RMS error vs analytic truth."""
    import os

    from bakery.bench import cubemap

    if vs_cmft:
        result = cubemap.vs_cmft(os.environ.get("BAKERY_CMFT"), repeat=repeat,
                                 progress=lambda m: click.echo(m, err=True))
        click.echo(cubemap.render_vs_cmft(result))
        if json_path:
            cubemap.write_json(result, json_path)
        return
    result = cubemap.run(_sizes(sizes), repeat, progress=lambda m: click.echo(m, err=True))
    _finish_bench(cubemap, result, json_path, plot_path)


def _size_bench_options(f=None, *, default: int = 2048, help: str = "Object-space map size."):
    """The --size, --repeat, --json and --plot options of a one-size benchmark; ``default``
    and ``help`` are its --size's."""
    def wrap(f):
        f = click.option("--size", default=default, show_default=True, help=help)(f)
        f = click.option("--repeat", default=3, show_default=True, help="Runs per timing.")(f)
        f = click.option("--json", "json_path", type=click.Path())(f)
        return click.option("--plot", "plot_path", type=click.Path())(f)
    return wrap(f) if f is not None else wrap


def _run_size_bench(module, size, repeat, json_path, plot_path) -> None:
    if size < 16:
        raise UsageError(f"--size must be at least 16, not {size}")
    result = module.run(size=size, repeat=repeat, progress=lambda m: click.echo(m, err=True))
    _finish_bench(module, result, json_path, plot_path)


@bench.command("mesh")
@_size_bench_options
def bench_mesh(size, repeat, json_path, plot_path):
    """Unwrap vs bare xatlas; raster + object-space bake of a 100k-triangle sphere."""
    from bakery.bench import mesh

    _run_size_bench(mesh, size, repeat, json_path, plot_path)


@bench.command("tangents")
@_size_bench_options
def bench_tangents(size, repeat, json_path, plot_path):
    """MikkTSpace: speed, agreement with the reference and Blender, a fresh-process bake."""
    from bakery.bench import tangents

    _run_size_bench(tangents, size, repeat, json_path, plot_path)


@bench.command("containers")
@_size_bench_options(default=1024, help="Side of the normal map (the cube's faces are a "
                                        "quarter of it).")
def bench_containers(size, repeat, json_path, plot_path):
    """KTX2 block formats x encoder profiles: error and time per mip vs uncompressed."""
    from bakery.bench import containers

    _run_size_bench(containers, size, repeat, json_path, plot_path)


@bench.command("mips")
@_size_bench_options(help="Side of the image.")
def bench_mips(size, repeat, json_path, plot_path):
    """Mip filters x kinds: time and error vs a float64 numpy reference of each filter."""
    from bakery.bench import mips

    _run_size_bench(mips, size, repeat, json_path, plot_path)


@bench.command("ibl")
@click.option("--size", default=512, show_default=True, help="Source cube face size.")
@click.option("--out", "out_size", default=128, show_default=True,
              help="Specular cube face size.")
@click.option("--vs-cmft", "vs_cmft", is_flag=True,
              help="Instead: bakery ibl against cmft's radiance filter (on PATH, or "
                   "BAKERY_CMFT) on the same .hdr, whole processes: CPU, peak memory, and the "
                   "check's share of the filter with its errors.")
@click.option("--source", type=click.Path(exists=True, dir_okay=False),
              help="With --vs-cmft: the lat-long .hdr (default: an analytic sky of 4 x --size "
                   "by 2 x --size).")
@click.option("--repeat", default=3, show_default=True,
              help="With --vs-cmft or --sheen: runs of each, the best taken.")
@click.option("--sheen", "sheen", is_flag=True,
              help="Instead: the Charlie sheen cube and table against numpy float64 "
                   "references (source faces --size, sheen faces --out).")
@click.option("--json", "json_path", type=click.Path())
@click.option("--plot", "plot_path", type=click.Path())
def bench_ibl(size, out_size, vs_cmft, source, repeat, sheen, json_path, plot_path):
    """GGX prefilter: error and time over sample counts vs the brute-force reference."""
    from bakery.bench import ibl

    if size < 8 or out_size < 2:
        raise UsageError("--size must be at least 8 and --out at least 2")
    if sheen:
        result = ibl.sheen(size=size, out=out_size, repeat=repeat,
                           progress=lambda m: click.echo(m, err=True))
        click.echo(ibl.render_sheen(result))
        if json_path:
            ibl.write_json(result, json_path)
        return
    if vs_cmft:
        result = ibl.vs_cmft(source=source, size=size, out=out_size, repeat=repeat,
                             progress=lambda m: click.echo(m, err=True))
        click.echo(ibl.render_vs_cmft(result))
        if json_path:
            ibl.write_json(result, json_path)
        return
    result = ibl.run(size=size, out=out_size, progress=lambda m: click.echo(m, err=True))
    _finish_bench(ibl, result, json_path, plot_path)


@bench.command("recipe")
@click.option("--repeat", default=5, show_default=True, help="Runs per timing.")
@click.option("--products", default=100_000, show_default=True,
              help="Products of the scale benchmark (0: skip it).")
@click.option("--json", "json_path", type=click.Path())
@click.option("--plot", "plot_path", type=click.Path())
def bench_recipe(repeat, products, json_path, plot_path):
    """Start-up, a no-op 20-product run, the runner's overhead, and plan/bake at scale."""
    from bakery.bench import recipe

    result = recipe.run(repeat, progress=lambda m: click.echo(m, err=True), products=products)
    _finish_bench(recipe, result, json_path, plot_path)


@bench.command("transfer")
@click.option("--size", default=2048, show_default=True, type=click.IntRange(16),
              help="Map size.")
@click.option("--level", default=8, show_default=True, type=click.IntRange(2, 9),
              help="Icosphere subdivisions of the high mesh (8: 1.3M triangles).")
@click.option("--ao-rays", default=16, show_default=True, type=click.IntRange(1),
              help="AO rays (Cycles samples) per texel.")
@click.option("--samples-size", default=256, show_default=True, type=click.IntRange(16),
              help="Map size of the supersampling rows.")
@click.option("--repeat", default=3, show_default=True, type=click.IntRange(1),
              help="Bakes per supersampling row and multi-part case (the best is kept).")
@click.option("--parts-size", default=1024, show_default=True, type=click.IntRange(0),
              help="Map size of the multi-part section (0: skip it).")
@click.option("--parts-level", default=7, show_default=True, type=click.IntRange(2, 8),
              help="Icosphere subdivisions of each high part (7: 327,680 triangles).")
@click.option("--json", "json_path", type=click.Path())
@click.option("--plot", "plot_path", type=click.Path())
def bench_transfer(size, level, ao_rays, samples_size, repeat, parts_size, parts_level,
                   json_path, plot_path):
    """A normal + AO transfer bake against Blender's Cycles (where bpy is installed),
    supersampling rows (--samples 1, 4, 16: time ratio, chart-edge error), and a multi-part
    asset baked with bake groups (--match suffix) against no matching and Cycles."""
    from bakery.bench import transfer

    result = transfer.run(size, level, ao_rays, progress=lambda m: click.echo(m, err=True),
                          samples_size=samples_size, repeat=repeat, parts_size=parts_size,
                          parts_level=parts_level)
    _finish_bench(transfer, result, json_path, plot_path)


@bench.command("pipeline")
@click.option("--jobs", "-j", default=2, show_default=True, type=click.IntRange(1),
              help="make -j N.")
@click.option("--repeat", default=3, show_default=True, help="Runs per single command.")
@click.option("--no-singles", is_flag=True, help="Only the Makefile pipeline.")
@click.option("--json", "json_path", type=click.Path(), help="Write the results as JSON.")
def bench_pipeline(jobs, repeat, no_singles, json_path):
    """A Makefile of 200 bakery rules (make -j N) and single commands: worker off vs on."""
    from bakery.bench import pipeline

    try:
        result = pipeline.run(jobs, repeat, not no_singles,
                              progress=lambda m: click.echo(m, err=True))
    except RuntimeError as exc:
        raise UsageError(str(exc)) from None
    _finish_bench(pipeline, result, json_path, None)


@bench.command("memory")
@click.option("--sizes", default="2048,8192", show_default=True,
              help="Comma-separated sizes (normal and object-space maps; panorama width).")
@click.option("--json", "json_path", type=click.Path())
@click.option("--plot", "plot_path", type=click.Path())
def bench_memory(sizes, json_path, plot_path):
    """Peak memory per texel of the normal, cube map and object-space bakes."""
    from bakery.bench import memory

    result = memory.run(_sizes(sizes), progress=lambda m: click.echo(m, err=True))
    _finish_bench(memory, result, json_path, plot_path)


@bench.command("batch")
@click.option("--products", default=40, show_default=True, type=click.IntRange(2),
              help="Products of the batch recipe.")
@click.option("--size", default=128, show_default=True, type=click.IntRange(8),
              help="Height map size of each product.")
@click.option("--scale", default=10_000, show_default=True, type=click.IntRange(0),
              help="Products of the no-op/state scale run (0: skip it).")
@click.option("--json", "json_path", type=click.Path())
@click.option("--plot", "plot_path", type=click.Path())
def bench_batch(products, size, scale, json_path, plot_path):
    """A batch recipe through local -j1/-j2, Dask with 2 workers and the cache in a fresh
    clone, against direct calls; a no-op run at scale."""
    from bakery.bench import batch

    result = batch.run(products, size, scale, progress=lambda m: click.echo(m, err=True))
    _finish_bench(batch, result, json_path, plot_path)
