"""The recipe model: strict, defaults in one place, with a JSON Schema for editors.

A recipe (README, "Recipes")::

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

A product with ``for_each`` (a list of paths or ``{glob: pattern}``) expands
into one product per item, named ``name[stem]``; its strings may use
``{item}``, ``{stem}``, ``{name}`` and ``{index}``, and its input slots may
then hold path templates instead of names.
"""

from __future__ import annotations

import difflib
import glob as globmod
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from bakery.errors import RecipeError
from bakery.recipe.load import Document

SCHEMA_VERSION = 1
REQUIRED = object()


@dataclass(frozen=True)
class Param:
    """One parameter: its type, default, allowed values or range, and meaning."""

    name: str
    type: type
    default: object = REQUIRED
    choices: tuple | None = None
    min: float | None = None
    max: float | None = None
    doc: str = ""
    nullable: bool = False


@dataclass(frozen=True)
class OpSpec:
    """An operation: its input slots (name -> required), parameters and version."""

    name: str
    inputs: dict
    params: tuple
    version: int = 1
    doc: str = ""
    extra_outputs: tuple = ()     # parameters that name further output files


_KERNELS = ("central", "forward", "sobel", "scharr", "central4", "spectral")
_LATLONG = ("unity", "gltf", "openexr", "cmft")
_LAYOUTS = ("faces", "hcross", "vcross", "vcross-fnz", "strip", "vstrip", "exr-parts")
_DEPTH = Param("depth", str, None, ("8", "16", "half", "float"), doc="sample type", nullable=True)
_COMPRESSION = Param("compression", str, None, doc="EXR compression or PNG zlib level",
                     nullable=True)
_HEIGHT_PARAMS = (
    Param("scale", float, 1.0, min=-1e30, max=1e30, doc="bump scale per UV unit"),
    Param("per_texel_strength", float, None, doc="compatibility mode", nullable=True),
    Param("kernel", str, "central", _KERNELS),
    Param("border", str, "clamp", ("clamp", "wrap")),
    Param("convention", str, "opengl", ("opengl", "directx"), doc="green sign"),
    Param("channel", str, "r", ("r", "g", "b", "a", "luminance")),
    Param("invert", bool, False),
    Param("presmooth", float, 0.0, min=0.0, max=256.0),
)
_CUBE_IO = (
    Param("convention", str, "unity", _LATLONG, doc="lat-long longitude convention"),
    Param("rotate", float, 0.0, min=-1e6, max=1e6, doc="degrees about +Y"),
    Param("face_names", str, "px,nx,py,ny,pz,nz"),
    Param("colorspace", str, "auto", ("auto", "srgb", "linear")),
)

OPS: dict[str, OpSpec] = {op.name: op for op in (
    OpSpec("normal", {"height": True}, _HEIGHT_PARAMS + (
        Param("on_nonfinite", str, "fill", ("fill", "error")),
        Param("xy", bool, False), Param("mips", bool, False), _DEPTH, _COMPRESSION),
        doc="height map -> tangent-space normal map"),
    OpSpec("normal_object", {"mesh": True, "height": False, "tangent_map": False},
           _HEIGHT_PARAMS + (
               Param("size", int, None, min=1, max=16384, nullable=True),
               Param("padding", int, 8, min=-1, max=4096),
               Param("axes", str, "x,y,z"),
               Param("supersample", int, 1, min=1, max=8),
               Param("if_no_uvs", str, "unwrap", ("unwrap", "refuse")),
               Param("coverage", str, None, doc="coverage mask path", nullable=True),
               _DEPTH, _COMPRESSION),
           doc="object-space normal map through a mesh's tangent frames",
           extra_outputs=("coverage",)),
    OpSpec("unwrap", {"mesh": True}, (
        Param("resolution", int, 1024, min=0, max=16384),
        Param("padding", int, 2, min=0, max=64),
        Param("texels_per_unit", float, 0.0, min=0.0, max=1e9),
        Param("rotate", bool, True), Param("brute_force", bool, False),
        Param("max_chart_area", float, 0.0, min=0.0, max=1e9),
        Param("block_align", bool, False),
        Param("timeout", float, 600.0, min=0.001, max=1e6),
        Param("preview", str, None, doc="UV layout PNG path", nullable=True)),
        doc="UV atlas with xatlas", extra_outputs=("preview",)),
    OpSpec("displace", {"mesh": True, "height": True}, (
        Param("scale", float, REQUIRED, min=-1e30, max=1e30),
        Param("midlevel", float, 0.0, min=-1e30, max=1e30),
        Param("subdivide", float, None, min=1e-12, max=1e30, nullable=True),
        Param("border", str, "clamp", ("clamp", "wrap")),
        Param("channel", str, "r", ("r", "g", "b", "a", "luminance")),
        Param("invert", bool, False)), doc="p' = p + s (h - midlevel) n"),
    OpSpec("cubemap", {"equirect": True}, _CUBE_IO + (
        Param("size", int, REQUIRED, min=1, max=16384),
        Param("filter", str, "auto", ("auto", "bilinear", "supersample", "area")),
        Param("samples", int, None, min=1, max=32, nullable=True),
        Param("layout", str, "faces", _LAYOUTS),
        Param("mips", bool, False), _DEPTH, _COMPRESSION), doc="lat-long -> cube map"),
    OpSpec("equirect", {"cube": True}, _CUBE_IO + (
        Param("layout", str, "auto", ("auto",) + _LAYOUTS),
        Param("width", int, None, min=2, max=65536, nullable=True),
        Param("samples", int, 2, min=1, max=16), _DEPTH, _COMPRESSION),
        doc="cube map -> lat-long"),
    OpSpec("preview", {"cube": True, "normal_map": False}, (
        Param("layout", str, "auto", ("auto",) + _LAYOUTS),
        Param("size", int, 512, min=8, max=8192),
        Param("normal_convention", str, "opengl", ("opengl", "directx")),
        Param("tiles", int, 4, min=1, max=64),
        Param("exposure", float, 0.0, min=-64.0, max=64.0),
        Param("face_names", str, "px,nx,py,ny,pz,nz"),
        Param("colorspace", str, "auto", ("auto", "srgb", "linear"))),
        doc="mirror sphere under a cube map"),
)}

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
}
PRODUCT_KEYS = ("op", "output", "expect", "for_each")
TOP_KEYS = ("version", "vars", "inputs", "products")


