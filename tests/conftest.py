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


def invoke(capture, *args) -> CliResult:
    """Run the CLI in-process with ``args``; ``capture`` is pytest's capsys or capfd."""
    capture.readouterr()
    try:
        main([str(a) for a in args])
        code = 0
    except SystemExit as exc:
        code = exc.code if isinstance(exc.code, int) else 1
    captured = capture.readouterr()
    return CliResult(code, captured.out, captured.err)


@pytest.fixture
def run_cli(capsys):
    """``run_cli("normal", "h.png", "-o", "n.png")`` -> CliResult(code, out, err)."""
    return lambda *args: invoke(capsys, *args)


@pytest.fixture
def run_cli_fd(capfd):
    """As ``run_cli``, capturing what native libraries print on the file descriptors too."""
    return lambda *args: invoke(capfd, *args)


@pytest.fixture
def sphere_obj(tmp_path):
    """A 48 x 24 UV sphere written as OBJ (UV seam included)."""
    path = tmp_path / "sphere.obj"
    save_mesh(path, uv_sphere(48, 24))
    return path
