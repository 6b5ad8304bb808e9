"""The Dask executor on a real local cluster (2 worker processes): same bytes as local runs
and as the cache in a fresh clone, an existing cluster joined by address, a worker killed
mid-product."""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
from pathlib import Path

import pytest
from support import slow_batch
from test_cache import outputs, project

from bakery.errors import Interrupted
from bakery.recipe import load_recipe
from bakery.recipe.run import Status, run

distributed = pytest.importorskip("distributed")


def test_local_dask_and_cache_in_a_fresh_clone_give_the_same_bytes(tmp_path, run_cli):
    local = project(tmp_path / "local")
    res = run_cli("bake", local, "-j", "2")
    assert res.code == 0, res.err
    dask = project(tmp_path / "dask")
    res = run_cli("bake", dask, "--executor", "dask", "-j", "2", "--cache", tmp_path / "cache")
    assert res.code == 0, res.err
    # progress and summary as for local runs: one line per product, its figures
    assert res.err.count("       ran  ") == 6 and "mean_radiance_rel_error=" in res.err
    clone = project(tmp_path / "elsewhere" / "clone")
    res = run_cli("bake", clone, "--cache", tmp_path / "cache")
    assert res.code == 0 and res.err.count("from cache") == 6, res.err
    want = outputs(tmp_path / "local")
    assert len(want) == 11   # 4 normal maps, 6 cube faces, the lat-long image
    assert outputs(tmp_path / "dask") == want
    assert outputs(tmp_path / "elsewhere" / "clone") == want
    again = run_cli("bake", dask, "--executor", "dask", "-j", "2")
    assert again.code == 0 and again.err.count("up to date") == 6


def test_an_existing_cluster_by_address_with_and_without_a_shared_file_system(tmp_path):
    import dask

    with dask.config.set({"temporary-directory": str(tmp_path / "dask")}), \
            distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                     dashboard_address=None,
                                     local_directory=tmp_path / "dask") as cluster:
        shipped = project(tmp_path / "shipped")
        result = run(load_recipe(shipped), executor="dask", scheduler=cluster.scheduler_address)
        assert {o.status for o in result.outcomes} == {Status.RAN}
        shared = project(tmp_path / "shared")
        result = run(load_recipe(shared), executor="dask", scheduler=cluster.scheduler_address,
                     shared_fs=True)
        assert {o.status for o in result.outcomes} == {Status.RAN}
    assert outputs(tmp_path / "shipped") == outputs(tmp_path / "shared")
    # the report names the client's files, not the worker's scratch folder
    cube = next(o for o in result.outcomes if o.name == "cube")
    assert all(p.startswith(str(tmp_path / "shared")) for p in cube.report.outputs)


