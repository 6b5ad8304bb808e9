"""Fixtures: run the CLI in-process and capture its exit code and output.

Shared helpers and analytic cases live in ``support.py``."""

from __future__ import annotations

import contextlib
import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass

import pytest
from support import uv_sphere

import bakery
from bakery.cli import main
from bakery.io.meshes import save_mesh

# The suite runs every command in its own process unless it asks for the resident worker:
# a test's subprocess never starts or reaches the user's worker. BAKERY_TEST_WORKER=on runs
# the ``bakery`` commands of the suite's subprocesses (the README and docs examples, the demo)
# through a worker of the test session's own.
_TEST_WORKER = os.environ.get("BAKERY_TEST_WORKER", "").strip().lower() in ("1", "on", "yes")

# The suite's subprocesses (``python -m bakery``, a worker, -j and Dask workers) import the
# bakery this process imports, whatever their working folder: with the package installed
# beside a checkout (pip install .), a subprocess started elsewhere would import the
# installed copy, and a worker of another install than the tests ask about.
_PACKAGE_PARENT = os.path.dirname(os.path.dirname(os.path.abspath(bakery.__file__)))
if _PACKAGE_PARENT not in os.environ.get("PYTHONPATH", "").split(os.pathsep):
    os.environ["PYTHONPATH"] = os.pathsep.join(
        [_PACKAGE_PARENT, *filter(None, [os.environ.get("PYTHONPATH")])])
if _TEST_WORKER:
    os.environ["BAKERY_WORKER"] = "on"
    os.environ["BAKERY_WORKER_DIR"] = tempfile.mkdtemp(prefix="bw-")
else:
    os.environ["BAKERY_WORKER"] = "off"


def pytest_sessionfinish(session):
    if _TEST_WORKER:   # the pass proves nothing if the worker served no command
        served = worker_status(os.environ).get("served", 0)
        subprocess.run([sys.executable, "-m", "bakery", "worker", "stop"], check=False,
                       capture_output=True)
        print(f"\nthe suite's resident worker served {served} commands")
        if not served and session.exitstatus == 0:
            session.exitstatus = 1


def bakery_command(*args, env=None, **kw) -> subprocess.CompletedProcess:
    """``bakery ARGS`` as its own process (``python -m bakery``), with ``env``."""
    return subprocess.run([sys.executable, "-m", "bakery", *map(str, args)],
                          capture_output=True, text=True, env=env, check=False, **kw)


def worker_status(env) -> dict:
    """``bakery worker status --json`` of the worker ``env`` reaches (asked from this
    process: a poll costs no interpreter start)."""
    from bakery.worker import control

    saved = os.environ.get("BAKERY_WORKER_DIR")
    os.environ["BAKERY_WORKER_DIR"] = env["BAKERY_WORKER_DIR"]
    try:
        return control.status()
    finally:
        if saved is None:
            os.environ.pop("BAKERY_WORKER_DIR", None)
        else:
            os.environ["BAKERY_WORKER_DIR"] = saved


@contextlib.contextmanager
def _worker():
    folder = tempfile.mkdtemp(prefix="bw-")   # short: a socket's path holds 107 bytes
    env = dict(os.environ, BAKERY_WORKER="on", BAKERY_WORKER_DIR=folder)
    started = bakery_command("worker", "start", "--json", env=env, timeout=300)
    assert started.returncode == 0, started.stderr
    try:
        yield env
    finally:
        bakery_command("worker", "stop", env=env, timeout=60)
        shutil.rmtree(folder, ignore_errors=True)


@pytest.fixture
def worker_env():
    """The environment of commands served by a resident worker of this test's own (started
    before the test, stopped after it): a folder of its own, so no other worker is reached."""
    with _worker() as env:
        yield env


@pytest.fixture(scope="module")
def shared_worker_env():
    """As ``worker_env``, one worker for the tests of a module (that leave it running)."""
    with _worker() as env:
        yield env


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
