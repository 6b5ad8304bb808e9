"""Recipe validation: a loaded :class:`~bakery.recipe.load.Document` checked and turned into
a :class:`~bakery.recipe.model.Recipe`, strict, with the ops' defaults applied.

A recipe (docs/recipes.md)::

    version: 1
    vars: {res: 512}                 # ${res} anywhere in a string; --set res=1024
    inputs:                          # named files, relative to the recipe file
      height: textures/height.png
    products:                        # named products, each one operation
      normal:
        op: normal
        height: height               # an input or product name
        scale: 0.05
        output: out/normal.png       # relative to the recipe file
        expect:                      # optional regression check (bakery test)
          golden: goldens/normal.png
          max_deg: 0.5

A product with ``for_each`` expands into one product per item
(:mod:`bakery.recipe.batches`); its strings, nested ones such as ``expect:`` included, may
use ``{item}``, ``{stem}``, ``{name}``, ``{parent}``, ``{dir}`` and ``{index}``
(:mod:`bakery.recipe.templates`), and its input slots may then hold path templates instead
of names. The batch's own name stands for all of its products as a target.
"""

from __future__ import annotations

import os
from pathlib import Path

from bakery.errors import RecipeError, deprecated
from bakery.io.paths import Resolver
from bakery.recipe.batches import expand_batches
from bakery.recipe.confine import allowed_roots, check_confined
from bakery.recipe.expect import check_metrics, expect_entries
from bakery.recipe.load import Document
from bakery.recipe.model import SCHEMA_VERSION, Product, Recipe, Ref
from bakery.recipe.outputs import check_outputs, check_path_at
from bakery.recipe.problems import Problems, recipe_error
from bakery.recipe.variables import Budget, check_overrides, resolve_variables, substitute
from bakery.registry import OLD_OP_NAMES, OPS, Param, ParamError
from bakery.values import did_you_mean

PRODUCT_KEYS = ("op", "output", "expect", "for_each")
TOP_KEYS = ("version", "vars", "inputs", "products", "allow_outside")


def _check_param(doc, keys, product, spec: Param, value):
    try:
        return spec.check(value)
    except ParamError as exc:
        raise recipe_error(doc, keys, exc.message, hint=exc.hint, product=product) from None