@dataclass
class Ref:
    """What an input slot names: a recipe input, another product, or a (batch) path."""

    kind: str     # "input", "product" or "path"
    name: str     # input/product name, or the resolved path for "path"


@dataclass
class Product:
    name: str
    op: OpSpec
    params: dict
    inputs: dict            # slot -> Ref
    output: Path
    extra_outputs: dict     # param -> Path
    expect: list = field(default_factory=list)
    where: str = ""

    @property
    def all_outputs(self) -> list[Path]:
        return [self.output] + list(self.extra_outputs.values())


@dataclass
class Recipe:
    path: Path
    root: Path
    inputs: dict            # name -> (Path, where)
    products: dict          # name -> Product
    document: Document


def _err(doc: Document, keys, message: str, hint: str | None = None, product: str | None = None,
         at_key: bool = False):
    where = doc.where_key(*keys) if at_key else doc.where(*keys)
    label = f"product '{product}': " if product else ""
    return RecipeError(f"{where}: {label}{message}", hint=hint)


def _did_you_mean(word: str, options) -> str | None:
    close = difflib.get_close_matches(str(word), list(options), n=1)
    return f"did you mean '{close[0]}'?" if close else None


_VAR = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")


def _substitute(value, variables, doc, keys):
    if isinstance(value, str):
        whole = _VAR.fullmatch(value)
        if whole:
            name = whole.group(1)
            if name not in variables:
                raise _err(doc, keys, f"unknown variable '${{{name}}}'",
                           hint=_did_you_mean(name, variables) or "define it under vars:")
            return variables[name]

        def repl(m):
            if m.group(1) not in variables:
                raise _err(doc, keys, f"unknown variable '${{{m.group(1)}}}'",
                           hint=_did_you_mean(m.group(1), variables) or "define it under vars:")
            return str(variables[m.group(1)])

        return _VAR.sub(repl, value)
    if isinstance(value, dict):
        return {k: _substitute(v, variables, doc, keys + (k,)) for k, v in value.items()}
    if isinstance(value, list):
        return [_substitute(v, variables, doc, keys + (i,)) for i, v in enumerate(value)]
    return value


def _check_param(doc, keys, product, spec: Param, value):
    if value is None and (spec.nullable or spec.default is None):
        return None
    t = spec.type
    if t is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if t is str and isinstance(value, (int, float)) and not isinstance(value, bool) and \
            spec.choices and str(value) in spec.choices:
        value = str(value)
    if not isinstance(value, t) or (t is not bool and isinstance(value, bool)):
        raise _err(doc, keys, f"'{spec.name}' must be {t.__name__}, not {type(value).__name__} "
                   f"({value!r})", product=product)
    if t is float and not math.isfinite(value):
        raise _err(doc, keys, f"'{spec.name}' must be finite, not {value}", product=product)
    if spec.choices and value not in spec.choices:
        raise _err(doc, keys, f"'{spec.name}' must be one of {', '.join(spec.choices)}, "
                   f"not '{value}'", hint=_did_you_mean(value, spec.choices), product=product)
    if spec.min is not None and value < spec.min or spec.max is not None and value > spec.max:
        raise _err(doc, keys, f"'{spec.name}' = {value} is out of range "
                   f"[{spec.min:g}, {spec.max:g}]", product=product)
    return value


