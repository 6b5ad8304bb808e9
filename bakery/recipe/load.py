"""YAML text to plain Python data, keeping the line and column of every value.

Positions are 1-based ``(line, column)`` keyed by the value's path, a tuple
of mapping keys and sequence indices: ``("products", "albedo", "scale")``.
Duplicate mapping keys are refused (PyYAML would silently keep the last).

Bounded: a recipe file larger than :data:`MAX_RECIPE_BYTES`, nested deeper than
:data:`MAX_DEPTH`, with recursive aliases, or whose aliases would expand it by
more than :data:`MAX_ALIAS_EXPANSION` nodes ("billion laughs") is refused with a
recipe error before anything is built from it.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass, field
from pathlib import Path

from bakery.errors import RecipeError

#: Largest recipe file read (bytes).
MAX_RECIPE_BYTES = 64 << 20
#: Deepest nesting of mappings and lists.
MAX_DEPTH = 64
#: How many nodes aliases may add to a recipe when expanded.
MAX_ALIAS_EXPANSION = 100_000


@dataclass
class Document:
    """A parsed recipe file: its data and where each value stands in the text."""

    path: Path
    data: object
    positions: dict = field(default_factory=dict)
    key_positions: dict = field(default_factory=dict)

    def where(self, *keys) -> str:
        """``file:line:column`` of the value at ``keys`` (or of its nearest parent)."""
        keys = tuple(keys)
        while keys and keys not in self.positions:
            keys = keys[:-1]
        line, col = self.positions.get(keys, (1, 1))
        return f"{self.path}:{line}:{col}"

    def where_key(self, *keys) -> str:
        """``file:line:column`` of the mapping key at ``keys`` (for unknown-key errors)."""
        if tuple(keys) in self.key_positions:
            line, col = self.key_positions[tuple(keys)]
            return f"{self.path}:{line}:{col}"
        return self.where(*keys)

    def renamed(self, at: tuple, names: dict) -> Document:
        """A view of this document in which the keys of the mapping at ``at`` are spelt
        ``names`` (new -> as written): positions of a renamed key point at the key the
        recipe wrote (an older parameter name)."""
        def rename(table: dict) -> dict:
            out = dict(table)
            for new, old in names.items():
                n = len(at)
                for keys, pos in table.items():
                    if keys[:n] == tuple(at) and len(keys) > n and keys[n] == old:
                        out[keys[:n] + (new,) + keys[n + 1:]] = pos
            return out
        return Document(self.path, self.data, rename(self.positions), rename(self.key_positions))


def load_text(text: str, path: str | Path = "<recipe>") -> Document:
    import yaml

    path = Path(path)
    if "\0" in text:
        raise RecipeError(f"{path}: the recipe contains a NUL character",
                          hint="is it a text file? Recipes are YAML text")
    loader = _loader_class()(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise RecipeError(f"{path}:1:1: the recipe is empty",
                              hint="start with 'version: 1' and a 'products:' mapping")
        if "*" in text:   # aliases need a '*': without one the walk below checks the depth
            _check_bounds(node, path)
        positions: dict = {}
        key_positions: dict = {}
        if "<<" in text:   # merge keys: PyYAML's constructor knows them; positions walked after
            data = loader.construct_document(node)
            _walk(node, data, (), positions, path, key_positions)
        else:              # one pass builds the data and records every position (fast)
            data = _build(loader, node, (), positions, path, key_positions)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{path}:{mark.line + 1}:{mark.column + 1}" if mark else str(path)
        context = ""
        if exc.context and exc.context_mark and exc.context_mark is not mark:
            context = (f" ({exc.context} at line {exc.context_mark.line + 1}, column "
                       f"{exc.context_mark.column + 1})")
        raise RecipeError(f"{where}: YAML syntax error: {exc.problem or exc}{context}",
                          hint="check the indentation and quoting around that line") from None
    except yaml.YAMLError as exc:
        raise RecipeError(f"{path}: YAML error: {' '.join(str(exc).split())}") from None
    except RecursionError:
        raise RecipeError(f"{path}: the recipe is nested too deeply",
                          hint=f"recipes nest at most {MAX_DEPTH} levels") from None
    finally:
        loader.dispose()
    return Document(path, data, positions, key_positions)


_STR_TAG = "tag:yaml.org,2002:str"
_INT_TAG = "tag:yaml.org,2002:int"
#: Most digits of an integer in a recipe (Python's limit for converting text to int).
MAX_INT_DIGITS = 4300
#: YAML 1.2 core schema scalars (https://yaml.org/spec/1.2.2/#1032-tag-resolution): the only
#: plain scalars read as booleans, integers and floats. Everything else YAML 1.1 (PyYAML) reads
#: as a number or a boolean (``010`` octal, ``1:30`` sexagesimal, ``1_000``, ``0b11``, ``yes``,
#: ``on``) is a string.
_CORE_BOOL = r"^(?:true|True|TRUE|false|False|FALSE)$"
_CORE_INT = r"^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$"
_CORE_FLOAT = (r"^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?"
               r"|[-+]?\.(?:inf|Inf|INF)|\.nan|\.NaN|\.NAN)$")
_CORE_TAGS = ("tag:yaml.org,2002:bool", _INT_TAG, "tag:yaml.org,2002:float")


def _core_int(loader, node) -> int:
    """A core-schema integer: decimal (``010`` is ten), ``0o`` octal or ``0x`` hexadecimal."""
    text = loader.construct_scalar(node)
    if text.startswith("0o"):
        return int(text, 8)    # Python reads the 0o / 0x prefix of its base
    if text.startswith("0x"):
        return int(text, 16)
    return int(text, 10)


def _core_float(loader, node) -> float:
    text = loader.construct_scalar(node).lower()
    if text.endswith(".inf"):
        return float("-inf") if text.startswith("-") else float("inf")
    if text == ".nan":
        return float("nan")
    return float(text)


def _core_bool(loader, node) -> bool:
    return loader.construct_scalar(node).lower() == "true"


@functools.lru_cache(maxsize=1)
def _loader_class():
    """The safe loader (libyaml's where present: about 10x faster) with YAML 1.2 core schema
    booleans, integers and floats in place of PyYAML's YAML 1.1 ones (``1e-3`` is a float,
    ``010`` the integer ten, ``0o17`` fifteen; ``1:30``, ``1_000``, ``0b11`` and ``yes`` are
    strings). Nulls (``~``, ``null``, empty) are as in both."""
    import yaml

    class RecipeLoader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):
        pass

    RecipeLoader.yaml_implicit_resolvers = {
        first: [(tag, regexp) for tag, regexp in resolvers if tag not in _CORE_TAGS]
        for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()}
    RecipeLoader.add_implicit_resolver("tag:yaml.org,2002:bool", re.compile(_CORE_BOOL),
                                       list("tTfF"))
    RecipeLoader.add_implicit_resolver(_INT_TAG, re.compile(_CORE_INT), list("-+0123456789"))
    RecipeLoader.add_implicit_resolver("tag:yaml.org,2002:float", re.compile(_CORE_FLOAT),
                                       list("-+0123456789."))
    RecipeLoader.add_constructor(_INT_TAG, _core_int)
    RecipeLoader.add_constructor("tag:yaml.org,2002:float", _core_float)
    RecipeLoader.add_constructor("tag:yaml.org,2002:bool", _core_bool)
    return RecipeLoader


def parse_value(text: str):
    """One YAML value as a recipe reads it (``--set NAME=VALUE``); :class:`ValueError` saying
    what is wrong when it is not one (a syntax error, a mapping spread over lines, an integer
    of more than :data:`MAX_INT_DIGITS` digits)."""
    import yaml

    try:
        doc = load_text(text, "<value>")
    except RecipeError as exc:
        raise ValueError(exc.message.removeprefix("<value>:").lstrip("0123456789:").strip()
                         ) from None
    except yaml.YAMLError as exc:   # pragma: no cover - load_text turns these into RecipeError
        raise ValueError(" ".join(str(exc).split())) from None
    return doc.data


def _scalar(loader, node, path):
    """A scalar node's value; an integer too long to convert is refused at its position."""
    if node.tag == _STR_TAG:
        return node.value
    if node.tag == _INT_TAG and len(node.value) > MAX_INT_DIGITS:
        mark = node.start_mark
        raise RecipeError(f"{path}:{mark.line + 1}:{mark.column + 1}: a number of "
                          f"{len(node.value):,} digits is longer than a recipe takes "
                          f"({MAX_INT_DIGITS:,})", hint="write a shorter number")
    try:
        return loader.construct_object(node, deep=True)
    except (ValueError, OverflowError) as exc:
        mark = node.start_mark
        raise RecipeError(f"{path}:{mark.line + 1}:{mark.column + 1}: cannot read the value "
                          f"{node.value[:40]!r}: {exc}") from None