def validate(doc: Document, overrides: dict | None = None,
             allow_outside: list | None = None) -> Recipe:
    """Check everything that can be checked without reading inputs; apply defaults.

    Every problem found is reported at once (up to
    :data:`~bakery.recipe.problems.MAX_PROBLEMS`, as one :class:`~bakery.errors.RecipeErrors`);
    a single one as its own :class:`RecipeError`.
    Outputs must stay inside the recipe's folder tree, or inside a folder named by the
    recipe's ``allow_outside`` list (relative to the recipe) or by ``allow_outside`` (the
    CLI's ``--allow-outside DIR``, relative to the current folder)."""
    data = doc.data
    resolver = Resolver()   # folders resolved once for this validation
    problems = Problems()
    if not isinstance(data, dict):
        raise recipe_error(doc, (), "a recipe is a mapping with version, inputs and products")
    for key in data:
        if key not in TOP_KEYS:
            problems.add(recipe_error(doc, (key,), f"unknown top-level key '{key}'", at_key=True,
                                      hint=did_you_mean(key, TOP_KEYS) or
                                      f"use {', '.join(TOP_KEYS)}"))
    if data.get("version") != SCHEMA_VERSION:
        problems.add(recipe_error(doc, ("version",), f"version must be {SCHEMA_VERSION}, not "
                                  f"{data.get('version')!r}", hint="add 'version: 1' at the top"))
    variables = data.get("vars") or {}
    if not isinstance(variables, dict):
        problems.add(recipe_error(doc, ("vars",), "vars must be a mapping of names to values"))
        problems.check()
    variables = dict(variables)
    check_overrides(doc, variables, overrides or {})
    variables.update(overrides or {})
    budget = Budget()
    try:
        variables = resolve_variables(variables, doc, budget)
        data = substitute({k: v for k, v in data.items() if k != "vars"}, variables, doc, (),
                           budget)
    except RecipeError as exc:
        problems.add(exc)
        problems.check()
    root = doc.path.parent.resolve()
    raw_inputs = data.get("inputs") or {}
    if not isinstance(raw_inputs, dict):
        problems.add(recipe_error(doc, ("inputs",), "inputs must be a mapping of names to "
                                  "file paths"))
        raw_inputs = {}
    inputs = {}
    for name, value in raw_inputs.items():
        try:
            if not isinstance(name, str) or not name:
                raise recipe_error(doc, ("inputs", name), f"input names are text, not {name!r}",
                                   at_key=True, hint="quote the name, or use letters, digits and _")
            if not isinstance(value, str) or not value or "\0" in value:
                raise recipe_error(doc, ("inputs", name), f"input '{name}' must be a file path")
            check_path_at(doc, ("inputs", name), None, value)
        except RecipeError as exc:
            problems.add(exc)
            continue
        inputs[name] = (root / value, doc.where("inputs", name))
    raw_products = data.get("products")
    if not isinstance(raw_products, dict) or not raw_products:
        problems.add(recipe_error(doc, ("products",), "a recipe needs a non-empty 'products' "
                                  "mapping"))
        problems.check()
    named = {}
    for name, body in raw_products.items():
        if not isinstance(name, str) or not name or "\0" in name:
            problems.add(recipe_error(doc, ("products", name), f"product names are text, "
                                      f"not {name!r}", at_key=True,
                                      hint="quote the name, or use letters, digits and _"))
        else:
            named[name] = body
    expanded, batches = expand_batches(doc, named, root, problems, budget)
    names = set(expanded) | set(named)
    for name in sorted(set(inputs) & names):
        problems.add(recipe_error(doc, ("products", name), f"'{name}' names both an input and a "
                                  "product", hint="rename one of them"))
    products = {}
    product_names = set(expanded)
    for name, (body, keys, batch) in expanded.items():
        try:
            products[name] = _product(doc, name, body, keys, batch, inputs, product_names, root)
        except RecipeError as exc:
            problems.add(exc)
    written = check_outputs(doc, expanded, products, inputs, problems, resolver)
    try:
        roots = [root] + allowed_roots(doc, data.get("allow_outside"), root, resolver) + \
            [Path(os.path.realpath(d)) for d in (allow_outside or [])]
    except RecipeError as exc:
        problems.add(exc)
        roots = [root]
    check_confined(doc, expanded, written, roots, problems)
    problems.check()
    for batch in batches.values():
        for member in batch.products:
            products[member].batch = batch.name
    return Recipe(doc.path, root, inputs, products, doc, batches)


