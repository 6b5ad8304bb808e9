"""``bakery test``: bake a recipe's expected products into a scratch folder and compare them
with their goldens (see :mod:`bakery.regress` for the metrics)."""

from __future__ import annotations

import copy
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from bakery.recipe.model import Recipe


@dataclass
class Check:
    """One ``expect:`` entry's result. ``diff``: the difference image kept in ``diff_dir``;
    ``metric`` and ``tolerances`` (each threshold the metric read, defaults included);
    ``files``: the (output, golden) pair of the first failing part, and ``diff_image`` its
    difference image (in ``diff_dir``, or in the scratch folder while ``inspect`` runs)."""

    recipe: str
    product: str
    golden: str
    ok: bool
    message: str
    figures: dict
    diff: str | None = None
    updated: bool = False
    metric: str = ""
    tolerances: dict = field(default_factory=dict)
    files: tuple[str, str] | None = None
    diff_image: str | None = None


def retarget(recipe: Recipe, root: Path) -> Recipe:
    """A copy of ``recipe`` whose outputs go under ``root`` (same relative paths)."""
    out = copy.deepcopy(recipe)

    def move(p: Path) -> Path:
        try:
            return root / p.relative_to(recipe.root)
        except ValueError:
            return root / "_outside" / p.name

    for product in out.products.values():
        product.output = move(product.output)
        product.extra_outputs = {k: move(v) for k, v in product.extra_outputs.items()}
        product.moved()
    return out


def find_recipes(paths) -> list[Path]:
    """Recipe files among ``paths``: files as given, folders searched for recipe ``*.yaml``."""
    found = []
    for p in map(Path, paths):
        if p.is_dir():
            found += sorted(q for q in p.rglob("*.yaml") if looks_like_recipe(q))
        else:
            found.append(p)
    return found