def _expand_batches(doc, products: dict, root: Path) -> dict:
    """``for_each`` products -> one product per item, with templates filled in."""
    out = {}
    for name, body in products.items():
        if not isinstance(body, dict) or "for_each" not in body:
            out[name] = (body, ("products", name), None)
            continue
        keys = ("products", name, "for_each")
        spec = body["for_each"]
        if isinstance(spec, dict) and set(spec) == {"glob"} and isinstance(spec["glob"], str):
            items = sorted(os.path.relpath(p, root) for p in globmod.glob(str(root / spec["glob"])))
            if not items:
                raise _err(doc, keys, f"glob '{spec['glob']}' matches no file", product=name)
        elif isinstance(spec, list) and all(isinstance(i, str) for i in spec) and spec:
            items = spec
        else:
            raise _err(doc, keys, "for_each takes a non-empty list of strings or {glob: pattern}",
                       product=name)
        template = {k: v for k, v in body.items() if k != "for_each"}
        for index, item in enumerate(items):
            fields = {"item": item, "stem": Path(item).stem, "name": Path(item).name,
                      "index": index}
            filled = {}
            for k, v in template.items():
                try:
                    filled[k] = v.format_map(fields) if isinstance(v, str) else v
                except (KeyError, ValueError, IndexError) as exc:
                    raise _err(doc, ("products", name, k), f"bad template {v!r}: {exc}",
                               hint="templates may use {item}, {stem}, {name}, {index}",
                               product=name) from None
            out[f"{name}[{fields['stem']}]"] = (filled, ("products", name), name)
    return out


def validate(doc: Document, overrides: dict | None = None) -> Recipe:
    """Check everything that can be checked without reading inputs; apply defaults."""
    data = doc.data
    if not isinstance(data, dict):
        raise _err(doc, (), "a recipe is a mapping with version, inputs and products")
    for key in data:
        if key not in TOP_KEYS:
            raise _err(doc, (key,), f"unknown top-level key '{key}'", at_key=True,
                       hint=_did_you_mean(key, TOP_KEYS) or f"use {', '.join(TOP_KEYS)}")
    if data.get("version") != SCHEMA_VERSION:
        raise _err(doc, ("version",), f"version must be {SCHEMA_VERSION}, not "
                   f"{data.get('version')!r}", hint="add 'version: 1' at the top")
    variables = data.get("vars") or {}
    if not isinstance(variables, dict):
        raise _err(doc, ("vars",), "vars must be a mapping of names to values")
    variables = dict(variables)
    for k, v in (overrides or {}).items():
        variables[k] = v
    data = _substitute({k: v for k, v in data.items() if k != "vars"}, variables, doc, ())
    root = doc.path.parent.resolve()
    raw_inputs = data.get("inputs") or {}
    if not isinstance(raw_inputs, dict):
        raise _err(doc, ("inputs",), "inputs must be a mapping of names to file paths")
    inputs = {}
    for name, value in raw_inputs.items():
        if not isinstance(value, str) or not value:
            raise _err(doc, ("inputs", name), f"input '{name}' must be a file path")
        inputs[name] = (root / value, doc.where("inputs", name))
    raw_products = data.get("products")
    if not isinstance(raw_products, dict) or not raw_products:
        raise _err(doc, ("products",), "a recipe needs a non-empty 'products' mapping")
    expanded = _expand_batches(doc, raw_products, root)
    names = set(expanded) | set(raw_products)
    clash = set(inputs) & names
    if clash:
        name = min(clash)
        raise _err(doc, ("products", name), f"'{name}' names both an input and a product",
                   hint="rename one of them")
    products = {}
    outputs_seen: dict = {}
    for name, (body, keys, batch) in expanded.items():
        products[name] = _product(doc, name, body, keys, batch, inputs, set(expanded), root)
        for out in products[name].all_outputs:
            if out in outputs_seen:
                raise _err(doc, keys + ("output",), f"writes {out}, which product "
                           f"'{outputs_seen[out]}' writes too", product=name,
                           hint="give every product its own output path")
            outputs_seen[out] = name
        for out in products[name].all_outputs:
            _check_writable(doc, keys + ("output",), name, out)
    return Recipe(doc.path, root, inputs, products, doc)


