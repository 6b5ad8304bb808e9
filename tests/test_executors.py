"""Every op under every executor: the contained child (xatlas) starts in any process, and the
demo and example recipes give the same bytes in process, in -j 2 worker processes, on Dask,
restored from a shared cache and run by the resident worker."""

from __future__ import annotations

import multiprocessing
import shutil
from pathlib import Path

import pytest
from conftest import bakery_command, worker_status

from bakery.contain import run_contained
from bakery.errors import BakeError
from bakery.recipe import load_recipe
from bakery.recipe.run import Status, run
from bakery.registry import OPS

ROOT = Path(__file__).resolve().parents[1]
RECIPES = ["demo.yaml"] + sorted(f"examples/{p.name}"
                                 for p in (ROOT / "recipes" / "examples").glob("*.yaml"))


def _contained_sum(values) -> int:
    return run_contained(sum, (values,), 60.0, "adding", tool="python")


def _in_a_daemon(queue) -> None:
    try:
        queue.put(("ok", _contained_sum([1, 2, 3])))
    except BaseException as exc:  # noqa: BLE001 -- reported to the test
        queue.put(("error", f"{type(exc).__name__}: {exc}"))


def test_a_contained_step_runs_inside_a_daemonic_worker_process():
    # Dask's and multiprocessing's pool workers are daemonic: they may not have
    # multiprocessing children, and the contained child must start there all the same
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=_in_a_daemon, args=(queue,), daemon=True)
    proc.start()
    try:
        assert queue.get(timeout=120) == ("ok", 6)
    finally:
        proc.join(30)


@pytest.mark.parametrize("threads", ["one thread: forked", "other threads: spawned"])
def test_a_contained_step_reports_its_value_exception_and_exit(tmp_path, monkeypatch, threads):
    import threading

    monkeypatch.chdir(tmp_path)   # the child finds bakery and the target from anywhere
    stop = threading.Event()
    other = threading.Thread(target=stop.wait, daemon=True)
    if threads.startswith("other"):
        other.start()   # a fork could inherit a lock this thread holds: a fresh interpreter
    else:               # whatever threads earlier tests left behind
        monkeypatch.setattr(threading, "active_count", lambda: 1)
    try:
        assert _contained_sum([1, 2, 3]) == 6
        with pytest.raises(BakeError, match="python failed while adding: TypeError"):
            run_contained(sum, ("not numbers",), 60.0, "adding", tool="python")
        with pytest.raises(BakeError, match=r"python crashed while exiting \(exit code 3\)"):
            run_contained(__import__("os")._exit, (3,), 60.0, "exiting", tool="python")
        with pytest.raises(BakeError, match=r"python did not finish sleeping in 0.5 s"):
            run_contained(__import__("time").sleep, (30,), 0.5, "sleeping", tool="python")
    finally:
        stop.set()


def _copy_recipes(folder: Path) -> Path:
    shutil.copytree(ROOT / "recipes", folder, ignore=shutil.ignore_patterns(
        "out", "*.bakery-state.json*", "goldens"))
    return folder


def _baked(folder: Path) -> dict:
    """Every file the recipes wrote (relative path -> bytes)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for out in (folder / "out", folder / "examples" / "out")
            for p in sorted(out.rglob("*")) if p.is_file()}


def test_every_op_gives_the_same_bytes_under_every_executor(tmp_path, shared_worker_env):
    distributed = pytest.importorskip("distributed")
    ops = {p.op.name for r in RECIPES for p in load_recipe(ROOT / "recipes" / r).products.values()}
    assert ops == set(OPS), f"no shipped recipe runs {sorted(set(OPS) - ops)}"
    ways = {name: _copy_recipes(tmp_path / name)
            for name in ("in_process", "workers", "dask", "cache", "resident")}
    cache = tmp_path / "shared-cache"

    def bake(folder: Path, status=Status.RAN, **how) -> None:
        for name in RECIPES:
            result = run(load_recipe(folder / name), keep_going=True, **how)
            wrong = [(o.name, o.status, o.error) for o in result.outcomes
                     if o.status is not status]
            assert not wrong, (name, how, wrong)

    bake(ways["in_process"], jobs=1, cache=cache)          # fills the cache
    bake(ways["cache"], Status.CACHED, jobs=1, cache=cache)  # a fresh copy: all restored
    bake(ways["workers"], jobs=2)
    # one cluster of 2 worker processes for every recipe (as --executor dask -j 2 starts,
    # joined by address: the same shipping of inputs and outputs)
    from dask import config as dask_config

    with dask_config.set({"temporary-directory": str(tmp_path / "workers")}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=None,
                                     local_directory=tmp_path / "workers") as cluster:
        bake(ways["dask"], executor="dask", scheduler=cluster.scheduler_address)
    for name in RECIPES:   # as a user runs them: ``bakery bake``, served by the worker
        res = bakery_command("bake", name, "-q", env=shared_worker_env,
                             cwd=ways["resident"], timeout=900)
        assert res.returncode == 0, (name, res.stderr)
    assert worker_status(shared_worker_env)["served"] >= len(RECIPES)
    want = _baked(ways["in_process"])
    assert len(want) > 30
    for way in ("workers", "dask", "cache", "resident"):
        got = _baked(ways[way])
        assert sorted(got) == sorted(want), way
        differ = [name for name in want if got[name] != want[name]]
        assert not differ, (way, differ)
