"""Fixtures: run the CLI in-process and capture its exit code and output.

Shared helpers and analytic cases live in ``support.py``."""

from __future__ import annotations

from dataclasses import dataclass

import pytest
from support import uv_sphere

from bakery.cli import main
from bakery.io.meshes import save_mesh


@dataclass
class CliResult:
    code: int
    out: str
    err: str


@pytest.fixture
def run_cli(capsys):
    """``run_cli("normal", "h.png", "-o", "n.png")`` -> CliResult(code, out, err)."""

    def run(*args) -> CliResult:
        capsys.readouterr()
        try:
            main([str(a) for a in args])
            code = 0
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
        captured = capsys.readouterr()
        return CliResult(code, captured.out, captured.err)

    return run


@pytest.fixture
def sphere_obj(tmp_path):
    """A 48 x 24 UV sphere written as OBJ (UV seam included)."""
    path = tmp_path / "sphere.obj"
    save_mesh(path, uv_sphere(48, 24))
    return path
