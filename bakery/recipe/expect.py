"""A product's ``expect:`` entries (the regression checks ``bakery test`` runs): their keys,
types and golden files."""

from __future__ import annotations

from pathlib import Path

from bakery.recipe.load import Document
from bakery.recipe.problems import recipe_error
from bakery.values import did_you_mean

#: Every key an expect entry takes: (type, description).
EXPECT_KEYS = {
    "golden": (str, "golden file, relative to the recipe"),
    "metric": (str, "angle (normal maps), ldr, hdr or mesh; default from the op and file"),
    "max_deg": (float, "angle metric: largest angle between normals"),
    "mean_deg": (float, "angle metric: mean angle"),
    "max_abs": (float, "ldr metric: largest absolute difference (0-1 scale)"),
    "max_percent": (float, "ldr/hdr: percentage of texels allowed to differ"),
    "threshold": (float, "ldr/hdr: a texel differs when its difference exceeds this"),
    "max_log": (float, "hdr metric: largest |log(1 + a) - log(1 + b)|"),
    "max_distance": (float, "mesh metric: largest vertex distance (mesh units)"),
    "max_uv_distance": (float, "mesh metric: largest UV distance"),
    "max_tangent_deg": (float, "mesh metric: largest angle between glTF TANGENTs (degrees)"),
}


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
        if fine:
            item = dict(e)
            item["golden"] = root / e["golden"]
            checked.append(item)
    return checked