def _product(doc, name, body, keys, batch, inputs, product_names, root) -> Product:
    """The product ``name`` checked; every problem it has is raised together (a
    :class:`RecipeErrors` when there are several), so one run shows them all."""
    from bakery.errors import RecipeErrors

    if not isinstance(body, dict):
        raise recipe_error(doc, keys, "a product is a mapping with an 'op' and its parameters",
                           product=name)
    op_name = body.get("op")
    if isinstance(op_name, str) and op_name in OLD_OP_NAMES:
        deprecated(f"{doc.where(*keys, 'op')}: op '{op_name}' is called "
                   f"'{OLD_OP_NAMES[op_name]}': write op: {OLD_OP_NAMES[op_name]} (the older "
                   "name works for one release)")
        op_name = OLD_OP_NAMES[op_name]
    if not isinstance(op_name, str) or op_name not in OPS:
        raise recipe_error(doc, keys + ("op",), f"unknown op {op_name!r}", product=name,
                           hint=did_you_mean(op_name, OPS) or f"use one of {', '.join(OPS)}")
    spec = OPS[op_name]
    written_as = {spec.renamed[k]: k for k in body if k in spec.renamed}
    for new_key, old_key in written_as.items():
        if new_key in body:
            raise recipe_error(doc, keys + (old_key,), f"'{old_key}' is the older name of "
                               f"'{new_key}': give one of them", product=name, at_key=True)
        deprecated(f"{doc.where_key(*keys, old_key)}: '{old_key}' is called '{new_key}' for "
                   f"op '{op_name}': write {new_key}: (the older name works for one release)")
    if written_as:
        body = {spec.renamed.get(k, k): v for k, v in body.items()}
        doc = doc.renamed(keys, written_as)
    errors: list = []

    def problem(at, message, hint=None, at_key=False):
        errors.append(recipe_error(doc, at, message, hint=hint, product=name, at_key=at_key))

    slots = {slot.name: slot for slot in spec.slots}
    allowed = set(PRODUCT_KEYS) | set(slots) | set(spec.param_names)
    for key in body:
        if key not in allowed:
            problem(keys + (key,), f"unknown key '{key}' for op '{op_name}'", at_key=True,
                    hint=did_you_mean(key, allowed) or
                    f"{op_name} takes {', '.join(sorted(allowed))}")
    refs = {}
    picked = {}         # channel slots: r: "rough:g:invert" or b: 0.0 (Slot.pick)
    for slot in spec.slots:
        if slot.pick is not None and body.get(slot.name) is not None:
            try:
                split, picks = spec.split_picks({slot.name: body[slot.name]},
                                                {slot.pick: body.get(slot.pick)})
            except ParamError as exc:
                problem(keys + (slot.name,), exc.message, hint=exc.hint)
                body = {**body, slot.name: None}      # told once
                continue
            body = {**body, slot.name: split[slot.name]}
            if picks[slot.pick] is not None and slot.pick not in body:
                picked[slot.pick] = (slot.name, picks[slot.pick])
    for slot in spec.slots:
        value = body.get(slot.name)
        if value is None:
            if slot.required:
                problem(keys, f"op '{op_name}' needs input '{slot.name}' ({slot.help})",
                        hint=f"name an input or product: {slot.name}: NAME")
            continue
        if not isinstance(value, str):
            problem(keys + (slot.name,), f"input '{slot.name}' must name an input or product")
        elif value in inputs:
            refs[slot.name] = Ref("input", value)
        elif value in product_names:
            refs[slot.name] = Ref("product", value)
        elif batch is not None:
            refs[slot.name] = Ref("path", str(root / value))
        else:
            problem(keys + (slot.name,), f"'{value}' is neither an input nor a product",
                    hint=did_you_mean(value, set(inputs) | product_names))
    given = {}
    for p in spec.params:
        if p.name in body or p.name in picked:
            at, value = (picked[p.name][0], picked[p.name][1]) if p.name in picked else \
                (p.name, body[p.name])
            try:
                given[p.name] = _check_param(doc, keys + (at,), name, p, value)
            except RecipeError as exc:
                errors.append(exc)
    output = body.get("output")
    if not isinstance(output, str) or not output or "\0" in output:
        problem(keys, "every product needs an 'output' path")
        out_path = None
    else:
        out_path = root / output
    checked = expect_entries(doc, name, body, keys, root, errors)
    if errors:
        raise errors[0] if len(errors) == 1 else RecipeErrors(errors)
    try:
        params = spec.validate(given, set(refs), out_path)
    except ParamError as exc:   # a rule tying parameters together, or a missing one
        at = keys + (exc.param,) if exc.param in body else keys
        raise recipe_error(doc, at, exc.message, hint=exc.hint, product=name) from None
    try:        # a UDIM input's name (products it reads are checked when it runs)
        spec.check_slot_tiles({slot: inputs[ref.name][0] if ref.kind == "input" else ref.name
                               for slot, ref in refs.items() if ref.kind != "product"}, params)
    except ParamError as exc:
        raise recipe_error(doc, keys + (exc.param,), exc.message, hint=exc.hint,
                           product=name) from None
    check_metrics(doc, name, body, keys, spec, params, out_path, checked)
    extra = {p.name: root / params[p.name] for p in spec.params if p.writes and params[p.name]}
    return Product(name, spec, params, refs, out_path, extra, checked, doc.where(*keys))
