"""The JSON Schema (draft 2020-12) of the recipe format, for editors (``bakery schema``),
derived from the ops' declarations."""

from __future__ import annotations

from bakery.recipe.model import SCHEMA_VERSION
from bakery.recipe.variables import VARIABLE
from bakery.registry import OPS, Param
from bakery.regress import EXPECT_KEYS


def json_schema() -> dict:
    """A JSON Schema (draft 2020-12) of the recipe format, for editors."""
    def param_schema(p: Param) -> dict:
        t = {float: "number", int: "integer", bool: "boolean", str: "string"}[p.type]
        s: dict = {"type": [t, "null"] if p.nullable or p.default is None else t}
        if p.choices:
            s["enum"] = list(p.choices) + ([None] if p.nullable else [])
        if p.min is not None:
            s["minimum"] = p.min
        if p.max is not None:
            s["maximum"] = p.max
        if not p.required and p.default is not None:
            s["default"] = p.default
        if p.help:
            s["description"] = p.help + (f" ({p.unit})" if p.unit else "")
        if p.mapping:
            s = {"anyOf": [s, {"type": "object", "additionalProperties": {"anyOf": [
                {"type": "string"}, {"type": "array", "items": {"type": "string"}}]}}],
                 **({"description": s["description"]} if "description" in s else {})}
        if p.sequence is not None:
            item = {float: "number", int: "integer", str: "string"}[p.sequence]
            s = {"anyOf": [s, {"type": "array", "minItems": 1, "items": {"type": item}}],
                 **({"description": s["description"]} if "description" in s else {})}
        if p.type is not str or p.choices:  # a whole-string ${variable} stands for any value
            return {"anyOf": [s, {"type": "string", "pattern": VARIABLE.pattern.join("^$")}],
                    **({"description": s["description"]} if "description" in s else {})}
        return s

    expect = {"type": "object", "additionalProperties": False, "required": ["golden"],
              "properties": {k: {"type": {float: "number", str: "string"}[t], "description": d}
                             for k, (t, d) in EXPECT_KEYS.items()}}
    variants = []
    for op in OPS.values():
        props = {"op": {"const": op.name}, "output": {"type": "string"},
                 "expect": {"oneOf": [expect, {"type": "array", "items": expect}]},
                 "for_each": {"oneOf": [{"type": "array", "items": {"type": "string"}},
                                        {"type": "object", "required": ["glob"],
                                         "properties": {"glob": {"type": "string"}},
                                         "additionalProperties": False}]}}
        props.update({slot.name: {"type": "string", "description": f"{slot.help}: an input "
                                  "or product name"} for slot in op.slots})
        props.update({slot.name: {"type": ["string", "number"], "description": f"{slot.help}: "
                                  "NAME[:CHANNEL][:invert] (an input or product) or a number"}
                      for slot in op.slots if slot.pick})   # channel slots (Slot.pick)
        props.update({p.name: param_schema(p) for p in op.params})
        for item in op.params + op.slots:     # older names: accepted, flagged deprecated
            for old in item.aliases:
                props[old] = {**props[item.name], "deprecated": True,
                              "description": f"older name of '{item.name}' (one release)"}
        required = ["op", "output"] + [s.name for s in op.slots if s.required] + \
            [p.name for p in op.params if p.required]
        older = {item.name: item.aliases for item in op.params + op.slots if item.aliases}
        either = [{"anyOf": [{"required": [name]}] + [{"required": [a]} for a in older[name]]}
                  for name in required if name in older]   # given under an older name
        for name in (op.name,) + op.aliases:
            variant_props = dict(props, op={"const": name} if name == op.name else
                                 {"const": name, "deprecated": True,
                                  "description": f"older name of op '{op.name}'"})
            variants.append({"type": "object", "description": op.summary,
                             "properties": variant_props,
                             "required": [n for n in required if n not in older],
                             **({"allOf": either} if either else {}),
                             "additionalProperties": False})
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "bakery recipe", "type": "object", "additionalProperties": False,
        "required": ["version", "products"],
        "properties": {
            "version": {"const": SCHEMA_VERSION},
            "vars": {"type": "object"},
            "inputs": {"type": "object", "additionalProperties": {"type": "string"}},
            "products": {"type": "object", "minProperties": 1,
                         "additionalProperties": {"oneOf": variants}},
        },
    }
