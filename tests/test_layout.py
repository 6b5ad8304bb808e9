"""The package's import rules, read from the source with ``ast`` (nothing is imported).

1. No private name crosses a module boundary: no ``from X import _name`` and no import of
   a private module (``import a._b``, ``from a import _b``, ``from a._b import c``) in
   ``bakery/``. What a module shares is public; what it keeps to itself stays inside it.
   Allowed (:data:`PRIVATE_ALLOWED`): ``__future__``; ``bakery._startup``, imported first
   by the three entry points (it must run before anything else) and by the worker, whose
   child answers a signal while it starts as a process does; the stdlib's ``_signal``
   (``bakery._startup`` needs it before ``signal`` can be imported); ``_signal`` and
   ``_socket`` in the worker's client side (a served command imports only C modules the
   interpreter holds: ``signal`` and ``socket`` cost more than the rest of the hand-over);
   and the numba kernel
   modules, each imported only by the one module that owns it and wraps it in a public API
   (``_kernels`` by ``ops/raster.py``, ``_mikktspace`` by ``ops/tangents.py``,
   ``_ibl_kernels`` by ``ops/ibl.py``, ``_ray_kernels`` by ``ops/transfer.py`` and the
   ray scene it casts into, ``ops/raycast.py`` (the interpolation at the hits),
   ``cube/_latlong_kernels`` by ``ops/cube/from_latlong.py``, ``cube/_lookup_kernels``
   by ``ops/cube/sampler.py``).
2. No terse alias: ``import x as y`` / ``from x import y as z`` with an alias of one to
   three characters says nothing at the place of use (``nm.quantise``: which module?).
   Accepted (:data:`ALIASES_ACCEPTED`): the aliases the libraries' own documentation
   uses, ``np`` (numpy), ``mp`` (multiprocessing) and ``plt`` (matplotlib.pyplot).
3. No kernel asks numba for its threading layer (``parallel=True``, ``prange``): kernels
   are ``nogil`` and run on threads (:mod:`bakery.ops.parallel`), since the resident worker
   forks a child per command and numba's OpenMP layer aborts a forked child once started.

:data:`PENDING` lists the uses other branches of issue 24 remove; the test fails when an
entry is no longer found (delete the entry then), so the list only shrinks.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "bakery"

#: (importing file, private module or name imported) allowed, see the module docstring.
PRIVATE_ALLOWED = {
    ("bakery/cli.py", "bakery._startup"),
    ("bakery/__main__.py", "bakery._startup"),
    ("bakery/worker/client.py", "bakery._startup"),
    ("bakery/worker/server.py", "bakery._startup"),
    ("bakery/_startup.py", "_signal"),
    ("bakery/worker/client.py", "_signal"),
    ("bakery/worker/client.py", "_socket"),
    ("bakery/worker/control.py", "_socket"),
    ("bakery/worker/protocol.py", "_socket"),
    ("bakery/ops/raster.py", "bakery.ops._kernels"),
    ("bakery/ops/tangents.py", "bakery.ops._mikktspace"),
    ("bakery/ops/ibl.py", "bakery.ops._ibl_kernels"),
    ("bakery/ops/transfer.py", "bakery.ops._ray_kernels"),
    ("bakery/ops/raycast.py", "bakery.ops._ray_kernels"),
    ("bakery/ops/cube/from_latlong.py", "bakery.ops.cube._latlong_kernels"),
    ("bakery/ops/cube/sampler.py", "bakery.ops.cube._lookup_kernels"),
}
#: Short aliases accepted everywhere.
ALIASES_ACCEPTED = {"np", "mp", "plt"}
#: Violations other branches of issue 24 remove, as (file, what the test reports).
PENDING: set[tuple[str, str]] = set()


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def _module_of(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _absolute(node: ast.ImportFrom, path: Path) -> str:
    if not node.level:
        return node.module or ""
    package = _module_of(path).split(".")
    if path.name != "__init__.py":
        package.pop()
    base = package[:len(package) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def violations(path: Path) -> list[tuple[str, str, int]]:
    """(file, what, line) of every use against the two rules in one source file."""
    rel = path.relative_to(ROOT.parent).as_posix()
    found = []

    def private(name: str, line: int) -> None:
        last = name.rsplit(".", 1)[-1]
        allowed = any(f == rel and (name == m or (name.startswith(m + ".") and not _private(last)))
                      for f, m in PRIVATE_ALLOWED)    # a public name of an allowed module too
        if not allowed and any(_private(p) for p in name.split(".")):
            found.append((rel, f"private {name}", line))

    def alias(name: str | None, line: int) -> None:
        if name and len(name) <= 3 and name not in ALIASES_ACCEPTED:
            found.append((rel, f"alias {name}", line))

    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            for a in node.names:
                private(a.name, node.lineno)
                alias(a.asname, node.lineno)
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(node, path)
            if module == "__future__":
                continue
            for a in node.names:
                private(f"{module}.{a.name}" if module else a.name, node.lineno)
                alias(a.asname, node.lineno)
    return found


def _all_violations() -> list[tuple[str, str, int]]:
    return [v for path in sorted(ROOT.rglob("*.py")) for v in violations(path)]


def test_no_private_name_or_terse_alias_is_imported():
    bad = [f"{f}:{line}: {what}" for f, what, line in _all_violations()
           if (f, what) not in PENDING]
    assert not bad, ("imports against the rules of tests/test_layout.py (make the name "
                     "public where it belongs; spell the module out):\n" + "\n".join(bad))


def test_the_pending_list_only_names_what_is_still_there():
    seen = {(f, what) for f, what, _ in _all_violations()}
    gone = sorted(PENDING - seen)
    assert not gone, f"fixed: delete these from PENDING in tests/test_layout.py: {gone}"


def test_the_rules_catch_what_they_say(tmp_path, monkeypatch):
    package = tmp_path / "bakery" / "sub"
    package.mkdir(parents=True)
    (tmp_path / "bakery" / "__init__.py").write_text("")
    (package / "__init__.py").write_text("")
    source = package / "mod.py"
    source.write_text("from __future__ import annotations\n"
                      "import numpy as np\n"
                      "from bakery.ops import normals as nm\n"
                      "from bakery.ops.normals import _assemble\n"
                      "from . import _hidden\n"
                      "import bakery.ops._kernels\n"
                      "from bakery.ops._kernels import raster_kernel\n"
                      "from bakery.bakes.figures import hdr_error as hdr\n")
    monkeypatch.setattr(f"{__name__}.ROOT", tmp_path / "bakery")
    found = sorted(what for _, what, _ in violations(source))
    assert found == ["alias hdr", "alias nm", "private bakery.ops._kernels",
                     "private bakery.ops._kernels.raster_kernel",
                     "private bakery.ops.normals._assemble", "private bakery.sub._hidden"]


def parallel_kernels(path: Path) -> list[str]:
    """``name:line`` of each numba decorator in ``path`` that asks for ``parallel=True``,
    and of each use of ``prange`` (rule 3 of docs/development.md, "Writing a kernel")."""
    tree = ast.parse(path.read_text(), str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "parallel" and \
                isinstance(node.value, ast.Constant) and node.value.value is True:
            found.append(f"parallel=True:{node.value.lineno}")
        elif isinstance(node, ast.Name) and node.id == "prange" or \
                isinstance(node, ast.alias) and node.name == "prange":
            found.append(f"prange:{getattr(node, 'lineno', 0)}")
    return found


def test_no_kernel_asks_numba_for_its_threading_layer():
    # the resident worker forks a child per command; numba's OpenMP layer aborts a forked
    # child once started: kernels are nogil and run on threads (bakery.ops.parallel)
    bad = [f"{p.relative_to(ROOT.parent)}: {what}" for p in sorted(ROOT.rglob("*.py"))
           for what in parallel_kernels(p)]
    assert not bad, "\n".join(bad)


def test_the_kernel_rule_catches_what_it_says(tmp_path):
    source = tmp_path / "k.py"
    source.write_text("from numba import njit, prange\n"
                      "@njit(cache=True, parallel=True)\n"
                      "def f(a):\n"
                      "    for i in prange(3):\n"
                      "        pass\n"
                      "@njit(cache=True, nogil=True, parallel=False)\n"
                      "def g(a):\n"
                      "    pass\n")
    assert sorted(parallel_kernels(source)) == ["parallel=True:2", "prange:1", "prange:4"]