def test_failures_keep_going_and_unreachable_schedulers(tmp_path, run_cli, monkeypatch):
    path = project(tmp_path / "p")
    (tmp_path / "p" / "h" / "t3.png").write_bytes(b"\x89PNG\r\n\x1a\n broken")
    res = run_cli("bake", path, "--executor", "dask", "-j", "2", "--keep-going")
    assert res.code == 4, res.err
    assert "failed  tiles[t3]" in res.err and res.err.count("       ran  ") == 5
    monkeypatch.setenv("BAKERY_DASK_CONNECT_TIMEOUT", "1s")
    res = run_cli("bake", path, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9")
    assert res.code == 2 and "cannot reach tcp://127.0.0.1:9" in res.err
    res = run_cli("bake", path, "--shared-fs")
    assert res.code == 2 and "go with --executor dask" in res.err


@pytest.fixture
def own_tmpdir(tmp_path, monkeypatch):
    """A temporary folder of the test's own (for this process and the workers it starts),
    to see what runs leave in it."""
    import tempfile

    folder = tmp_path / "tmpdir"
    folder.mkdir()
    monkeypatch.setenv("TMPDIR", str(folder))
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def _kill_workers_once(every: bool, delay: float):
    """An ``on_start`` that SIGKILLs one (or every) worker process ``delay`` s after the
    first product starts; the list of the pids killed."""
    killed: list = []

    def kill() -> None:
        workers = [p for p in multiprocessing.active_children() if p.is_alive()]
        for w in workers if every else workers[:1]:
            os.kill(w.pid, signal.SIGKILL)
            killed.append(w.pid)

    def on_start(name: str) -> None:
        if not killed and name.endswith("[k0]"):
            threading.Timer(delay, kill).start()

    return on_start, killed


def test_a_worker_killed_mid_product_is_retried_and_nothing_partial_is_written(tmp_path,
                                                                               own_tmpdir):
    recipe = slow_batch(tmp_path, 4, "k", "kill.yaml")
    on_start, killed = _kill_workers_once(True, 2.0)
    result = run(load_recipe(recipe), executor="dask", jobs=2, on_start=on_start)
    assert killed, "no worker process was found to kill"
    assert {o.status for o in result.outcomes} == {Status.RAN}, \
        [(o.name, o.status, o.error) for o in result.outcomes]
    out = sorted(p.name for p in (tmp_path / "out").iterdir())
    assert out == [f"k{i}_n.png" for i in range(4)]   # no temporary file left
    # the killed workers' scratch folders went with the cluster
    assert list(own_tmpdir.iterdir()) == []


def test_a_product_whose_workers_keep_dying_is_an_executor_error_naming_it(tmp_path,
                                                                          own_tmpdir):
    import dask

    recipe = slow_batch(tmp_path, 2, "k", "kill.yaml")
    on_start, killed = _kill_workers_once(True, 2.0)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        result = run(load_recipe(recipe), executor="dask", jobs=2, on_start=on_start,
                     keep_going=True)
    assert killed
    lost = next(o for o in result.outcomes if o.name == "n[k0]")
    assert lost.status is Status.FAILED and lost.exit_code == 1
    assert lost.error.startswith("executor error: product 'n[k0]': its worker died"), lost.error
    assert list(own_tmpdir.iterdir()) == []


def test_an_interrupted_dask_run_leaves_no_scratch_folder(tmp_path, own_tmpdir):
    import _thread

    recipe = slow_batch(tmp_path, 4, "k", "stop.yaml")

    def on_start(name: str) -> None:
        if name.endswith("[k0]"):   # as a Ctrl-C does, while products bake
            threading.Timer(2.0, _thread.interrupt_main).start()

    with pytest.raises((KeyboardInterrupt, Interrupted)):   # bakery's handler, once installed
        run(load_recipe(recipe), executor="dask", jobs=2, on_start=on_start)
    assert list(own_tmpdir.iterdir()) == []
    out = tmp_path / "out"
    assert not [p for p in out.iterdir() if not p.name.endswith("_n.png")] if out.exists() \
        else True


@pytest.mark.parametrize("value", ["soon", "1-5", "0", "-1s"])
def test_a_bad_connect_timeout_is_a_usage_error_naming_the_variable(tmp_path, run_cli,
                                                                    monkeypatch, value):
    path = project(tmp_path / "p")
    monkeypatch.setenv("BAKERY_DASK_CONNECT_TIMEOUT", value)
    res = run_cli("bake", path, "--executor", "dask", "--scheduler", "tcp://127.0.0.1:9")
    assert res.code == 2, res.err
    assert f"BAKERY_DASK_CONNECT_TIMEOUT={value!r} is not a duration" in res.err, res.err


def test_a_scheduler_that_is_not_an_address_is_a_usage_error(tmp_path, run_cli):
    path = project(tmp_path / "p")
    res = run_cli("bake", path, "--executor", "dask", "--scheduler", "not a url")
    assert res.code == 2, res.err
    assert "--scheduler 'not a url' is not a scheduler address" in res.err, res.err


def _gltf_with_external_buffer(folder: Path, lift: float = 0.0) -> Path:
    """A 4x4-quad grid as .gltf whose buffer lives in bin/grid.bin (as exporters write)."""
    import json

    import numpy as np

    n = 5
    u, v = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    pos = np.stack([u.ravel(), v.ravel(), lift * (u * v).ravel()], 1).astype(np.float32)
    tex = np.stack([u.ravel(), 1 - v.ravel()], 1).astype(np.float32)
    quads = [(r * n + c, r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c)
             for r in range(n - 1) for c in range(n - 1)]
    idx = np.array([[a, b, c, a, c, d] for a, b, c, d in quads], np.uint16).ravel()
    blob = pos.tobytes() + tex.tobytes() + idx.tobytes()
    (folder / "bin").mkdir(parents=True, exist_ok=True)
    (folder / "bin" / "grid.bin").write_bytes(blob)
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
           "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                       "indices": 2}]}],
           "buffers": [{"byteLength": len(blob), "uri": "bin/grid.bin"}],
           "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": pos.nbytes},
                           {"buffer": 0, "byteOffset": pos.nbytes, "byteLength": tex.nbytes},
                           {"buffer": 0, "byteOffset": pos.nbytes + tex.nbytes,
                            "byteLength": idx.nbytes}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": n * n,
                          "type": "VEC3", "min": pos.min(0).tolist(),
                          "max": pos.max(0).tolist()},
                         {"bufferView": 1, "componentType": 5126, "count": n * n,
                          "type": "VEC2"},
                         {"bufferView": 2, "componentType": 5123, "count": idx.size,
                          "type": "SCALAR"}]}
    path = folder / "grid.gltf"
    path.write_text(json.dumps(doc))
    return path


def test_a_gltf_with_external_buffers_is_keyed_listed_and_shipped_whole(tmp_path, run_cli):
    _gltf_with_external_buffer(tmp_path)
    recipe = tmp_path / "r.yaml"
    recipe.write_text("version: 1\ninputs: {grid: grid.gltf}\nproducts:\n"
                      "  frames: {op: tangents, mesh: grid, output: out/grid.glb}\n")
    res = run_cli("bake", recipe, "--executor", "dask", "-j", "1", "--depfile",
                  tmp_path / "r.d")
    assert res.code == 0, res.err
    assert str((tmp_path / "bin" / "grid.bin").resolve()) in (tmp_path / "r.d").read_text()
    shipped = (tmp_path / "out" / "grid.glb").read_bytes()
    res = run_cli("bake", recipe, "--force")
    assert res.code == 0 and (tmp_path / "out" / "grid.glb").read_bytes() == shipped
    # the buffer is part of the input: changing it (not the .gltf) reruns the product
    text = (tmp_path / "grid.gltf").read_text()
    _gltf_with_external_buffer(tmp_path, lift=0.5)
    (tmp_path / "grid.gltf").write_text(text)
    res = run_cli("plan", recipe)
    assert "input changed" in res.out, res.out