def _check_writable(doc, keys, name, path: Path) -> None:
    parent = path.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        raise _err(doc, keys, f"cannot write {path}: {parent} is not a writable folder",
                   product=name, hint="choose an output path inside a folder you can write")


def _product(doc, name, body, keys, batch, inputs, product_names, root) -> Product:
    if not isinstance(body, dict):
        raise _err(doc, keys, "a product is a mapping with an 'op' and its parameters",
                   product=name)
    op_name = body.get("op")
    if op_name not in OPS:
        raise _err(doc, keys + ("op",), f"unknown op '{op_name}'", product=name,
                   hint=_did_you_mean(op_name, OPS) or f"use one of {', '.join(OPS)}")
    spec = OPS[op_name]
    allowed = set(PRODUCT_KEYS) | set(spec.inputs) | {p.name for p in spec.params}
    for key in body:
        if key not in allowed:
            raise _err(doc, keys + (key,), f"unknown key '{key}' for op '{op_name}'",
                       product=name, at_key=True, hint=_did_you_mean(key, allowed) or
                       f"{op_name} takes {', '.join(sorted(allowed))}")
    refs = {}
    for slot, required in spec.inputs.items():
        value = body.get(slot)
        if value is None:
            if required:
                raise _err(doc, keys, f"op '{op_name}' needs input '{slot}'", product=name,
                           hint=f"name an input or product: {slot}: NAME")
            continue
        if not isinstance(value, str):
            raise _err(doc, keys + (slot,), f"input '{slot}' must name an input or product",
                       product=name)
        if value in inputs:
            refs[slot] = Ref("input", value)
        elif value in product_names:
            refs[slot] = Ref("product", value)
        elif batch is not None:
            refs[slot] = Ref("path", str(root / value))
        else:
            raise _err(doc, keys + (slot,), f"'{value}' is neither an input nor a product",
                       product=name, hint=_did_you_mean(value, set(inputs) | product_names))
    params = {}
    for p in spec.params:
        if p.name in body:
            params[p.name] = _check_param(doc, keys + (p.name,), name, p, body[p.name])
        elif p.default is REQUIRED:
            raise _err(doc, keys, f"op '{op_name}' needs parameter '{p.name}'", product=name)
        else:
            params[p.name] = p.default
    output = body.get("output")
    if not isinstance(output, str) or not output:
        raise _err(doc, keys, "every product needs an 'output' path", product=name)
    extra = {k: root / params[k] for k in spec.extra_outputs if params.get(k)}
    expect = body.get("expect") or []
    expect = [expect] if isinstance(expect, dict) else expect
    if not isinstance(expect, list):
        raise _err(doc, keys + ("expect",), "expect is a mapping or a list of mappings",
                   product=name)
    checked = []
    for i, e in enumerate(expect):
        ek = keys + ("expect",) + ((i,) if isinstance(body.get("expect"), list) else ())
        if not isinstance(e, dict) or "golden" not in e:
            raise _err(doc, ek, "an expect entry needs a 'golden' file", product=name)
        for k, v in e.items():
            if k not in EXPECT_KEYS:
                raise _err(doc, ek + (k,), f"unknown expect key '{k}'", product=name, at_key=True,
                           hint=_did_you_mean(k, EXPECT_KEYS))
            t = EXPECT_KEYS[k][0]
            if t is float and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            if not isinstance(v, t) or isinstance(v, bool):
                raise _err(doc, ek + (k,), f"expect '{k}' must be {t.__name__}", product=name)
        item = dict(e)
        item["golden"] = root / e["golden"]
        checked.append(item)
    return Product(name, spec, params, refs, root / output, extra, checked, doc.where(*keys))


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
        if p.default is not REQUIRED and p.default is not None:
            s["default"] = p.default
        if p.doc:
            s["description"] = p.doc
        if p.type is not str:  # a whole-string ${variable} stands for any type
            return {"anyOf": [s, {"type": "string", "pattern": _VAR.pattern.join("^$")}],
                    **({"description": p.doc} if p.doc else {})}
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
        props.update({slot: {"type": "string", "description": "an input or product name"}
                      for slot in op.inputs})
        props.update({p.name: param_schema(p) for p in op.params})
        required = ["op", "output"] + [s for s, r in op.inputs.items() if r] + \
            [p.name for p in op.params if p.default is REQUIRED]
        variants.append({"type": "object", "description": op.doc, "properties": props,
                         "required": required, "additionalProperties": False})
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
