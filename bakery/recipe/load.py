"""YAML text to plain Python data, keeping the line and column of every value.

Positions are 1-based ``(line, column)`` keyed by the value's path, a tuple
of mapping keys and sequence indices: ``("products", "albedo", "scale")``.
Duplicate mapping keys are refused (PyYAML would silently keep the last).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from bakery.errors import RecipeError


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


def load_text(text: str, path: str | Path = "<recipe>") -> Document:
    import yaml

    path = Path(path)
    loader = yaml.SafeLoader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            raise RecipeError(f"{path}:1:1: the recipe is empty",
                              hint="start with 'version: 1' and a 'products:' mapping")
        data = loader.construct_document(node)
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
        raise RecipeError(f"{path}: YAML error: {exc}") from None
    finally:
        loader.dispose()
    positions: dict = {}
    key_positions: dict = {}
    _walk(node, data, (), positions, path, key_positions)
    return Document(path, data, positions, key_positions)


def _walk(node, data, keys, positions, path, key_positions) -> None:
    import yaml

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
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise RecipeError(f"cannot read recipe {path}: {exc}") from None
    return load_text(text, path)