def _build(loader, node, keys, positions, path, key_positions):
    """The data of ``node`` (as PyYAML's safe constructor makes it), recording the position
    of every value and key; duplicate keys and unhashable keys refused."""
    import yaml

    mark = node.start_mark
    if len(keys) > MAX_DEPTH:
        raise RecipeError(f"{path}:{mark.line + 1}:{mark.column + 1}: the recipe is nested "
                          f"more than {MAX_DEPTH} levels deep", hint="flatten the recipe")
    positions[keys] = (mark.line + 1, mark.column + 1)
    if isinstance(node, yaml.ScalarNode):
        return _scalar(loader, node, path)
    if isinstance(node, yaml.SequenceNode):
        return [_build(loader, child, keys + (i,), positions, path, key_positions)
                for i, child in enumerate(node.value)]
    if isinstance(node, yaml.MappingNode):
        out: dict = {}
        seen: dict = {}
        for key_node, value_node in node.value:
            kmark = key_node.start_mark
            if isinstance(key_node, yaml.ScalarNode):
                key = _scalar(loader, key_node, path)
            else:
                raise RecipeError(f"{path}:{kmark.line + 1}:{kmark.column + 1}: a mapping key "
                                  "must be a plain value, not a list or mapping")
            if key in seen:
                raise RecipeError(f"{path}:{kmark.line + 1}:{kmark.column + 1}: duplicate key "
                                  f"'{key}' (first at line {seen[key]})",
                                  hint="each key may appear once in a mapping")
            seen[key] = kmark.line + 1
            key_positions[keys + (key,)] = (kmark.line + 1, kmark.column + 1)
            out[key] = _build(loader, value_node, keys + (key,), positions, path, key_positions)
        return out
    return loader.construct_object(node, deep=True)


