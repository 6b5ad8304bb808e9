"""One name for one thing in the internals (ops, io, values, bench).

``convention`` named three things (the green sign, the lat-long longitude, the IBL
roughness-per-mip mapping): they are ``green``, ``longitude`` and ``roughness_map``.
``equirect`` and ``latlong`` named one projection: it is ``latlong``. Only identifiers
are checked (strings, such as the ``equirect`` command's name, are not).
"""

import ast
from pathlib import Path

import bakery

ROOT = Path(bakery.__file__).parent
CHECKED = [ROOT / "ops", ROOT / "io", ROOT / "bench", ROOT / "values.py"]
WORDS = ("convention", "equirect")


def _identifiers(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            yield node.lineno, node.name
        elif isinstance(node, ast.arg):
            yield node.lineno, node.arg
        elif isinstance(node, ast.Name):
            yield node.lineno, node.id
        elif isinstance(node, ast.Attribute):
            yield node.lineno, node.attr
        elif isinstance(node, ast.keyword) and node.arg:
            yield node.value.lineno, node.arg
        elif isinstance(node, ast.alias):
            yield getattr(node, "lineno", 0), node.asname or node.name


def test_no_identifier_says_convention_or_equirect():
    files = [p for entry in CHECKED
             for p in (sorted(entry.rglob("*.py")) if entry.is_dir() else [entry])]
    assert files
    found = []
    for path in files:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for line, name in _identifiers(tree):
            if any(word in name.lower() for word in WORDS):
                found.append(f"{path.relative_to(ROOT.parent)}:{line}: {name}")
    assert not found, "\n".join(sorted(set(found)))
