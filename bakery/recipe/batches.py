"""Batches: a product with ``for_each`` (a list of paths, ``{glob: pattern}`` or
``{items: [...]}``, optionally ``as: TEMPLATE``) expanded into one product per item, named
``name[stem]`` (or ``name[TEMPLATE]``), with its templates filled in (see
:mod:`bakery.recipe.templates`)."""

from __future__ import annotations

import glob as globmod
import os
from pathlib import Path

from bakery.errors import RecipeError
from bakery.recipe.model import Batch
from bakery.recipe.problems import Problems, recipe_error
from bakery.recipe.templates import Templates
from bakery.recipe.variables import Budget
from bakery.values import did_you_mean

FOR_EACH_KEYS = ("glob", "items", "as")


def glob_folders(root: Path, pattern: str) -> list[Path]:
    """The folders whose listings decide what ``pattern`` (relative to ``root``, as
    :func:`glob.glob` reads it) matches: the folders the files are matched in, and every
    folder whose entries a wildcard folder component is matched against."""
    parts = Path(pattern).parts[:-1]
    current = [root]
    folders: set = set()
    for comp in parts:
        if globmod.has_magic(comp):
            folders.update(current)
            current = sorted({Path(p) for c in current
                              for p in globmod.glob(os.path.join(globmod.escape(str(c)), comp))
                              if os.path.isdir(p)})
        else:
            current = [c / comp for c in current if (c / comp).is_dir()]
    folders.update(current)
    return sorted(folders)


def _batch_items(doc, name, spec, root: Path, keys):
    """(items, name template, folders) of a ``for_each`` value."""
    template = "{stem}"
    if isinstance(spec, dict):
        for k in spec:
            if k not in FOR_EACH_KEYS:
                raise recipe_error(doc, keys + (k,), f"unknown for_each key '{k}'", product=name,
                                   at_key=True, hint=did_you_mean(k, FOR_EACH_KEYS) or
                                   "for_each takes glob: or items:, and as:")
        if "as" in spec:
            template = spec["as"]
            if not isinstance(template, str) or not template:
                raise recipe_error(doc, keys + ("as",), "for_each 'as' is a template such as "
                                   "'{parent}_{stem}'", product=name)
        if ("glob" in spec) == ("items" in spec):
            raise recipe_error(doc, keys, "for_each takes either glob: or items:", product=name)
        spec = spec.get("glob", spec.get("items"))
        if isinstance(spec, str):
            items = sorted(os.path.relpath(p, root) for p in globmod.glob(str(root / spec)))
            if not items:
                raise recipe_error(doc, keys, f"glob '{spec}' matches no file", product=name,
                                   hint="check the pattern (relative to the recipe file)")
            return items, template, glob_folders(root, spec)
    if isinstance(spec, list) and spec and all(isinstance(i, str) and i and "\0" not in i
                                               for i in spec):
        return spec, template, []
    raise recipe_error(doc, keys, "for_each takes a non-empty list of paths, {glob: pattern} or "
                       "{items: [...]} (and optionally as: TEMPLATE)", product=name)


def expand_batches(doc, products: dict, root: Path, problems: Problems, budget: Budget):
    """``for_each`` products -> one product per item, with templates filled in everywhere
    (``expect:`` included). Two items that would make one product name are refused, both
    named. Returns the expanded products and the batches."""
    out: dict = {}
    batches: dict = {}
    templates = Templates(budget)
    made: dict = {}    # product name -> the item (or "a product of its own") that made it
    for name, body in products.items():
        if not isinstance(body, dict) or "for_each" not in body:
            out[name] = (body, ("products", name), None)
            made[name] = None
    for name, body in products.items():
        if not isinstance(body, dict) or "for_each" not in body:
            continue
        keys = ("products", name, "for_each")
        try:
            items, as_template, folders = _batch_items(doc, name, body["for_each"], root, keys)
            template = {k: v for k, v in body.items() if k != "for_each"}
            members = []
            for index, item in enumerate(items):
                path = Path(item)
                fields = {"item": item, "stem": path.stem, "name": path.name,
                          "parent": path.parent.name, "dir": path.parent.as_posix(),
                          "index": index}
                key = f"{name}[{templates.fill(as_template, fields, doc, keys + ('as',), name)}]"
                filled = {k: templates.fill(v, fields, doc, ("products", name, k), name)
                          for k, v in template.items()}
                if key in made:
                    first = made[key]
                    other = "a product of that name" if first is None else f"item '{first}'"
                    raise recipe_error(doc, keys, f"items '{item}' and {other} both make product "
                                       f"'{key}'", product=name,
                                       hint="name the items by more than their stem: for_each: "
                                            "{glob: ..., as: '{parent}_{stem}'} (and use {parent} "
                                            "in the output path)")
                made[key] = item
                out[key] = (filled, ("products", name), name)
                members.append(key)
            batches[name] = Batch(name, members, folders)
        except RecipeError as exc:
            problems.add(exc)
    return out, batches