def _check_bounds(root, path) -> None:
    """Refuse deep nesting, recursive aliases and alias bombs (see the module docstring)."""
    import yaml

    expanded: dict[int, int] = {}     # id(node) -> nodes it stands for, aliases expanded
    distinct: set[int] = set()
    stack = [(root, 1, False)]
    open_nodes: set[int] = set()
    while stack:
        node, depth, done = stack.pop()
        key = id(node)
        children = []
        if isinstance(node, yaml.MappingNode):
            children = [n for pair in node.value for n in pair]
        elif isinstance(node, yaml.SequenceNode):
            children = list(node.value)
        if done:
            open_nodes.discard(key)
            expanded[key] = 1 + sum(expanded[id(c)] for c in children)
            if expanded[key] - len(distinct) > MAX_ALIAS_EXPANSION:
                raise RecipeError(f"{path}: the recipe's aliases expand it too far "
                                  f"(beyond {MAX_ALIAS_EXPANSION:,} more values)",
                                  hint="use fewer YAML aliases (&name / *name)")
            continue
        if key in open_nodes:
            mark = node.start_mark
            raise RecipeError(f"{path}:{mark.line + 1}:{mark.column + 1}: a YAML alias refers "
                              "to itself", hint="recursive aliases cannot describe a recipe")
        if key in expanded:
            continue
        if depth > MAX_DEPTH:
            mark = node.start_mark
            raise RecipeError(f"{path}:{mark.line + 1}:{mark.column + 1}: the recipe is "
                              f"nested more than {MAX_DEPTH} levels deep",
                              hint="flatten the recipe")
        distinct.add(key)
        open_nodes.add(key)
        stack.append((node, depth, True))
        stack.extend((c, depth + 1, False) for c in children)


def _walk(node, data, keys, positions, path, key_positions) -> None:
    import yaml

    if len(keys) > MAX_DEPTH:
        raise RecipeError(f"{path}:{node.start_mark.line + 1}:{node.start_mark.column + 1}: "
                          f"the recipe is nested more than {MAX_DEPTH} levels deep",
                          hint="flatten the recipe")
    positions[keys] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.MappingNode) and isinstance(data, dict):
        seen = {}
        for key_node, value_node in node.value:
            key = key_node.value
            if key in seen:
                raise RecipeError(f"{path}:{key_node.start_mark.line + 1}:"
                                  f"{key_node.start_mark.column + 1}: duplicate key '{key}' "
                                  f"(first at line {seen[key]})",
                                  hint="each key may appear once in a mapping")
            seen[key] = key_node.start_mark.line + 1
            key_positions[keys + (key,)] = (key_node.start_mark.line + 1,
                                            key_node.start_mark.column + 1)
            if key in data:
                _walk(value_node, data[key], keys + (key,), positions, path, key_positions)
    elif isinstance(node, yaml.SequenceNode) and isinstance(data, list):
        for i, (child, value) in enumerate(zip(node.value, data, strict=False)):
            _walk(child, value, keys + (i,), positions, path, key_positions)


def load_file(path: str | Path) -> Document:
    path = Path(path)
    if not path.exists():
        raise RecipeError(f"no such recipe: {path}", hint="check the path")
    if not path.is_file():
        raise RecipeError(f"{path} is not a file", hint="give the recipe's YAML file")
    if path.stat().st_size > MAX_RECIPE_BYTES:
        raise RecipeError(f"{path} is {path.stat().st_size:,} bytes: larger than a recipe may be "
                          f"({MAX_RECIPE_BYTES:,})", hint="is it a recipe? Split it if so")
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecipeError(f"cannot read recipe {path}: {exc}") from None
    return load_text(text, path)
