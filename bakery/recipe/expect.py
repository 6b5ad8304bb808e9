"""A product's ``expect:`` entries (the regression checks ``bakery test`` runs): their keys,
types and golden files, and the metric each entry's output kind calls for (the metrics and
their keys are :mod:`bakery.regress`'s)."""

from __future__ import annotations

import math
from pathlib import Path

from bakery.recipe.load import Document
from bakery.recipe.problems import recipe_error
from bakery.registry import OpSpec
from bakery.regress import EXPECT_KEYS
from bakery.values import did_you_mean

#: Tolerances with an upper bound (a percentage of texels).
TOLERANCE_MAX = {"max_percent": 100.0}


def expect_entries(doc: Document, name: str, body: dict, keys: tuple, root: Path,
                   errors: list) -> list:
    """The product's ``expect:`` entries checked (goldens resolved against ``root``); each
    problem is appended to ``errors``."""
    expect = body.get("expect") or []
    expect = [expect] if isinstance(expect, dict) else expect
    if not isinstance(expect, list):
        errors.append(recipe_error(doc, keys + ("expect",), "expect is a mapping or a list of "
                                   "mappings", product=name))
        return []
    checked = []
    for i, e in enumerate(expect):
        ek = keys + ("expect",) + ((i,) if isinstance(body.get("expect"), list) else ())
        if not isinstance(e, dict) or "golden" not in e:
            errors.append(recipe_error(doc, ek, "an expect entry needs a 'golden' file",
                                       product=name))
            continue
        fine = True
        for k, v in e.items():
            if k not in EXPECT_KEYS:
                errors.append(recipe_error(doc, ek + (k,), f"unknown expect key '{k}'",
                                           product=name, at_key=True,
                                           hint=did_you_mean(k, EXPECT_KEYS)))
                fine = False
                continue
            t = EXPECT_KEYS[k][0]
            if t is float and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            if not isinstance(v, t) or isinstance(v, bool):
                errors.append(recipe_error(doc, ek + (k,), f"expect '{k}' must be {t.__name__}",
                                           product=name))
                fine = False
            elif t is float and not (math.isfinite(v) and 0 <= v <= TOLERANCE_MAX.get(k, v)):
                most = TOLERANCE_MAX.get(k)
                errors.append(recipe_error(
                    doc, ek + (k,), f"expect '{k}' must be a finite number from 0" +
                    (f" to {most:g}" if most is not None else "") + f", not {v}",
                    product=name, hint="a tolerance that is not a number would pass anything"))
                fine = False
        if fine:
            item = dict(e)
            item["golden"] = root / e["golden"]
            checked.append(item)
    return checked


def check_metrics(doc: Document, name: str, body: dict, keys: tuple, spec: OpSpec,
                  params: dict, output: Path, entries: list) -> None:
    """Refuse an ``expect:`` entry whose metric does not suit the kind of data the product's
    output holds, or with a key its metric does not read
    (:func:`bakery.regress.expect_problem`): a check that could not fail."""
    from bakery.regress import expect_problem, stores_float

    kind = spec.output_kind(params)
    fmt = next((p.choices for p in spec.params if p.name == "format"), ())
    float_file = stores_float(output, params, fmt or ())
    for i, entry in enumerate(entries):
        problem = expect_problem(entry, kind, float_file)
        if problem:
            at = keys + ("expect",) + ((i,) if isinstance(body.get("expect"), list) else ())
            raise recipe_error(doc, at + (problem[0],), problem[1], product=name,
                               hint="leave the metric out to use the one for the output's kind")
