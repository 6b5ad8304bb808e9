"""``bakery test``: bake a recipe's expected products into a scratch folder and compare them
with their goldens (see :mod:`bakery.regress` for the metrics)."""

from __future__ import annotations

import copy
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

from bakery.recipe.schema import Recipe


@dataclass
class Check:
    recipe: str
    product: str
    golden: str
    ok: bool
    message: str
    figures: dict
    diff: str | None = None
    updated: bool = False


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


def check_recipe(path: Path, *, update_goldens: bool = False, diff_dir: Path | None = None,
                 work_dir: Path | None = None, jobs: int = 1) -> tuple[list[Check], object]:
    """Bake the products with ``expect`` (and what they need); compare or update goldens."""
    from bakery.io.files import write_bytes_atomic
    from bakery.recipe import load_recipe
    from bakery.recipe.run import run
    from bakery.regress import compare, write_diff

    recipe = load_recipe(path)
    targets = [n for n, p in recipe.products.items() if p.expect]
    if not targets:
        return [], None
    scratch = Path(work_dir) if work_dir else Path(tempfile.mkdtemp(prefix="bakery-test-"))
    moved = retarget(recipe, scratch)
    result = run(moved, targets, jobs=jobs, keep_going=True, state_dir=scratch)
    outcomes = {o.name: o for o in result.outcomes}
    checks = []
    for name in targets:
        product = moved.products[name]
        outcome = outcomes[name]
        for expect in product.expect:
            golden = Path(expect["golden"])
            if outcome.status != "ran":
                checks.append(Check(str(path), name, str(golden), False,
                                    f"not baked: {outcome.status} ({outcome.error or outcome.reason})",
                                    {}))
                continue
            if update_goldens:
                golden.parent.mkdir(parents=True, exist_ok=True)
                write_bytes_atomic(golden, product.output.read_bytes())
                checks.append(Check(str(path), name, str(golden), True, "golden updated", {},
                                    updated=True))
                continue
            cmp = compare(product.output, expect, product.op.name)
            diff = None
            if not cmp.ok and cmp.diff is not None:
                ddir = Path(diff_dir) if diff_dir else scratch / "diffs"
                safe = name.replace("[", "_").replace("]", "_").replace(os.sep, "_")
                diff = write_diff(ddir / f"{safe}.diff.png", cmp.diff)
                shutil.copyfile(product.output, ddir / f"{safe}.output{product.output.suffix}")
            checks.append(Check(str(path), name, str(golden), cmp.ok, cmp.message,
                                cmp.figures, diff))
    if work_dir is None and all(c.ok for c in checks):
        shutil.rmtree(scratch, ignore_errors=True)
    return checks, result