def looks_like_recipe(path: Path, *, with_expect: bool = False) -> bool:
    """Folders may hold other YAML: take files with top-level version and products keys
    (and, ``with_expect``, at least one ``expect:``)."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return False
    lines = text.splitlines()
    return (any(line.startswith("version:") for line in lines)
            and any(line.startswith("products:") for line in lines)
            and (not with_expect or "expect:" in text))


def compared_files(output: Path, golden: Path, family) -> list[tuple[Path, Path]]:
    """The (output file, golden file) pairs an ``expect:`` entry compares.

    ``family``: the files the product's main output is written as (its declaration's,
    mip levels included) -- the output itself, or several files named ``{stem}_{part}{ext}``
    (a cube map's ``faces`` layout: ``sky_px.exr`` ...), and their mip levels
    ``..._mip1{ext}``. Each is paired with the golden of the same part and level
    (``{golden stem}_{part}{golden ext}``); a mip level the golden has and the output
    lacks is paired with the output file that is missing, so the check fails."""
    from bakery.values import mip_base

    def golden_of(path: Path) -> Path:
        return golden.with_name(golden.stem + path.stem[len(output.stem):] + golden.suffix)

    members = sorted({Path(p) for p in family or ()} or {output})
    pairs = [(p, golden_of(p)) for p in members]
    have = {g for _, g in pairs}
    bases = {g for g in have if mip_base(g) is None}
    try:
        names = sorted(os.listdir(golden.parent))
    except OSError:
        names = []
    for name in names:
        extra = golden.parent / name
        if extra not in have and mip_base(extra) in bases:
            pairs.append((output.with_name(output.stem + extra.stem[len(golden.stem):] +
                                           output.suffix), extra))
    return pairs


def _family(product, written) -> list[Path]:
    """The files ``product`` wrote as its main output (not its further outputs)."""
    from bakery.registry.spec import MipFamily

    declared = product.op.output_files(product.output, product.resolved_params)
    extra = {Path(p) for p in product.extra_outputs.values()} if getattr(
        product, "extra_outputs", None) else set()
    written = [Path(p) for p in written or ()]
    family = []
    for item in declared:
        if isinstance(item, MipFamily):
            family += [p for p in written if item.matches(p)]
        elif Path(item) not in extra and Path(item).exists():
            family.append(Path(item))
    return family


def check_recipe(path: Path, *, update_goldens: bool = False, diff_dir: Path | None = None,
                 work_dir: Path | None = None, jobs: int = 1,
                 inspect=None) -> tuple[list[Check], object]:
    """Bake the products with ``expect`` (and what they need); compare or update goldens.

    The products bake in ``work_dir``, or in a scratch folder (``bakery-test-*`` in the
    temporary folder) removed when the check ends, whatever its result; difference images
    of failures (and a copy of the failing output) are written to ``diff_dir`` when given.
    ``inspect(checks, result, recipe)``, when given, is called while the outputs are still in
    the scratch folder (``recipe`` the copy retargeted there; without ``diff_dir`` the
    difference images are written into the scratch folder for it)."""
    from bakery.recipe import load_recipe

    recipe = load_recipe(path)
    targets = [n for n, p in recipe.products.items() if p.expect]
    if not targets:
        return [], None
    scratch = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="bakery-test-"))
    try:
        checks, result, moved = _check(path, recipe, targets, scratch, update_goldens,
                                       diff_dir, jobs, inspect is not None)
        if inspect is not None:
            inspect(checks, result, moved)
        return checks, result
    finally:
        if work_dir is None:
            shutil.rmtree(scratch, ignore_errors=True)


def _check(path, recipe, targets, scratch, update_goldens, diff_dir, jobs, inspected):
    from bakery.errors import BakeryError
    from bakery.io.files import write_bytes_atomic
    from bakery.recipe.run import run
    from bakery.regress import compare, write_diff

    moved = retarget(recipe, scratch)
    result = run(moved, targets, jobs=jobs, keep_going=True, state_dir=scratch)
    outcomes = {o.name: o for o in result.outcomes}
    checks = []
    for name in targets:
        product = moved.products[name]
        outcome = outcomes[name]
        written = getattr(outcome.report, "outputs", None)
        for expect in product.expect:
            golden = Path(expect["golden"])
            if outcome.status != "ran":
                checks.append(Check(str(path), name, str(golden), False,
                                    f"not baked: {outcome.status} ({outcome.error or outcome.reason})",
                                    {}))
                continue
            pairs = compared_files(product.output, golden, _family(product, written))
            if update_goldens:
                try:
                    for output, gold in pairs:
                        gold.parent.mkdir(parents=True, exist_ok=True)
                        write_bytes_atomic(gold, output.read_bytes())
                except (OSError, BakeryError) as exc:   # the other goldens are still written
                    checks.append(Check(str(path), name, str(golden), False,
                                        f"golden not updated: {exc}", {}))
                    continue
                checks.append(Check(str(path), name, str(golden), True, "golden updated", {},
                                    updated=True))
                continue
            scratch_diffs = None if diff_dir is not None or not inspected else \
                scratch / "_differences"
            checks.append(_compare_pairs(path, name, golden, pairs, expect, product, diff_dir,
                                         compare, write_diff, scratch_diffs))
    return checks, result, moved


def _compare_pairs(path, name, golden, pairs, expect, product, diff_dir, compare, write_diff,
                   scratch_diffs=None):
    """One check of an ``expect:`` entry over its file pairs (every part must pass);
    ``scratch_diffs``: the folder for difference images when there is no ``diff_dir``."""
    from bakery.regress import METRIC_KEYS

    figures: dict = {}
    messages, diff, metric, files, diff_image = [], None, "", None, None
    for output, gold in pairs:
        cmp = compare(output, {**expect, "golden": str(gold)},
                      product.op.output_kind(product.resolved_params))
        metric = metric or (cmp.metric if cmp.metric in METRIC_KEYS else "")
        part = output.stem[len(product.output.stem):] if len(pairs) > 1 else ""
        for key, value in cmp.figures.items():   # the worst part's figure
            figures[key] = max(figures.get(key, value), value)
        if cmp.ok:
            continue
        messages.append(f"{output.name}: {cmp.message}" if part else cmp.message)
        files = files or (str(output), str(gold))
        safe = name.replace("[", "_").replace("]", "_").replace(os.sep, "_") + part
        if cmp.diff is not None and diff_dir is not None:
            ddir = Path(diff_dir)
            written = write_diff(ddir / f"{safe}.diff.png", cmp.diff)
            shutil.copyfile(output, ddir / f"{safe}.output{output.suffix}")
            diff = diff or written
            diff_image = diff_image or written
        elif cmp.diff is not None and scratch_diffs is not None:
            scratch_diffs.mkdir(exist_ok=True)
            diff_image = diff_image or write_diff(scratch_diffs / f"{safe}.diff.png", cmp.diff)
    tolerances = {k: expect.get(k, default) for k, default in METRIC_KEYS.get(metric, {}).items()
                  if expect.get(k, default) is not None}
    return Check(str(path), name, str(golden), not messages, "; ".join(messages), figures, diff,
                 metric=metric, tolerances=tolerances, files=files, diff_image=diff_image)
