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

A product with ``for_each`` (a list of paths, ``{glob: pattern}`` or
``{items: [...]}``, optionally with ``as: TEMPLATE``) expands into one product
per item, named ``name[stem]`` (or ``name[TEMPLATE]``); its strings, nested
ones such as ``expect:`` included, may use ``{item}``, ``{stem}``, ``{name}``,
``{parent}``, ``{dir}`` and ``{index}``, and its input slots may then hold
path templates instead of names. The batch's own name stands for all of its
products as a target.
"""

from __future__ import annotations

import functools
import glob as globmod
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from bakery.errors import RecipeError
from bakery.recipe.load import MAX_RECIPE_BYTES, Document
from bakery.registry import OPS, MipFamily, OpSpec, Param, ParamError
from bakery.values import closest, did_you_mean, mip_base

SCHEMA_VERSION = 1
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
PRODUCT_KEYS = ("op", "output", "expect", "for_each")
TOP_KEYS = ("version", "vars", "inputs", "products", "allow_outside")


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
    extra_outputs: dict     # param -> Path (the op's ``writes`` parameters)
    expect: list = field(default_factory=list)
    where: str = ""
    batch: str | None = None   # the for_each product it was expanded from

    @functools.cached_property
    def all_outputs(self) -> list:
        """Every file the product writes: paths, and :class:`MipFamily` where the count of mip
        files depends on the input (from the op's declaration). Cached: call
        :meth:`moved` after changing ``output`` or ``extra_outputs``."""
        return self.op.output_files(self.output, self.resolved_params)

    def moved(self) -> None:
        """Forget the cached output list (the outputs were moved, as ``bakery test`` does)."""
        self.__dict__.pop("all_outputs", None)

    @property
    def resolved_params(self) -> dict:
        """The parameters with output-path parameters resolved against the recipe folder."""
        if not self.extra_outputs:
            return self.params
        return {**self.params, **{k: str(v) for k, v in self.extra_outputs.items()}}


@dataclass
class Recipe:
    path: Path
    root: Path
    inputs: dict            # name -> (Path, where)
    products: dict          # name -> Product
    document: Document
    batches: dict = field(default_factory=dict)   # for_each name -> Batch

    def glob_folders(self, names) -> list[Path]:
        """The folders whose listings decide the batches of the products ``names``."""
        wanted = {self.products[n].batch for n in names} - {None}
        return sorted({f for b in wanted for f in self.batches[b].folders})


def _err(doc: Document, keys, message: str, hint: str | None = None, product: str | None = None,
         at_key: bool = False):
    where = doc.where_key(*keys) if at_key else doc.where(*keys)
    label = f"product '{product}': " if product else ""
    return RecipeError(f"{where}: {label}{message}", hint=hint)




_VAR = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")
#: The most characters ``${variable}`` substitution and ``for_each`` templates may add to a
#: recipe, all strings together (a recipe file is at most this many bytes itself).
MAX_EXPANSION = MAX_RECIPE_BYTES
#: How deep variables may name variables (``a: ${b}``, ``b: ${c}``, ...).
MAX_VARIABLE_DEPTH = 64


class _Budget:
    """The characters substitution and templates have made so far, against
    :data:`MAX_EXPANSION`: refused before a string beyond it is built."""

    def __init__(self):
        self.made = 0

    def take(self, size: int, doc, keys, what: str, product: str | None = None) -> None:
        self.made += size
        if self.made > MAX_EXPANSION:
            raise _err(doc, keys, f"{what} expand the recipe beyond {MAX_EXPANSION:,} "
                       "characters", product=product,
                       hint="variables and templates that double themselves grow "
                            "exponentially; write the value out instead")


def _used_variables(value, found: set) -> set:
    """The names of every ``${name}`` in the strings of ``value`` (nested ones included)."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, str):
            if "${" in v:
                found.update(_VAR.findall(v))
        elif isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return found


def _check_overrides(doc, variables: dict, overrides: dict) -> None:
    """Refuse a ``--set NAME`` the recipe neither defines under ``vars:`` nor uses as
    ``${NAME}`` (a typo would be ignored otherwise): usage error, with the nearest name."""
    from bakery.errors import UsageError

    unknown = [k for k in overrides if k not in variables]
    if not unknown:
        return
    used = _used_variables(doc.data, set())
    for name in unknown:
        if name not in used:
            names = sorted(set(variables) | used)
            raise UsageError(f"--set {name}: the recipe {doc.path} has no variable '{name}'",
                             hint=did_you_mean(name, names) or
                             (f"its variables: {', '.join(names[:20])}" if names else
                              "it has no variables: define them under vars:"))


def _resolve_variables(variables: dict, doc, budget: _Budget) -> dict:
    """``variables`` with the ``${name}`` in their own values replaced, deepest first, within
    :data:`MAX_EXPANSION` and :data:`MAX_VARIABLE_DEPTH`; a variable that names itself
    (directly or not) is refused, naming the cycle."""
    done: dict = {}

    def resolve(name: str, chain: list):
        if name in done:
            return done[name]
        keys = ("vars", name)
        if name in chain:
            cycle = " -> ".join(chain[chain.index(name):] + [name])
            raise _err(doc, keys, f"variables refer to themselves: {cycle}",
                       hint="a variable cannot name itself, directly or not")
        if len(chain) >= MAX_VARIABLE_DEPTH:
            raise _err(doc, keys, f"variables name variables more than {MAX_VARIABLE_DEPTH} "
                       "deep", hint="write the value out instead")
        lookup = _lookup(variables, doc, lambda n: resolve(n, chain + [name]))
        done[name] = _expand(variables[name], lookup, doc, keys, budget)
        return done[name]

    for name in variables:
        resolve(name, [])
    return done


def _lookup(variables, doc, get=None):
    """``find(name, keys)``: the value of variable ``name`` (through ``get`` when given), or
    the unknown-variable error at ``keys``."""
    def find(name, keys):
        if name not in variables:
            raise _err(doc, keys, f"unknown variable '${{{name}}}'",
                       hint=did_you_mean(name, variables) or "define it under vars:")
        return get(name) if get else variables[name]
    return find


def _expand(value, lookup, doc, keys, budget: _Budget):
    """``value`` with every ``${name}`` in its strings replaced by ``lookup(name, keys)``: a
    whole string ``${name}`` by the value itself (any type), else by its text."""
    if isinstance(value, str):
        if "${" not in value:
            return value
        whole = _VAR.fullmatch(value)
        if whole:
            return lookup(whole.group(1), keys)
        pieces = []
        end = size = 0
        for m in _VAR.finditer(value):
            text = lookup(m.group(1), keys)
            text = text if isinstance(text, str) else str(text)
            pieces += [value[end:m.start()], text]
            size += m.start() - end + len(text)
            end = m.end()
        pieces.append(value[end:])
        budget.take(size + len(value) - end, doc, keys, "variables")
        return "".join(pieces)
    if isinstance(value, dict):
        return {k: _expand(v, lookup, doc, keys + (k,), budget) for k, v in value.items()}
    if isinstance(value, list):
        return [_expand(v, lookup, doc, keys + (i,), budget) for i, v in enumerate(value)]
    return value


def _substitute(value, variables, doc, keys, budget: _Budget | None = None):
    """``value`` with the (resolved) ``variables`` substituted; see :func:`_expand`."""
    return _expand(value, _lookup(variables, doc), doc, keys, budget or _Budget())


def _check_param(doc, keys, product, spec: Param, value):
    try:
        return spec.check(value)
    except ParamError as exc:
        raise _err(doc, keys, exc.message, hint=exc.hint, product=product) from None


#: The most problems one validation reports before it stops counting.
MAX_PROBLEMS = 20
#: Fields a ``for_each`` template may use.
TEMPLATE_FIELDS = ("item", "stem", "name", "parent", "dir", "index")
FOR_EACH_KEYS = ("glob", "items", "as")


class _Problems:
    """The recipe errors of one validation, reported together (up to :data:`MAX_PROBLEMS`)."""

    def __init__(self):
        self.errors: list = []

    def add(self, exc: RecipeError) -> None:
        from bakery.errors import RecipeErrors

        self.errors.extend(exc.errors if isinstance(exc, RecipeErrors) else [exc])
        if len(self.errors) >= MAX_PROBLEMS:
            raise RecipeErrors(self.errors[:MAX_PROBLEMS], truncated=True) from None

    def check(self) -> None:
        from bakery.errors import RecipeErrors

        if len(self.errors) == 1:
            raise self.errors[0]
        if self.errors:
            raise RecipeErrors(self.errors)


@dataclass
class Batch:
    """A ``for_each`` product as written: the products it expanded into (in item order) and,
    for a glob, the folders whose listing decides its items (a depfile names them, so Make
    reruns when a file is added or removed there)."""

    name: str
    products: list
    folders: list


#: Widest field a template may format (``{index:>N}``), and the most precision it may ask.
MAX_TEMPLATE_WIDTH = 4096


class _Templates:
    """Fills ``for_each`` templates: each distinct string is checked once (only the
    :data:`TEMPLATE_FIELDS`, no attribute or index lookups, no nested fields, widths and
    precisions at most :data:`MAX_TEMPLATE_WIDTH`) and every filled string counts against
    the recipe's expansion budget."""

    def __init__(self, budget: _Budget):
        self.budget = budget
        self.checked: set = set()

    def check(self, text: str) -> None:
        if text in self.checked:
            return
        import string

        for _, field_name, spec, _ in string.Formatter().parse(text):
            if field_name is None:
                continue
            if field_name not in TEMPLATE_FIELDS:
                close = closest(field_name, TEMPLATE_FIELDS)
                raise ValueError(f"unknown field '{{{field_name}}}' in '{text}'" +
                                 (f" (did you mean '{{{close}}}'?)" if close else ""))
            if "{" in spec:
                raise ValueError(f"a format spec cannot hold a field: '{text}'")
            if any(len(n) > 4 or int(n) > MAX_TEMPLATE_WIDTH for n in re.findall(r"\d+", spec)):
                raise ValueError(f"a field is at most {MAX_TEMPLATE_WIDTH} wide or precise, "
                                 f"not '{{{field_name}:{spec}}}'")
        self.checked.add(text)

    def fill(self, value, fields: dict, doc, keys, product: str):
        """``value`` with every string in it (nested mappings and lists included, so
        ``expect:`` too) formatted from the template ``fields``."""
        if isinstance(value, str):
            if "{" not in value and "}" not in value:
                return value
            try:
                self.check(value)
                text = value.format_map(fields)
            except (KeyError, ValueError, IndexError, AttributeError) as exc:
                raise _err(doc, keys, f"bad template: {exc}", product=product,
                           hint="templates may use " +
                           ", ".join(f"{{{f}}}" for f in TEMPLATE_FIELDS)) from None
            self.budget.take(len(text), doc, keys, "for_each templates", product)
            return text
        if isinstance(value, dict):
            return {k: self.fill(v, fields, doc, keys + (k,), product) for k, v in value.items()}
        if isinstance(value, list):
            return [self.fill(v, fields, doc, keys + (i,), product) for i, v in enumerate(value)]
        return value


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
                raise _err(doc, keys + (k,), f"unknown for_each key '{k}'", product=name,
                           at_key=True, hint=did_you_mean(k, FOR_EACH_KEYS) or
                           "for_each takes glob: or items:, and as:")
        if "as" in spec:
            template = spec["as"]
            if not isinstance(template, str) or not template:
                raise _err(doc, keys + ("as",), "for_each 'as' is a template such as "
                           "'{parent}_{stem}'", product=name)
        if ("glob" in spec) == ("items" in spec):
            raise _err(doc, keys, "for_each takes either glob: or items:", product=name)
        spec = spec.get("glob", spec.get("items"))
        if isinstance(spec, str):
            items = sorted(os.path.relpath(p, root) for p in globmod.glob(str(root / spec)))
            if not items:
                raise _err(doc, keys, f"glob '{spec}' matches no file", product=name,
                           hint="check the pattern (relative to the recipe file)")
            return items, template, glob_folders(root, spec)
    if isinstance(spec, list) and spec and all(isinstance(i, str) and i and "\0" not in i
                                               for i in spec):
        return spec, template, []
    raise _err(doc, keys, "for_each takes a non-empty list of paths, {glob: pattern} or "
               "{items: [...]} (and optionally as: TEMPLATE)", product=name)


def _expand_batches(doc, products: dict, root: Path, problems: _Problems, budget: _Budget):
    """``for_each`` products -> one product per item, with templates filled in everywhere
    (``expect:`` included). Two items that would make one product name are refused, both
    named. Returns the expanded products and the batches."""
    out: dict = {}
    batches: dict = {}
    templates = _Templates(budget)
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
                    raise _err(doc, keys, f"items '{item}' and {other} both make product "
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


def validate(doc: Document, overrides: dict | None = None,
             allow_outside: list | None = None) -> Recipe:
    """Check everything that can be checked without reading inputs; apply defaults.

    Every problem found is reported at once (up to :data:`MAX_PROBLEMS`, as one
    :class:`~bakery.errors.RecipeErrors`); a single one as its own :class:`RecipeError`.
    Outputs must stay inside the recipe's folder tree, or inside a folder named by the
    recipe's ``allow_outside`` list (relative to the recipe) or by ``allow_outside`` (the
    CLI's ``--allow-outside DIR``, relative to the current folder)."""
    data = doc.data
    _real_folder.cache_clear()
    _nearest_writable_folder.cache_clear()
    problems = _Problems()
    if not isinstance(data, dict):
        raise _err(doc, (), "a recipe is a mapping with version, inputs and products")
    for key in data:
        if key not in TOP_KEYS:
            problems.add(_err(doc, (key,), f"unknown top-level key '{key}'", at_key=True,
                              hint=did_you_mean(key, TOP_KEYS) or
                              f"use {', '.join(TOP_KEYS)}"))
    if data.get("version") != SCHEMA_VERSION:
        problems.add(_err(doc, ("version",), f"version must be {SCHEMA_VERSION}, not "
                          f"{data.get('version')!r}", hint="add 'version: 1' at the top"))
    variables = data.get("vars") or {}
    if not isinstance(variables, dict):
        problems.add(_err(doc, ("vars",), "vars must be a mapping of names to values"))
        problems.check()
    variables = dict(variables)
    _check_overrides(doc, variables, overrides or {})
    variables.update(overrides or {})
    budget = _Budget()
    try:
        variables = _resolve_variables(variables, doc, budget)
        data = _substitute({k: v for k, v in data.items() if k != "vars"}, variables, doc, (),
                           budget)
    except RecipeError as exc:
        problems.add(exc)
        problems.check()
    root = doc.path.parent.resolve()
    raw_inputs = data.get("inputs") or {}
    if not isinstance(raw_inputs, dict):
        problems.add(_err(doc, ("inputs",), "inputs must be a mapping of names to file paths"))
        raw_inputs = {}
    inputs = {}
    for name, value in raw_inputs.items():
        try:
            if not isinstance(name, str) or not name:
                raise _err(doc, ("inputs", name), f"input names are text, not {name!r}",
                           at_key=True, hint="quote the name, or use letters, digits and _")
            if not isinstance(value, str) or not value or "\0" in value:
                raise _err(doc, ("inputs", name), f"input '{name}' must be a file path")
            _check_path_text(doc, ("inputs", name), None, value)
        except RecipeError as exc:
            problems.add(exc)
            continue
        inputs[name] = (root / value, doc.where("inputs", name))
    raw_products = data.get("products")
    if not isinstance(raw_products, dict) or not raw_products:
        problems.add(_err(doc, ("products",), "a recipe needs a non-empty 'products' mapping"))
        problems.check()
    named = {}
    for name, body in raw_products.items():
        if not isinstance(name, str) or not name or "\0" in name:
            problems.add(_err(doc, ("products", name), f"product names are text, not {name!r}",
                              at_key=True, hint="quote the name, or use letters, digits and _"))
        else:
            named[name] = body
    expanded, batches = _expand_batches(doc, named, root, problems, budget)
    names = set(expanded) | set(named)
    for name in sorted(set(inputs) & names):
        problems.add(_err(doc, ("products", name), f"'{name}' names both an input and a "
                          "product", hint="rename one of them"))
    products = {}
    product_names = set(expanded)
    for name, (body, keys, batch) in expanded.items():
        try:
            products[name] = _product(doc, name, body, keys, batch, inputs, product_names, root)
        except RecipeError as exc:
            problems.add(exc)
    written = _check_outputs(doc, expanded, products, inputs, problems)
    try:
        roots = [root] + _allowed_roots(doc, data.get("allow_outside"), root) + \
            [Path(os.path.realpath(d)) for d in (allow_outside or [])]
    except RecipeError as exc:
        problems.add(exc)
        roots = [root]
    _check_confined(doc, expanded, written, roots, problems)
    problems.check()
    for batch in batches.values():
        for member in batch.products:
            products[member].batch = batch.name
    return Recipe(doc.path, root, inputs, products, doc, batches)


def _allowed_roots(doc, value, root: Path) -> list[Path]:
    if value is None:
        return []
    if not isinstance(value, list) or not all(isinstance(v, str) and v and "\0" not in v
                                              for v in value):
        raise _err(doc, ("allow_outside",), "allow_outside is a list of folders (relative to "
                   "the recipe) that outputs may be written in")
    return [canonical(root / v) for v in value]


def _inside(folder: Path, roots: list[Path]) -> bool:
    return any(folder == r or r in folder.parents for r in roots)


def _check_confined(doc, expanded, written, roots: list[Path], problems: _Problems) -> None:
    """Outputs (``written``: canonical path, product) stay under the recipe's folder (or an
    allowed one): someone else's recipe cannot write over ``../../`` or absolute paths
    without saying so."""
    inside = functools.lru_cache(maxsize=4096)(lambda folder: _inside(Path(folder), roots))
    for path, name in written:
        if not inside(os.path.dirname(path)):
            problems.add(_err(doc, expanded[name][1] + ("output",), f"writes {path}, outside "
                              f"the recipe's folder {roots[0]}", product=name,
                              hint="write under the recipe's folder, or allow the folder: "
                                   "allow_outside: [DIR] in the recipe, or bakery bake "
                                   "--allow-outside DIR"))


def canonical(path) -> Path:
    """One identity per file, whatever its spelling (``out/../out/x.png``, links).

    The folder part is resolved once per folder (a recipe of 100,000 products writes into a
    few folders); a name that is itself a symbolic link is resolved in full."""
    return Path(_canon(path))


def _canon(path) -> str:
    """:func:`canonical` as a string."""
    text = os.fspath(path)
    folder, name = os.path.split(text)
    full = os.path.join(_real_folder(folder or "."), name)
    if name in ("", ".", "..") or os.path.islink(full):
        return os.path.realpath(text)
    return full


def _identity(path, real: str | None = None) -> tuple:
    """:func:`bakery.io.files.identity` through :func:`canonical` (one stat per file);
    ``real`` is the canonical path when the caller has it already."""
    real = real if real is not None else _canon(path)
    try:
        st = os.stat(real)
        return ("inode", st.st_dev, st.st_ino)
    except OSError:
        return ("path", real)


@functools.lru_cache(maxsize=4096)
def _real_folder(folder: str) -> str:
    return os.path.realpath(folder)


def _mip_key(path) -> str | None:
    """The level-0 file a file named like a mip level belongs to (``{stem}_mip{N}{ext}``)."""
    base = mip_base(path)
    return str(base) if base is not None else None


def _clash(doc, keys, name: str, other: str | None, shown) -> None:
    if other is not None and other != name:
        raise _err(doc, keys, f"writes {shown}, which product '{other}' writes too",
                   product=name, hint="give every product its own output path")


def _check_outputs(doc, expanded, products, inputs, problems: _Problems) -> list:
    """No two products write one file (mip families included); no product writes onto an
    input of the recipe or onto the recipe itself, whatever the spelling (links and hard
    links are one file); every output folder is writable. Linear in the outputs: files and
    mip families are indexed, never compared pairwise."""
    reads = {_identity(doc.path): (canonical(doc.path), "the recipe file itself")}
    for n, (path, _) in inputs.items():
        reads.setdefault(_identity(path), (canonical(path), f"input '{n}'"))
    for name, product in products.items():
        for ref in product.inputs.values():
            if ref.kind == "path":
                reads.setdefault(_identity(ref.name), (canonical(ref.name),
                                                       f"an input of product '{name}'"))
    read_mips = {k: v for v in reads.values() if (k := _mip_key(v[0])) is not None}
    listing = functools.lru_cache(maxsize=None)(os.listdir)   # folders of mip families
    exact: dict = {}          # identity -> (canonical path, product)
    exact_mips: dict = {}     # level-0 file of an exact output named like a mip -> product
    families: dict = {}       # canonical level-0 file of a mip family -> product
    for name, product in products.items():
        try:
            _product_outputs(doc, expanded, name, product, reads, read_mips, exact,
                             exact_mips, families, listing)
        except RecipeError as exc:
            problems.add(exc)
    written = list(exact.values()) + [(base, name) for base, name in families.items()]
    for path, name in written:
        try:
            _check_writable(doc, expanded[name][1] + ("output",), name, path)
        except RecipeError as exc:
            problems.add(exc)
    return written


def _product_outputs(doc, expanded, name, product, reads, read_mips, exact, exact_mips,
                     families, listing) -> None:
    """The checks of :func:`_check_outputs` for one product (raises its first problem). The
    level files of a mip family already on disk are checked as exact outputs (a level that is
    a link to an input, or out of the recipe's folder, is refused like a named output)."""
    keys = expanded[name][1] + ("output",)

    def exact_output(out) -> None:
        _check_path_text(doc, keys, name, str(out))
        path = _canon(out)
        key = _identity(out, path)
        if key in reads:
            raise _err(doc, keys, f"would overwrite {reads[key][0]}, {reads[key][1]}",
                       product=name, hint="write outputs to their own files, never onto "
                                          "what a recipe reads")
        mip = _mip_key(path)
        _clash(doc, keys, name,
               exact[key][1] if key in exact else families.get(mip) if mip else None, out)
        exact[key] = (path, name)
        if mip is not None:
            exact_mips.setdefault(mip, name)

    for out in product.all_outputs:
        if isinstance(out, MipFamily):
            _check_path_text(doc, keys, name, str(out.base))
            fam = str(canonical(out.base))
            _clash(doc, keys, name, families.get(fam) or exact_mips.get(fam), out)
            families[fam] = name
            if fam in read_mips:
                hit = read_mips[fam]
                raise _err(doc, keys, f"a mip level would overwrite {hit[0]}, {hit[1]}",
                           product=name, hint="choose another output name")
            for level in out.present(listing):
                exact_output(level)
            continue
        exact_output(out)


def _check_path_text(doc, keys, name, path: str) -> None:
    from bakery.errors import UsageError
    from bakery.io.files import check_path_text

    try:
        check_path_text(path, "output")
    except UsageError as exc:
        raise _err(doc, keys, exc.message, hint=exc.hint, product=name) from None


def _check_writable(doc, keys, name, path) -> None:
    parent = _nearest_writable_folder(os.path.dirname(os.fspath(path)))
    if parent is not None:
        raise _err(doc, keys, f"cannot write {path}: {parent} is not a writable folder",
                   product=name, hint="choose an output path inside a folder you can write")


@functools.lru_cache(maxsize=4096)
def _nearest_writable_folder(folder: str) -> str | None:
    """None when outputs can be made in ``folder``; else the existing ancestor that blocks."""
    parent = Path(folder)
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK):
        return str(parent)
    return None


def _product(doc, name, body, keys, batch, inputs, product_names, root) -> Product:
    """The product ``name`` checked; every problem it has is raised together (a
    :class:`RecipeErrors` when there are several), so one run shows them all."""
    from bakery.errors import RecipeErrors

    if not isinstance(body, dict):
        raise _err(doc, keys, "a product is a mapping with an 'op' and its parameters",
                   product=name)
    op_name = body.get("op")
    if not isinstance(op_name, str) or op_name not in OPS:
        raise _err(doc, keys + ("op",), f"unknown op {op_name!r}", product=name,
                   hint=did_you_mean(op_name, OPS) or f"use one of {', '.join(OPS)}")
    spec = OPS[op_name]
    errors: list = []

    def problem(at, message, hint=None, at_key=False):
        errors.append(_err(doc, at, message, hint=hint, product=name, at_key=at_key))

    slots = {slot.name: slot for slot in spec.slots}
    allowed = set(PRODUCT_KEYS) | set(slots) | set(spec.param_names)
    for key in body:
        if key not in allowed:
            problem(keys + (key,), f"unknown key '{key}' for op '{op_name}'", at_key=True,
                    hint=did_you_mean(key, allowed) or
                    f"{op_name} takes {', '.join(sorted(allowed))}")
    refs = {}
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
        if p.name in body:
            try:
                given[p.name] = _check_param(doc, keys + (p.name,), name, p, body[p.name])
            except RecipeError as exc:
                errors.append(exc)
    output = body.get("output")
    if not isinstance(output, str) or not output or "\0" in output:
        problem(keys, "every product needs an 'output' path")
        out_path = None
    else:
        out_path = root / output
    checked = _expect_entries(doc, name, body, keys, root, errors)
    if errors:
        raise errors[0] if len(errors) == 1 else RecipeErrors(errors)
    try:
        params = spec.validate(given, set(refs), out_path)
    except ParamError as exc:   # a rule tying parameters together, or a missing one
        at = keys + (exc.param,) if exc.param in body else keys
        raise _err(doc, at, exc.message, hint=exc.hint, product=name) from None
    extra = {p.name: root / params[p.name] for p in spec.params if p.writes and params[p.name]}
    return Product(name, spec, params, refs, out_path, extra, checked, doc.where(*keys))


def _expect_entries(doc, name, body, keys, root, errors: list) -> list:
    """The product's ``expect:`` entries checked (goldens resolved against ``root``); each
    problem is appended to ``errors``."""
    expect = body.get("expect") or []
    expect = [expect] if isinstance(expect, dict) else expect
    if not isinstance(expect, list):
        errors.append(_err(doc, keys + ("expect",), "expect is a mapping or a list of "
                           "mappings", product=name))
        return []
    checked = []
    for i, e in enumerate(expect):
        ek = keys + ("expect",) + ((i,) if isinstance(body.get("expect"), list) else ())
        if not isinstance(e, dict) or "golden" not in e:
            errors.append(_err(doc, ek, "an expect entry needs a 'golden' file", product=name))
            continue
        fine = True
        for k, v in e.items():
            if k not in EXPECT_KEYS:
                errors.append(_err(doc, ek + (k,), f"unknown expect key '{k}'", product=name,
                                   at_key=True, hint=did_you_mean(k, EXPECT_KEYS)))
                fine = False
                continue
            t = EXPECT_KEYS[k][0]
            if t is float and isinstance(v, int) and not isinstance(v, bool):
                v = float(v)
            if not isinstance(v, t) or isinstance(v, bool):
                errors.append(_err(doc, ek + (k,), f"expect '{k}' must be {t.__name__}",
                                   product=name))
                fine = False
        if fine:
            item = dict(e)
            item["golden"] = root / e["golden"]
            checked.append(item)
    return checked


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
        if p.type is not str:  # a whole-string ${variable} stands for any type
            return {"anyOf": [s, {"type": "string", "pattern": _VAR.pattern.join("^$")}],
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
        props.update({p.name: param_schema(p) for p in op.params})
        required = ["op", "output"] + [s.name for s in op.slots if s.required] + \
            [p.name for p in op.params if p.required]
        variants.append({"type": "object", "description": op.summary, "properties": props,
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


def check_run_files(recipe: Recipe, writes: dict) -> None:
    """Refuse a run's own files (``--report``, ``--depfile``) onto the recipe, an input, a
    product's output or the recipe's state (its file, lock, journal or set-aside copy):
    exit 2, the option and the file named."""
    from bakery.errors import UsageError
    from bakery.io.paths import identity
    from bakery.recipe.state import state_path

    if all(path is None or str(path) == "-" for path in writes.values()):
        return
    taken = {identity(recipe.path): "the recipe"}   # io's identity: the flags' own spellings
    families: dict = {}   # real level-0 file of a mip family -> product
    state = state_path(recipe.path)
    for p in (state, *(state.with_name(state.name + s) for s in (".lock", ".journal", ".bad"))):
        taken.setdefault(identity(p), f"the recipe's state ({p.name})")
    for n, (path, _) in recipe.inputs.items():
        taken.setdefault(identity(path), f"input '{n}'")
    for name, product in recipe.products.items():
        for ref in product.inputs.values():
            if ref.kind == "path":
                taken.setdefault(identity(ref.name), f"an input of product '{name}'")
        for out in product.all_outputs:
            if isinstance(out, MipFamily):
                families.setdefault(os.path.realpath(out.base), name)
            else:
                taken.setdefault(identity(out), f"the output of product '{name}'")
    seen: dict = {}
    for flag, path in writes.items():
        if path is None or str(path) == "-":
            continue
        key = identity(path)
        if key in taken:
            raise UsageError(f"{flag} {path} would overwrite {taken[key]}",
                             hint="give it a file of its own")
        base = mip_base(os.path.realpath(path))
        if base is not None and str(base) in families:
            raise UsageError(f"{flag} {path} would overwrite a mip level of product "
                             f"'{families[str(base)]}'", hint="give it a file of its own")
        if key in seen:
            raise UsageError(f"{flag} {path} and {seen[key]} are one file",
                             hint="give each its own file")
        seen[key] = f"{flag} {path}"
