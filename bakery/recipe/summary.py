"""How a run is shown: one line per product, the JSON run report, the Make depfile."""

from __future__ import annotations

import json
import os
import re

from bakery.recipe.run import RunResult, Status

#: The figures a product's summary line shows, when its report has them.
MAIN_FIGURES = ("encoding_error_max_deg", "mean_radiance_rel_error", "coverage", "charts",
                "utilization", "offset_max")
#: Statuses whose line is printed after the run (the others are printed as they happen).
SHOWN_AFTER = (Status.UP_TO_DATE, Status.LEFT_OUT, Status.WOULD_RUN)


def summary_line(o) -> str:
    """One line per product: status, time, its main error figure, NaN texels fixed."""
    text = f"{o.status:>10}  {o.name}"
    if o.status in (Status.RAN, Status.CACHED, Status.FAILED):
        text += f"  {o.seconds:.2f}s"
    if o.report is not None:
        figs = [f"{k}={o.report.figures[k]:.4g}" for k in MAIN_FIGURES
                if isinstance(o.report.figures.get(k), int | float)]   # not a tile's table
        fixed = {k: v for k, v in o.report.counts.items() if "nonfinite" in k and v}
        figs += [f"{k}={v}" for k, v in fixed.items()]
        if figs:
            text += "  " + " ".join(figs)
    if o.status in (Status.UP_TO_DATE, Status.LEFT_OUT, Status.SKIPPED, Status.WOULD_RUN) or \
            (o.status in (Status.RAN, Status.CACHED) and o.reason != "never built"):
        text += f"  ({o.reason})"
    if o.error:
        text += "\n            " + o.error.replace("\n", "\n            ")
    return text


def run_report(result: RunResult) -> dict:
    """The JSON report of a whole run (``bakery bake --report``)."""
    return {"products": [{"name": o.name, "status": str(o.status), "reason": o.reason,
                          "seconds": o.seconds, "error": o.error or None,
                          "report": o.report.to_dict() if o.report is not None else None}
                         for o in result.outcomes], "files_read": result.files_read,
            "exit_code": result.exit_code}


#: Characters GNU make reads specially in a rule's targets and prerequisites, written with
#: a backslash before them (and the backslashes just before one doubled): word separators,
#: comments, the target separator, wildcards and the order-only bar; ``%`` too among targets,
#: where it would make a pattern rule (among prerequisites make reads it as it is).
_MAKE_QUOTED = re.compile(r"(\\*)([ \t#:*?\[\]|])")
_MAKE_QUOTED_TARGET = re.compile(r"(\\*)([ \t#:*?\[\]|%])")
_MAKE_PLAIN = re.compile(r"[^\s#:*?\[\]|%$=\\;]*")


def make_word(path: str, *, target: bool = False) -> str:
    """``path`` as one word of a GNU make rule (a target when ``target``, else a
    prerequisite): special characters behind a backslash, ``$`` as ``$$``, ``=`` as
    ``$(firstword =)`` (a bare one would make the line a variable assignment).

    A path no quoting expresses is refused (:class:`OutputError`, naming it): a newline
    ends a rule, a ``;`` starts its recipe, a trailing backslash joins the next word, a
    ``|`` starts order-only prerequisites and a tab is read as a space whatever the
    quoting (GNU make 4.3)."""
    if _MAKE_PLAIN.fullmatch(path):
        return path
    from bakery.errors import OutputError

    what = "a newline" if "\n" in path else "a ';'" if ";" in path else \
        "a '|'" if "|" in path else "a tab" if "\t" in path else \
        "a trailing backslash" if path.endswith("\\") else None
    if what:
        raise OutputError(f"--depfile: the path {path!r} contains {what}, which a Make "
                          "depfile cannot express",
                          hint="rename the file, or bake without --depfile")
    quoted = (_MAKE_QUOTED_TARGET if target else _MAKE_QUOTED).sub(
        lambda m: m.group(1) * 2 + "\\" + m.group(2), path)
    return quoted.replace("$", "$$").replace("=", "$(firstword =)")


def depfile_text(result: RunResult, target: str | None = None) -> str:
    """A GNU make depfile: the outputs of the products that ran or were up to date (or
    ``target``, as gcc's -MT) depend on every file the run read (recipe and inputs) and on
    the folders its globs listed; each of those has an empty rule of its own (gcc's -MP).
    Paths are quoted by :func:`make_word`; one it cannot express is refused, naming it."""
    targets = [target] if target else [os.path.realpath(p) for o in result.outcomes
                                       for p in result.outputs.get(o.name, [])]
    # as gcc's -MP: an empty rule per prerequisite, so that a deleted input (a file taken out
    # of a globbed folder) makes the target out of date instead of stopping make
    phony = "".join(f"\n{make_word(f, target=True)}:\n" for f in result.files_read)
    return " ".join(make_word(t, target=True) for t in targets) + ": " + " \\\n  ".join(
        make_word(f) for f in result.files_read) + "\n" + phony


def check_depfile_paths(recipe, targets: list[str] | None, target: str | None = None) -> None:
    """Before a run: refuse (as :func:`make_word` does) a depfile that could not name the
    recipe, an input or an output of the products ``targets`` need, so nothing is baked for
    a depfile that cannot be written."""
    from bakery.recipe.graph import needed
    from bakery.recipe.plan import input_files
    from bakery.registry import MipFamily

    make_word(os.fspath(recipe.path))
    if target is not None:
        make_word(target, target=True)
    for name in needed(recipe, targets):
        product = recipe.products[name]
        for slot in product.inputs:
            for path in input_files(recipe, product, slot):
                make_word(os.fspath(path))
        if target is None:
            for out in product.all_outputs:
                make_word(os.fspath(out.base if isinstance(out, MipFamily) else out),
                          target=True)


def write_depfile(path, result: RunResult, target: str | None = None) -> None:
    from bakery.io.files import write_text

    write_text(path, depfile_text(result, target))


def write_run_report(path, result: RunResult) -> None:
    from bakery.io.files import write_text

    write_text(path, json.dumps(run_report(result), indent=2, sort_keys=True) + "\n")
