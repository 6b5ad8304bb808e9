"""The command line: parse, call one function of :mod:`bakery.bakes`, report, exit.

Exit codes are owned by :mod:`bakery.errors` and listed in README.md.
Heavy packages (OpenImageIO, trimesh, xatlas, numba) are imported inside the
functions that need them, so ``bakery --help`` answers fast.
"""

from __future__ import annotations

import json
import sys
import traceback

import click

from bakery import __version__
from bakery.errors import BakeryError, UsageError


class _State:
    verbose = False


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="bakery")
@click.option("-v", "--verbose", is_flag=True, help="Show tracebacks of errors.")
def cli(verbose: bool) -> None:
    """bakery: offline texture baking (normal maps, cube maps, mesh bakes).

    Exit codes: 0 ok, 1 internal error, 2 usage, 3 recipe, 4 input, 5 bake,
    6 output, 7 expectation failed (bakery test).
    """
    _State.verbose = verbose


def _emit_report(report, report_path: str | None, quiet: bool) -> None:
    if report_path:
        from bakery.io.files import write_text_atomic

        write_text_atomic(report_path, report.to_json() + "\n")
    if not quiet:
        click.echo(report.render(), err=True)


@cli.command()
@click.argument("path", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print JSON for machines.")
def info(path: str, as_json: bool) -> None:
    """Print size, channels, depth, colour space and statistics of an image."""
    from bakery.bakes import describe_image

    desc = describe_image(path)
    if as_json:
        click.echo(json.dumps(desc, indent=2))
        return
    click.echo(f"{desc['path']}: {desc['format']} {desc['width']} x {desc['height']}, "
               f"{desc['channels']} channels ({','.join(desc['channel_names'])}), "
               f"{desc['depth']}, colour space {desc['colorspace'] or 'unknown'}"
               + (f", {desc['subimages']} subimages" if desc["subimages"] > 1 else ""))
    for ch in desc["channel_stats"]:
        if ch["min"] is None:
            click.echo(f"  {ch['name']:>6}: no finite values")
        else:
            click.echo(f"  {ch['name']:>6}: min {ch['min']:.6g}  max {ch['max']:.6g}  "
                       f"mean {ch['mean']:.6g}")
    click.echo(f"  non-finite texels: {desc['nan_texels']} NaN, {desc['inf_texels']} Inf")


# The allowed values live once, in the ops; the CLI reuses them as its choices.
# They are repeated here only as literals so that `bakery --help` needs no numpy.
_KERNELS = ("central", "forward", "sobel", "scharr", "central4", "spectral")
_BORDERS = ("clamp", "wrap")
_GREENS = ("opengl", "directx")
_CHANNELS = ("r", "g", "b", "a", "luminance")
_DEPTHS = ("8", "16", "half", "float")
_LATLONG = ("unity", "gltf", "openexr", "cmft")
_FILTERS = ("auto", "bilinear", "supersample", "area")
_LAYOUTS = ("faces", "hcross", "vcross", "vcross-fnz", "strip", "vstrip", "exr-parts")
_COLORSPACES = ("auto", "srgb", "linear")


def _report_options(f):
    f = click.option("--report", "report_path", type=click.Path(dir_okay=False),
                     help="Also write the report as JSON to this file.")(f)
    f = click.option("-q", "--quiet", is_flag=True, help="Print no summary.")(f)
    return f


@cli.command()
@click.argument("height", type=click.Path(dir_okay=False), required=False)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Output normal map (.png: unsigned (n+1)/2; .exr: signed).")
@click.option("--space", type=click.Choice(("tangent", "object")), default="tangent",
              show_default=True, help="object: bake through the tangent frames of --mesh.")
@click.option("--mesh", type=click.Path(dir_okay=False), default=None,
              help="Mesh for --space object (OBJ, PLY, glTF/GLB, STL, OFF).")
@click.option("--tangent-map", type=click.Path(dir_okay=False), default=None,
              help="--space object: convert this tangent-space map instead of a height.")
@click.option("--size", type=int, default=None,
              help="--space object: bake size (default: the input map's, else 1024).")
@click.option("--padding", type=int, default=8, show_default=True,
              help="--space object: texels of edge padding around charts (-1: fill all).")
@click.option("--axes", default="x,y,z", show_default=True,
              help="--space object: the mesh axes stored as R,G,B, e.g. x,z,-y.")
@click.option("--supersample", type=int, default=1, show_default=True,
              help="--space object: K x K samples per texel.")
@click.option("--coverage", "coverage_path", type=click.Path(dir_okay=False), default=None,
              help="--space object: also write the coverage mask (1 = covered texel).")
@click.option("--if-no-uvs", type=click.Choice(("unwrap", "refuse")), default="unwrap",
              show_default=True, help="--space object: a mesh without UVs is unwrapped first, or refused.")
@click.option("--scale", type=float, default=1.0, show_default=True,
              help="Bump scale s in height units per UV unit: n = normalize(-s dh/du, -s dh/dv, 1).")
@click.option("--per-texel-strength", type=float, default=None,
              help="Compatibility mode (GIMP, Unity importer): strength per texel slope, "
                   "replaces --scale; depends on resolution.")
@click.option("--kernel", type=click.Choice(_KERNELS), default="central", show_default=True,
              help="Derivative kernel, each normalised to slope per texel.")
@click.option("--border", type=click.Choice(_BORDERS), default="clamp", show_default=True,
              help="Border rule: wrap for tiling textures.")
@click.option("--convention", type=click.Choice(_GREENS), default="opengl", show_default=True,
              help="Green sign: opengl (+Y up) or directx (-Y).")
@click.option("--channel", type=click.Choice(_CHANNELS), default="r", show_default=True,
              help="Height channel (r is the first channel).")
@click.option("--invert", is_flag=True, help="Negate the height (depth maps).")
@click.option("--presmooth", type=float, default=0.0, show_default=True,
              help="Gaussian sigma in texels applied to the height first (cures 8-bit banding).")
@click.option("--depth", type=click.Choice(_DEPTHS), default=None,
              help="Sample type: 8/16 for PNG (default 8), half/float for EXR (default half).")
@click.option("--xy", is_flag=True, help="Store X and Y only (engines rebuild Z); PNG keeps B=0.")
@click.option("--mips", is_flag=True, help="Also write OUT_mip1 ... OUT_mipN, each renormalised.")
@click.option("--compression", default=None, help="EXR compression (default zip, lossless) or PNG zlib level 0-9 (default 6).")
@click.option("--on-nonfinite", type=click.Choice(("fill", "error")), default="fill",
              show_default=True, help="NaN/Inf heights: fill from the nearest finite texel, or fail.")
@_report_options
def normal(height, output, space, mesh, tangent_map, size, padding, axes, supersample,
           coverage_path, if_no_uvs, scale, per_texel_strength, kernel, border, convention, channel,
           invert, presmooth, depth, xy, mips, compression, on_nonfinite, report_path, quiet):
    """Convert a HEIGHT map to a normal map (tangent space, or object space with --mesh).

    With --space object and no HEIGHT, bakes the mesh's own normals (or
    converts --tangent-map).
    """
    from bakery.ops.normals import NormalOptions

    options = NormalOptions(scale=scale, per_texel_strength=per_texel_strength, kernel=kernel,
                            border=border, green=convention, presmooth=presmooth)
    if space == "object":
        from bakery.bakes import bake_object_normal

        if mesh is None:
            raise UsageError("--space object needs --mesh MESH")
        if xy or mips:
            raise UsageError("--xy and --mips apply to tangent-space maps only")
        report = bake_object_normal(output, mesh_path=mesh, height_path=height,
                                    tangent_map_path=tangent_map, size=size, padding=padding,
                                    axes=axes, supersample=supersample, options=options,
                                    channel=channel, invert=invert, if_no_uvs=if_no_uvs,
                                    depth=depth, compression=compression,
                                    coverage_path=coverage_path)
    else:
        from bakery.bakes import bake_normal

        if height is None:
            raise UsageError("bakery normal needs a HEIGHT map (or --space object --mesh MESH)")
        if mesh or tangent_map or coverage_path:
            raise UsageError("--mesh, --tangent-map and --coverage need --space object")
        report = bake_normal(height, output, options=options, channel=channel, invert=invert,
                             depth=depth, xy=xy, mips=mips, compression=compression,
                             on_nonfinite=on_nonfinite)
    _emit_report(report, report_path, quiet)


@cli.command()
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Unwrapped mesh (.obj, .ply, .glb).")
@click.option("--resolution", type=int, default=1024, show_default=True,
              help="Atlas size in texels; UVs are expressed in exactly this size.")
@click.option("--padding", type=int, default=2, show_default=True, help="Texels between charts.")
@click.option("--texels-per-unit", type=float, default=0.0, show_default=True,
              help="Texel density in the mesh's unit box (0: fit the resolution).")
@click.option("--rotate/--no-rotate", default=True, show_default=True,
              help="Rotate charts for a tighter pack.")
@click.option("--brute-force", is_flag=True, help="Slower, tighter packing.")
@click.option("--max-chart-area", type=float, default=0.0, show_default=True,
              help="Largest chart area in the unit box (0: no limit).")
@click.option("--block-align", is_flag=True, help="Align charts to 4x4 texel blocks.")
@click.option("--timeout", type=float, default=600.0, show_default=True,
              help="Seconds xatlas may run (in a child process).")
@click.option("--preview", "preview_path", type=click.Path(dir_okay=False), default=None,
              help="Also write a PNG picture of the UV layout.")
@_report_options
def unwrap(mesh, output, resolution, padding, texels_per_unit, rotate, brute_force,
           max_chart_area, block_align, timeout, preview_path, report_path, quiet):
    """Unwrap MESH into a UV atlas with xatlas."""
    from bakery.bakes import bake_unwrap
    from bakery.ops.unwrap import UnwrapOptions

    options = UnwrapOptions(resolution=resolution, padding=padding,
                            texels_per_unit=texels_per_unit, rotate=rotate,
                            brute_force=brute_force, max_chart_area=max_chart_area,
                            block_align=block_align, timeout_s=timeout)
    report = bake_unwrap(mesh, output, options=options, preview_path=preview_path)
    _emit_report(report, report_path, quiet)


@cli.command()
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.argument("height", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Displaced mesh (.obj, .ply, .glb).")
@click.option("--scale", type=float, required=True, help="s in p' = p + s (h - midlevel) n.")
@click.option("--midlevel", type=float, default=0.0, show_default=True)
@click.option("--subdivide", type=float, default=None,
              help="First split triangles until no edge is longer than this (mesh units).")
@click.option("--border", type=click.Choice(_BORDERS), default="clamp", show_default=True,
              help="How the height is sampled beyond its border.")
@click.option("--channel", type=click.Choice(_CHANNELS), default="r", show_default=True)
@click.option("--invert", is_flag=True, help="Negate the height.")
@_report_options
def displace(mesh, height, output, scale, midlevel, subdivide, border, channel, invert,
             report_path, quiet):
    """Displace MESH along its welded normals by a HEIGHT map."""
    from bakery.bakes import bake_displace

    report = bake_displace(mesh, height, output, scale=scale, midlevel=midlevel,
                           subdivide=subdivide, border=border, channel=channel, invert=invert)
    _emit_report(report, report_path, quiet)


def _env_options(f):
    f = click.option("--convention", type=click.Choice(_LATLONG), default="unity",
                     show_default=True, help="Lat-long longitude convention.")(f)
    f = click.option("--rotate", type=float, default=0.0, show_default=True,
                     help="Turn the environment by DEGREES about +Y (+X towards -Z).")(f)
    f = click.option("--face-names", default="px,nx,py,ny,pz,nz", show_default=True,
                     help="Names of the six faces (+X,-X,+Y,-Y,+Z,-Z) in file and part names.")(f)
    f = click.option("--colorspace", type=click.Choice(_COLORSPACES), default="auto",
                     show_default=True,
                     help="Encoding of the input: auto = sRGB for 8/16-bit files tagged sRGB.")(f)
    return f


@cli.command()
@click.argument("equirect", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Output path; with --layout faces, OUT_px.ext ... OUT_nz.ext.")
@click.option("--size", type=int, required=True, help="Face size N (texels).")
@click.option("--layout", type=click.Choice(_LAYOUTS), default="faces", show_default=True)
@click.option("--filter", "filter_", type=click.Choice(_FILTERS), default="auto",
              show_default=True, help="auto picks by the source/face size ratio and says which.")
@click.option("--samples", type=int, default=None,
              help="Samples per axis for --filter supersample (default: from the ratio, or 4).")
@click.option("--mips", is_flag=True, help="Also write the mip chain (solid-angle weighted).")
@click.option("--depth", type=click.Choice(_DEPTHS), default=None,
              help="PNG 8/16 (sRGB), EXR half/float (linear); default 8 and half.")
@click.option("--compression", default=None, help="EXR compression or PNG zlib level.")
@_env_options
@_report_options
def cubemap(equirect, output, size, layout, filter_, samples, mips, depth, compression,
            convention, rotate, face_names, colorspace, report_path, quiet):
    """Bake a cube map from an EQUIRECT (lat-long) image."""
    from bakery.bakes import bake_cubemap

    report = bake_cubemap(equirect, output, size=size, convention=convention, rotate=rotate,
                          filter=filter_, samples=samples, layout=layout, mips=mips, depth=depth,
                          compression=compression, face_names=face_names, colorspace=colorspace)
    _emit_report(report, report_path, quiet)


@cli.command()
@click.argument("cube", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False))
@click.option("--layout", type=click.Choice(("auto",) + _LAYOUTS), default="auto",
              show_default=True, help="Layout of CUBE (faces: CUBE_px.ext ... exist).")
@click.option("--width", type=int, default=None, help="Output width (default 4 x face size).")
@click.option("--samples", type=int, default=2, show_default=True,
              help="Samples per axis in each output texel.")
@click.option("--depth", type=click.Choice(_DEPTHS), default=None)
@click.option("--compression", default=None, help="EXR compression or PNG zlib level.")
@_env_options
@_report_options
def equirect(cube, output, layout, width, samples, depth, compression, convention, rotate,
             face_names, colorspace, report_path, quiet):
    """Turn a CUBE map (any layout) back into a lat-long image."""
    from bakery.bakes import bake_equirect

    report = bake_equirect(cube, output, layout=layout, width=width, convention=convention,
                           rotate=rotate, samples=samples, depth=depth, compression=compression,
                           face_names=face_names, colorspace=colorspace)
    _emit_report(report, report_path, quiet)


@cli.command()
@click.argument("cube", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False),
              help="Output image (.png: tone-mapped sRGB; .exr: linear radiance).")
@click.option("--layout", type=click.Choice(("auto",) + _LAYOUTS), default="auto",
              show_default=True)
@click.option("--size", type=int, default=512, show_default=True)
@click.option("--normal-map", type=click.Path(dir_okay=False), default=None,
              help="Tangent-space normal map to bump the sphere with.")
@click.option("--normal-convention", type=click.Choice(_GREENS), default="opengl",
              show_default=True, help="Green sign of --normal-map.")
@click.option("--tiles", type=int, default=4, show_default=True,
              help="Repeats of the normal map around the sphere.")
@click.option("--exposure", type=float, default=0.0, show_default=True, help="EV stops.")
@click.option("--face-names", default="px,nx,py,ny,pz,nz", show_default=True)
@click.option("--colorspace", type=click.Choice(_COLORSPACES), default="auto", show_default=True)
@_report_options
def preview(cube, output, layout, size, normal_map, normal_convention, tiles, exposure,
            face_names, colorspace, report_path, quiet):
    """Render a mirror sphere under a CUBE map (r = 2 (v.n) n - v)."""
    from bakery.bakes import bake_preview

    report = bake_preview(cube, output, layout=layout, size=size, normal_map_path=normal_map,
                          convention_green=normal_convention, exposure=exposure, tiles=tiles,
                          face_names=face_names, colorspace=colorspace)
    _emit_report(report, report_path, quiet)


def _parse_sets(values) -> dict:
    out = {}
    for item in values:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise UsageError(f"--set takes NAME=VALUE, not '{item}'")
        import yaml

        out[name] = yaml.safe_load(text) if text else ""
    return out


def _recipe_options(f):
    f = click.option("--set", "sets", multiple=True, metavar="NAME=VALUE",
                     help="Override a recipe variable (YAML value).")(f)
    return f


@cli.command()
@click.argument("recipe", type=click.Path(dir_okay=False))
@click.argument("products", nargs=-1)
@click.option("--force", is_flag=True, help="Rebake even what is up to date.")
@click.option("-j", "--jobs", type=click.IntRange(1, 64), default=1, show_default=True,
              help="Independent products baked in parallel processes.")
@click.option("--keep-going", is_flag=True,
              help="After a failure, bake everything that does not depend on it.")
@click.option("--dry-run", is_flag=True, help="Say what would run, and why; bake nothing.")
@click.option("--depfile", type=click.Path(dir_okay=False),
              help="Write a Make-style depfile of every file the run read.")
@click.option("--depfile-target", default=None,
              help="The depfile's target (default: every output of the run), as gcc's -MT.")
@_recipe_options
@_report_options
def bake(recipe, products, force, jobs, keep_going, dry_run, depfile, depfile_target, sets,
         report_path, quiet):
    """Bake the PRODUCTS of a RECIPE (all when none are named) and what they need."""
    from bakery.recipe import load_recipe
    from bakery.recipe.run import run, summary_line, write_depfile

    rec = load_recipe(recipe, _parse_sets(sets))
    tty = sys.stderr.isatty() and not quiet
    result = run(rec, list(products) or None, force=force, jobs=jobs, keep_going=keep_going,
                 dry_run=dry_run,
                 progress=None if quiet else (lambda o: click.echo(summary_line(o), err=True)),
                 on_start=(lambda n: click.echo(f"    baking  {n} ...", err=True))
                 if tty else None)
    if not quiet:
        for o in result.outcomes:
            if o.status in ("up to date", "left out", "would run"):
                click.echo(summary_line(o), err=True)
    if depfile and not dry_run:
        write_depfile(depfile, result, rec, depfile_target)
    if report_path:
        _write_run_report(report_path, result)
    if result.exit_code:
        raise SystemExit(result.exit_code)


def _write_run_report(path, result) -> None:
    from bakery.io.files import write_text_atomic

    data = {"products": [{"name": o.name, "status": o.status, "reason": o.reason,
                          "seconds": o.seconds, "error": o.error or None,
                          "report": o.report.to_dict() if o.report is not None else None}
                         for o in result.outcomes], "files_read": result.files_read,
            "exit_code": result.exit_code}
    write_text_atomic(path, json.dumps(data, indent=2, sort_keys=True) + "\n")


@cli.command()
@click.argument("recipe", type=click.Path(dir_okay=False))
@click.argument("products", nargs=-1)
@click.option("--force", is_flag=True, help="Plan as if everything were out of date.")
@_recipe_options
def plan(recipe, products, force, sets):
    """Say what a bake of RECIPE would run, what is up to date, and what is left out."""
    from bakery.recipe import load_recipe
    from bakery.recipe.run import plan as make_plan

    rec = load_recipe(recipe, _parse_sets(sets))
    for step in make_plan(rec, list(products) or None, force=force):
        click.echo(f"{step.action:>10}  {step.name}  ({step.reason})")


@cli.command("test")
@click.argument("recipes", nargs=-1, required=True, type=click.Path())
@click.option("--update-goldens", is_flag=True, help="Accept the new results as goldens.")
@click.option("--diff-dir", type=click.Path(file_okay=False),
              help="Where difference images of failures go (default: the scratch folder).")
@click.option("-j", "--jobs", type=click.IntRange(1, 64), default=1, show_default=True)
def test_recipes(recipes, update_goldens, diff_dir, jobs):
    """Bake RECIPES (files or folders of *.yaml) and compare products with their goldens."""
    from bakery.errors import ExpectationError
    from bakery.recipe.check import check_recipe, find_recipes

    failures = total = 0
    for path in find_recipes(recipes):
        checks, _ = check_recipe(path, update_goldens=update_goldens, diff_dir=diff_dir,
                                 jobs=jobs)
        for c in checks:
            total += 1
            figs = " ".join(f"{k}={v:.4g}" for k, v in c.figures.items())
            status = "UPDATED" if c.updated else "PASS" if c.ok else "FAIL"
            click.echo(f"{status:>7}  {path}::{c.product}  {figs}")
            if not c.ok:
                failures += 1
                click.echo(f"         {c.message}")
                if c.diff:
                    click.echo(f"         difference image: {c.diff}")
    click.echo(f"{total - failures} passed, {failures} failed")
    if failures:
        raise ExpectationError(f"{failures} of {total} expectations failed")
    if total == 0:
        raise UsageError("no product with an 'expect:' entry in " + ", ".join(recipes))


@cli.command()
def schema():
    """Print the JSON Schema of recipes (for editors)."""
    from bakery.recipe.schema import json_schema

    click.echo(json.dumps(json_schema(), indent=2))


@cli.group()
def bench() -> None:
    """Benchmarks: time against a baseline measured in the same run, with errors."""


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
        f = click.option("--json", "json_path", type=click.Path(dir_okay=False),
                         help="Write the results as JSON.")(f)
        f = click.option("--plot", "plot_path", type=click.Path(dir_okay=False),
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
    from bakery.bench import normals as mod

    result = mod.run(_sizes(sizes), repeat, progress=lambda m: click.echo(m, err=True))
    _finish_bench(mod, result, json_path, plot_path)


@bench.command("cubemap")
@_bench_options("64,256,1024")
def bench_cubemap(sizes, repeat, json_path, plot_path):
    """Filters x face sizes: time vs py360convert's e2c, RMS error vs analytic truth."""
    from bakery.bench import cubemap as mod

    result = mod.run(_sizes(sizes), repeat, progress=lambda m: click.echo(m, err=True))
    _finish_bench(mod, result, json_path, plot_path)


@bench.command("mesh")
@click.option("--size", default=2048, show_default=True, help="Object-space map size.")
@click.option("--repeat", default=3, show_default=True, help="Runs per timing.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False))
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False))
def bench_mesh(size, repeat, json_path, plot_path):
    """Unwrap vs bare xatlas; raster + object-space bake of a 100k-triangle sphere."""
    from bakery.bench import mesh as mod

    if size < 16:
        raise UsageError(f"--size must be at least 16, not {size}")
    result = mod.run(size, repeat, progress=lambda m: click.echo(m, err=True))
    _finish_bench(mod, result, json_path, plot_path)


@bench.command("recipe")
@click.option("--repeat", default=5, show_default=True, help="Runs per timing.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False))
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False))
def bench_recipe(repeat, json_path, plot_path):
    """Start-up, a no-op 20-product run, and the runner's overhead over direct calls."""
    from bakery.bench import recipe as mod

    result = mod.run(repeat, progress=lambda m: click.echo(m, err=True))
    _finish_bench(mod, result, json_path, plot_path)


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the CLI and map exceptions to documented exit codes."""
    try:
        cli.main(args=argv, prog_name="bakery", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("bakery: aborted", err=True)
        sys.exit(130)
    except click.ClickException as exc:  # usage errors of click itself
        exc.show()
        sys.exit(UsageError.exit_code)
    except BakeryError as exc:
        if _State.verbose:
            traceback.print_exc()
        click.echo(f"bakery: {exc.kind}: {exc}", err=True)
        sys.exit(exc.exit_code)
    except KeyboardInterrupt:
        click.echo("bakery: interrupted", err=True)
        sys.exit(130)
    except Exception:  # noqa: BLE001 -- a bug: say so, show the traceback on request
        if _State.verbose:
            traceback.print_exc()
        else:
            exc_type, exc_value, _ = sys.exc_info()
            click.echo(f"bakery: internal error: {exc_type.__name__}: {exc_value}\n"
                       "  hint: rerun with --verbose for the traceback and report it", err=True)
        sys.exit(BakeryError.exit_code)
    sys.exit(0)
