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
    6 output.
    """
    _State.verbose = verbose


def _emit_report(report, report_path: str | None, quiet: bool) -> None:
    if report_path:
        from pathlib import Path

        Path(report_path).write_text(report.to_json() + "\n")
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
    except Exception:  # a bug: say so, show the traceback on request
        if _State.verbose:
            traceback.print_exc()
        else:
            exc_type, exc_value, _ = sys.exc_info()
            click.echo(f"bakery: internal error: {exc_type.__name__}: {exc_value}\n"
                       "  hint: rerun with --verbose for the traceback and report it", err=True)
        sys.exit(BakeryError.exit_code)
    sys.exit(0)
