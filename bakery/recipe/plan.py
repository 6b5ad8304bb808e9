"""The plan of a run: which products run, which are up to date, which are left out, and why.

Each product has a content key: the op and its version, bakery's version,
the normalised parameters and outputs, and the content hashes of its input
files (or the keys of the products it reads). A product whose key is
unchanged and whose outputs are present and untouched is up to date.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

from bakery import __version__
from bakery.errors import InputError
from bakery.recipe.graph import check_cycles, dependencies, needed
from bakery.recipe.model import Product, Recipe
from bakery.recipe.problems import MAX_PROBLEMS
from bakery.recipe.state import State, file_stamp, state_path


class Action(StrEnum):
    """What the plan does with a product."""

    RUN = "run"
    UP_TO_DATE = "up to date"
    LEFT_OUT = "left out"


@dataclass
class Step:
    name: str
    action: Action
    reason: str
    key: str = ""
    parts: dict = field(default_factory=dict)


def input_path(recipe: Recipe, product: Product, slot: str) -> Path:
    """The file an input slot of ``product`` reads."""
    ref = product.inputs[slot]
    if ref.kind == "input":
        return recipe.inputs[ref.name][0]
    if ref.kind == "product":
        return recipe.products[ref.name].output
    return Path(ref.name)


def input_files(recipe: Recipe, product: Product, slot: str) -> list[Path]:
    """The files an input slot of ``product`` reads: :func:`input_path`, or one file per
    UDIM tile (:meth:`~bakery.registry.spec.OpSpec.slot_files`)."""
    return product.op.slot_files(slot, input_path(recipe, product, slot), product.params)


def companions(path: Path) -> list[Path]:
    """Files an input reads beside itself (a ``.gltf``'s external buffers): part of its
    content key, of the depfile and of what is shipped to Dask workers."""
    if path.suffix.lower() != ".gltf":
        return []
    from bakery.io.gltf import companion_files

    return companion_files(path)


def content_key(recipe: Recipe, product: Product, state: State, keys: dict) -> tuple[str, dict]:
    """``product``'s content key and its parts (``keys`` holds the keys of its dependencies)."""
    inputs = {}
    for slot, ref in sorted(product.inputs.items()):
        if ref.kind == "product":
            inputs[slot] = "product:" + keys[ref.name]
        else:
            hashes = []
            for path in input_files(recipe, product, slot):   # a UDIM input: every tile
                if not path.is_file():
                    where = recipe.inputs[ref.name][1] if ref.kind == "input" else \
                        product.where
                    raise InputError(f"{where}: input file {path} of product "
                                     f"'{product.name}' does not exist", hint="check the "
                                     "path in the recipe (relative to the recipe file)")
                hashes.append(state.file_hash(path) + "".join(
                    f"+{os.path.relpath(c, path.parent)}:{state.file_hash(c)}"
                    for c in companions(path) if c.is_file()))
            inputs[slot] = "file:" + "+".join(hashes)
    params = _params_json(product.params)
    # outputs relative to the recipe's folder: a clone elsewhere (another machine, CI) has
    # the same keys, so a shared cache serves it
    outputs = json.dumps([_relative(recipe.root, p) for p in product.all_outputs])
    parts = {"op": f"{product.op.name}/{product.op.version}", "bakery": __version__,
             "params": hashlib.sha256((params + outputs).encode()).hexdigest()[:16],
             "inputs": hashlib.sha256(json.dumps(inputs, sort_keys=True).encode())
             .hexdigest()[:16]}
    key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()
    return key, parts


def _relative(root: Path, path) -> str:
    return str(path).removeprefix(str(root) + os.sep)


_PARAMS_JSON: dict = {}


def _params_json(params: dict) -> str:
    """The normalised parameters as JSON (memoised: batch products share their parameters)."""
    try:
        key = tuple((k, type(v).__name__, v) for k, v in sorted(params.items()))
        hash(key)
    except TypeError:
        return json.dumps(params, sort_keys=True, default=str)
    text = _PARAMS_JSON.get(key)
    if text is None:
        if len(_PARAMS_JSON) > 10_000:
            _PARAMS_JSON.clear()
        text = _PARAMS_JSON[key] = json.dumps(params, sort_keys=True, default=str)
    return text


def _why_run(old: dict | None, parts: dict, runs_dependency: bool, force: bool) -> str | None:
    if force:
        return "forced"
    if old is None:
        return "never built"
    if old.get("bakery") != parts["bakery"] or old.get("op") != parts["op"]:
        return "bakery version changed"
    if old.get("params") != parts["params"]:
        return "parameter changed"
    if old.get("inputs") != parts["inputs"]:
        return "input changed"
    outputs = old.get("outputs")
    if not isinstance(outputs, dict) or not outputs or \
            any(file_stamp(p) is None for p in outputs):
        return "output missing"
    if any(file_stamp(p) != st for p, st in outputs.items()):
        return "output changed since it was baked"
    if runs_dependency:
        return "a dependency runs"
    return None


def plan(recipe: Recipe, targets: list[str] | None = None, *, force: bool = False,
         state: State | None = None) -> list[Step]:
    """What a run would do, in execution order, each with its reason."""
    import gc

    enabled = gc.isenabled()
    gc.disable()   # many small objects, no cycles (see bakery.recipe.load_recipe)
    try:
        return _plan(recipe, targets, force, state)
    finally:
        if enabled:
            gc.enable()


def _plan(recipe: Recipe, targets, force: bool, state: State | None) -> list[Step]:
    check_cycles(recipe)
    state = state or State(state_path(recipe.path))
    order = needed(recipe, targets)
    wanted = set(order)
    steps, keys, runs = [], {}, set()
    missing: list[InputError] = []
    for name in order:
        product = recipe.products[name]
        try:
            key, parts = content_key(recipe, product, state, keys)
        except InputError as exc:   # every missing input of the run, in one message
            missing.append(exc)
            if len(missing) >= MAX_PROBLEMS:
                break
            keys[name] = ""
            continue
        keys[name] = key
        reason = _why_run(state.products.get(name), parts,
                          any(d in runs for d in dependencies(recipe, name)), force)
        if reason:
            runs.add(name)
            steps.append(Step(name, Action.RUN, reason, key, parts))
        else:
            steps.append(Step(name, Action.UP_TO_DATE, "same inputs, parameters and outputs",
                              key, parts))
    if len(missing) == 1:
        raise missing[0]
    if missing:
        more = " (stopped counting there)" if len(missing) >= MAX_PROBLEMS else ""
        raise InputError(f"{len(missing)} input files are missing{more}:\n" +
                         "\n".join("  " + e.message for e in missing),
                         hint=missing[0].hint)
    for name in recipe.products:
        if name not in wanted:
            steps.append(Step(name, Action.LEFT_OUT, "not needed by the targets"))
    return steps
