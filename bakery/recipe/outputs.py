"""What a recipe writes: no product writes onto what the recipe reads or onto another
product's file (the rule of :mod:`bakery.io.paths`), every output folder is writable, and
``bakery bake``'s own files (``--report``, ``--depfile``) land on none of them."""

from __future__ import annotations

import functools
import os
from pathlib import Path

from bakery.errors import RecipeError
from bakery.io.paths import Claims, Resolver
from bakery.recipe.load import Document
from bakery.recipe.model import Recipe
from bakery.recipe.problems import Problems, recipe_error
from bakery.registry import MipFamily


def check_outputs(doc: Document, expanded: dict, products: dict, inputs: dict,
                  problems: Problems, resolver: Resolver) -> list:
    """No two products write one file (mip families included); no product writes onto an
    input of the recipe or onto the recipe itself, whatever the spelling (links and hard
    links are one file); every output folder is writable. Returns ``(canonical path,
    product)`` of every file written (the level-0 file of a mip family)."""
    claims = Claims(resolver)
    claims.read(doc.path, "the recipe file itself")
    for n, (path, _) in inputs.items():
        claims.read(path, f"input '{n}'")
    for name, product in products.items():
        for ref in product.inputs.values():
            if ref.kind == "path":
                claims.read(ref.name, f"an input of product '{name}'")
    listing = functools.lru_cache(maxsize=None)(os.listdir)   # folders of mip families
    for name, product in products.items():
        try:
            _product_outputs(doc, expanded[name][1] + ("output",), name, product, claims,
                             listing)
        except RecipeError as exc:
            problems.add(exc)
    written = claims.written()
    blocked = functools.lru_cache(maxsize=4096)(_nearest_writable_folder)
    for path, name in written:
        parent = blocked(os.path.dirname(os.fspath(path)))
        if parent is not None:
            problems.add(recipe_error(
                doc, expanded[name][1] + ("output",), f"cannot write {path}: {parent} is not "
                "a writable folder", product=name,
                hint="choose an output path inside a folder you can write"))
    return written


def _product_outputs(doc, keys, name, product, claims: Claims, listing) -> None:
    """The checks of :func:`check_outputs` for one product (raises its first problem). The
    level files of a mip family already on disk are checked as named outputs (a level that
    is a link to an input, or out of the recipe's folder, is refused like a named output)."""
    def refuse(clash, shown) -> None:
        if clash is None:
            return
        if not clash.read:
            raise recipe_error(doc, keys, f"writes {shown}, which product '{clash.other}' "
                               "writes too", product=name,
                               hint="give every product its own output path")
        if clash.mip:
            raise recipe_error(doc, keys, f"a mip level would overwrite {clash.path}, "
                               f"{clash.other}", product=name,
                               hint="choose another output name")
        raise recipe_error(doc, keys, f"would overwrite {clash.path}, {clash.other}",
                           product=name, hint="write outputs to their own files, never onto "
                                              "what a recipe reads")

    for out in product.all_outputs:
        if isinstance(out, MipFamily):
            check_path_at(doc, keys, name, str(out.base))
            refuse(claims.write_family(out, name), out)
            for level in out.present(listing):
                check_path_at(doc, keys, name, str(level))
                refuse(claims.write(level, name), level)
            continue
        check_path_at(doc, keys, name, str(out))
        refuse(claims.write(out, name), out)


def check_path_at(doc: Document, keys, name: str | None, path: str) -> None:
    """Refuse a path the file system cannot take
    (:func:`bakery.io.files.check_path_text`), at ``keys`` in the recipe."""
    from bakery.errors import UsageError
    from bakery.io.files import check_path_text

    try:
        check_path_text(path, "output")
    except UsageError as exc:
        raise recipe_error(doc, keys, exc.message, hint=exc.hint, product=name) from None


def _nearest_writable_folder(folder: str) -> str | None:
    """None when outputs can be made in ``folder``; else the existing ancestor that blocks."""
    parent = Path(folder)
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        return str(parent)
    return None


def check_run_files(recipe: Recipe, writes: dict) -> None:
    """Refuse a run's own files (``writes``: option -> path, such as ``--report``,
    ``--depfile``) onto the recipe, an input, a product's output or the recipe's state (its
    file, lock, journal or set-aside copy), or two of them onto one file: a usage error
    (exit 2), the option and the file named."""
    from bakery.errors import UsageError
    from bakery.recipe.state import state_path

    if all(path is None or str(path) == "-" for path in writes.values()):
        return
    claims = Claims()
    claims.read(recipe.path, "the recipe")
    state = state_path(recipe.path)
    for p in (state, *(state.with_name(state.name + s) for s in (".lock", ".journal", ".bad"))):
        claims.read(p, f"the recipe's state ({p.name})")
    for n, (path, _) in recipe.inputs.items():
        claims.read(path, f"input '{n}'")
    for name, product in recipe.products.items():
        for ref in product.inputs.values():
            if ref.kind == "path":
                claims.read(ref.name, f"an input of product '{name}'")
    for name, product in recipe.products.items():   # validated: they claim their files
        for out in product.all_outputs:
            if isinstance(out, MipFamily):
                claims.write_family(out, ("product", name))
            else:
                claims.write(out, ("product", name))
    for flag, path in writes.items():
        if path is None or str(path) == "-":
            continue
        clash = claims.write(path, ("option", f"{flag} {path}"))
        if clash is None:
            continue
        if clash.read:
            raise UsageError(f"{flag} {path} would overwrite {clash.other}",
                             hint="give it a file of its own")
        kind, other = clash.other
        if kind == "option":
            raise UsageError(f"{flag} {path} and {other} are one file",
                             hint="give each its own file")
        if clash.mip:
            raise UsageError(f"{flag} {path} would overwrite a mip level of product "
                             f"'{other}'", hint="give it a file of its own")
        raise UsageError(f"{flag} {path} would overwrite the output of product '{other}'",
                         hint="give it a file of its own")
