"""Confinement: a recipe's outputs stay inside its folder tree, or inside a folder it names
under ``allow_outside:`` or that ``bakery bake --allow-outside DIR`` names, so that someone
else's recipe cannot write over ``../../`` or absolute paths without saying so."""

from __future__ import annotations

import functools
import os
from pathlib import Path

from bakery.io.paths import Resolver
from bakery.recipe.load import Document
from bakery.recipe.problems import Problems, recipe_error


def allowed_roots(doc: Document, value, root: Path, resolver: Resolver) -> list[Path]:
    """The folders of the recipe's ``allow_outside:`` list (relative to ``root``), canonical."""
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(v, str) and v and "\0" not in v
                                              for v in value):
        raise recipe_error(doc, ("allow_outside",), "allow_outside is a list of folders "
                           "(relative to the recipe) that outputs may be written in")
    return [Path(resolver.canonical(root / v)) for v in value]


def _inside(folder: Path, roots: list[Path]) -> bool:
    return any(folder == r or r in folder.parents for r in roots)


def check_confined(doc: Document, expanded: dict, written: list, roots: list[Path],
                   problems: Problems) -> None:
    """Every output (``written``: canonical path, product) is inside one of ``roots`` (the
    recipe's folder first)."""
    inside = functools.lru_cache(maxsize=4096)(lambda folder: _inside(Path(folder), roots))
    for path, name in written:
        if not inside(os.path.dirname(path)):
            problems.add(recipe_error(
                doc, expanded[name][1] + ("output",), f"writes {path}, outside the recipe's "
                f"folder {roots[0]}", product=name,
                hint="write under the recipe's folder, or allow the folder: allow_outside: "
                     "[DIR] in the recipe, or bakery bake --allow-outside DIR"))
