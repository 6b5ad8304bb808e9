"""Every op under every executor: the contained child (xatlas) starts in any process, and the
demo and example recipes give the same bytes in -j 2 worker processes and on Dask."""

from __future__ import annotations

import multiprocessing
import shutil
from pathlib import Path

import pytest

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


def test_a_contained_step_reports_its_exception_and_exit(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)   # the child finds bakery and the target from anywhere
    with pytest.raises(BakeError, match="python failed while adding: TypeError"):
        run_contained(sum, ("not numbers",), 60.0, "adding", tool="python")
    with pytest.raises(BakeError, match=r"python crashed while exiting \(exit code 3\)"):
        run_contained(__import__("os")._exit, (3,), 60.0, "exiting", tool="python")


def _copy_recipes(folder: Path) -> Path:
    shutil.copytree(ROOT / "recipes", folder, ignore=shutil.ignore_patterns(
        "out", "*.bakery-state.json*", "goldens"))
    return folder


def _baked(folder: Path) -> dict:
    """Every file the recipes wrote (relative path -> bytes)."""
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for out in (folder / "out", folder / "examples" / "out")
            for p in sorted(out.rglob("*")) if p.is_file()}


def test_every_op_gives_the_same_bytes_in_local_workers_and_on_dask(tmp_path):
    distributed = pytest.importorskip("distributed")
    ops = {p.op.name for r in RECIPES for p in load_recipe(ROOT / "recipes" / r).products.values()}
    assert ops == set(OPS), f"no shipped recipe runs {sorted(set(OPS) - ops)}"
    local, dask = _copy_recipes(tmp_path / "local"), _copy_recipes(tmp_path / "dask")

    def bake(folder: Path, **how) -> None:
        for name in RECIPES:
            result = run(load_recipe(folder / name), keep_going=True, **how)
            failed = [(o.name, o.error) for o in result.outcomes if o.status is not Status.RAN]
            assert not failed, (name, how, failed)

    bake(local, jobs=2)
    # one cluster of 2 worker processes for every recipe (as --executor dask -j 2 starts,
    # joined by address: the same shipping of inputs and outputs)
    from dask import config as dask_config

    with dask_config.set({"temporary-directory": str(tmp_path / "workers")}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=None,
                                     local_directory=tmp_path / "workers") as cluster:
        bake(dask, executor="dask", scheduler=cluster.scheduler_address)
    want = _baked(local)
    assert len(want) > 30
    got = _baked(dask)
    assert sorted(got) == sorted(want)
    differ = [name for name in want if got[name] != want[name]]
    assert not differ, differ
