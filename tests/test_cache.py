"""The shared cache: hits in a fresh clone give the same bytes, corrupt entries are never
served, concurrent writers are safe, gc keeps a size limit."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from bakery.io import images
from bakery.io.cache import GC_GRACE_S, DirectoryCache, cache_key, library_versions, parse_size
from bakery.recipe import load_recipe
from bakery.recipe.run import Status, run

ROOT = Path(__file__).resolve().parents[1]

RECIPE = """\
    version: 1
    inputs: {sky: sky.exr}
    products:
      tiles:
        op: normal
        for_each: {glob: "h/*.png"}
        height: "{item}"
        output: "out/{stem}_n.png"
      cube: {op: cubemap, equirect: sky, size: 16, output: out/cube.exr}
      back: {op: equirect, cube: cube, width: 64, output: out/back.exr}
    """


def project(folder: Path) -> Path:
    """A small project: four height maps, a panorama, a recipe with a dependency chain."""
    rng = np.random.default_rng(3)
    (folder / "h").mkdir(parents=True)
    for i in range(4):
        images.write_image(folder / "h" / f"t{i}.png", rng.random((32, 32, 1), dtype=np.float32),
                           depth="uint16")
    shutil.copy(ROOT / "recipes" / "demo" / "sky.exr", folder / "sky.exr")
    path = folder / "r.yaml"
    path.write_text(textwrap.dedent(RECIPE))
    return path


def outputs(folder: Path) -> dict:
    return {p.relative_to(folder).as_posix(): p.read_bytes()
            for p in sorted((folder / "out").rglob("*")) if p.is_file()}


def statuses(result) -> set:
    return {o.status for o in result.outcomes}


def test_a_fresh_clone_elsewhere_is_served_whole_from_the_cache(tmp_path):
    cache = tmp_path / "cache"
    first = project(tmp_path / "a")
    result = run(load_recipe(first), cache=cache)
    assert statuses(result) == {Status.RAN} and len(result.outcomes) == 6
    clone = tmp_path / "elsewhere" / "b"
    project(clone)
    result = run(load_recipe(clone / "r.yaml"), cache=cache)
    assert statuses(result) == {Status.CACHED}
    assert outputs(clone) == outputs(tmp_path / "a")
    # the fetched products are recorded: the next run is a no-op, not another fetch
    again = run(load_recipe(clone / "r.yaml"), cache=cache)
    assert statuses(again) == {Status.UP_TO_DATE}
    # the figures come back with the outputs
    cube = next(o for o in result.outcomes if o.name == "cube")
    assert cube.report.figures["mean_radiance_rel_error"] < 0.01
    assert all(str(clone) in p for p in cube.report.outputs)


def test_a_changed_input_misses_and_is_stored(tmp_path):
    cache = tmp_path / "cache"
    path = project(tmp_path / "a")
    run(load_recipe(path), cache=cache)
    images.write_image(tmp_path / "a" / "h" / "t0.png", np.zeros((32, 32, 1), np.float32),
                       depth="uint16")
    result = run(load_recipe(path), cache=cache)
    ran = {o.name: o.status for o in result.outcomes}
    assert ran == {"tiles[t0]": Status.RAN, "tiles[t1]": Status.UP_TO_DATE,
                   "tiles[t2]": Status.UP_TO_DATE, "tiles[t3]": Status.UP_TO_DATE,
                   "cube": Status.UP_TO_DATE, "back": Status.UP_TO_DATE}
    assert DirectoryCache(cache).info()["entries"] == 7


def test_a_corrupt_blob_is_never_served_and_is_replaced(tmp_path):
    cache = tmp_path / "cache"
    path = project(tmp_path / "a")
    run(load_recipe(path), ["tiles[t1]"], cache=cache)
    good = (tmp_path / "a" / "out" / "t1_n.png").read_bytes()
    blobs = [p for p in (cache / "cas").rglob("*") if p.is_file()]
    assert len(blobs) == 1
    blobs[0].write_bytes(b"\x89PNG not this")          # same name, other bytes
    clone = project(tmp_path / "b")
    result = run(load_recipe(clone), ["tiles[t1]"], cache=cache)
    assert [o.status for o in result.outcomes if o.name == "tiles[t1]"] == [Status.RAN]
    assert (tmp_path / "b" / "out" / "t1_n.png").read_bytes() == good
    assert blobs[0].read_bytes() == good                 # stored again, whole
    third = project(tmp_path / "c")
    result = run(load_recipe(third), ["tiles[t1]"], cache=cache)
    assert [o.status for o in result.outcomes if o.name == "tiles[t1]"] == [Status.CACHED]


@pytest.mark.parametrize("damage", ["truncate", "garbage", "missing_blob", "other_key"])
def test_damaged_manifests_are_misses(tmp_path, damage):
    cache = tmp_path / "cache"
    path = project(tmp_path / "a")
    run(load_recipe(path), ["tiles[t2]"], cache=cache)
    manifest = next((cache / "ac").rglob("*.json"))
    if damage == "truncate":
        manifest.write_bytes(manifest.read_bytes()[:40])
    elif damage == "garbage":
        manifest.write_bytes(b"\xff\x00" * 10)
    elif damage == "missing_blob":
        for p in (cache / "cas").rglob("*"):
            if p.is_file():
                p.unlink()
    else:
        data = json.loads(manifest.read_text())
        data["key"] = "0" * 64
        manifest.write_text(json.dumps(data))
    clone = project(tmp_path / "b")
    result = run(load_recipe(clone), ["tiles[t2]"], cache=cache)
    assert [o.status for o in result.outcomes if o.name == "tiles[t2]"] == [Status.RAN]
    assert outputs(tmp_path / "b") == outputs(tmp_path / "a")


def test_entries_name_no_path_outside_the_recipe(tmp_path):
    cache = tmp_path / "cache"
    path = project(tmp_path / "a")
    run(load_recipe(path), ["tiles[t0]"], cache=cache)
    manifest = next((cache / "ac").rglob("*.json"))
    data = json.loads(manifest.read_text())
    data["files"][0]["path"] = "../../evil.png"
    manifest.write_text(json.dumps(data))
    clone = project(tmp_path / "b")
    run(load_recipe(clone), ["tiles[t0]"], cache=cache)
    assert not (tmp_path / "evil.png").exists()


def test_keys_hold_the_library_versions(tmp_path):
    versions = library_versions()
    assert versions["OpenImageIO"] != "absent" and versions["numpy"] == np.__version__
    k = cache_key("abc")
    library_versions.cache_clear()
    try:
        import importlib.metadata as md

        real = md.version
        md.version = lambda name: "0.0.0-other" if name == "etcpak" else real(name)
        try:
            assert cache_key("abc") != k
        finally:
            md.version = real
    finally:
        library_versions.cache_clear()
    assert cache_key("abc") == k


_WRITER = """
import sys
from pathlib import Path
from bakery.io.cache import DirectoryCache
cache, src, root = DirectoryCache(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])
for i in range(40):
    cache.store("ab" + "%062d" % (i % 5), [src], root, {"command": "w%d" % i})
"""


def test_concurrent_writers_leave_only_whole_entries(tmp_path):
    cache = tmp_path / "cache"
    (tmp_path / "out").mkdir()
    src = tmp_path / "out" / "data.bin"
    src.write_bytes(os.urandom(1 << 20))
    procs = [subprocess.Popen([sys.executable, "-c", _WRITER, str(cache), str(src),
                               str(tmp_path)]) for _ in range(3)]
    assert all(p.wait(60) == 0 for p in procs)
    c = DirectoryCache(cache)
    for i in range(5):
        hit = c.lookup("ab" + f"{i:062d}")
        assert hit is not None and c.restore(hit, tmp_path / "restored")
        assert (tmp_path / "restored" / "out" / "data.bin").read_bytes() == src.read_bytes()
    assert not [p for p in cache.rglob("*") if ".partial" in p.name]
    assert c.corrupt == 0


def test_gc_keeps_a_size_limit_dropping_least_recently_used(tmp_path, run_cli):
    cache = tmp_path / "cache"
    path = project(tmp_path / "a")
    for name in ["tiles[t0]", "tiles[t1]", "tiles[t2]", "tiles[t3]"]:
        run(load_recipe(path), [name], cache=cache)
        time.sleep(0.02)
    c = DirectoryCache(cache)
    before = c.info()
    assert before["entries"] == 4
    # t0 used again: now the most recently used
    manifests = sorted((cache / "ac").rglob("*.json"), key=lambda p: p.stat().st_mtime)
    first = manifests[0]
    os.utime(first)
    per_entry = before["bytes"] / 4
    res = run_cli("cache", "gc", cache, "--max-size", str(int(per_entry * 2.5)), "--json")
    assert res.code == 0, res.err
    after = json.loads(res.out)
    assert after["entries"] == 2 and after["removed_entries"] == 2
    assert after["bytes"] <= per_entry * 2.5
    assert first.exists()                       # recently used: kept
    assert run_cli("cache", "info", cache).code == 0
    # orphan blobs (a writer about to name them) survive the grace period, then go
    orphan = cache / "cas" / "ff" / ("f" * 64)
    orphan.parent.mkdir(parents=True, exist_ok=True)
    orphan.write_bytes(b"x")
    assert c.gc(1 << 40)["removed_blobs"] == 0
    assert c.gc(1 << 40, now=time.time() + GC_GRACE_S + 1)["removed_blobs"] == 1


def test_cli_cache_flag_and_environment(tmp_path, run_cli, monkeypatch):
    path = project(tmp_path / "a")
    res = run_cli("bake", path, "tiles", "--cache", tmp_path / "cache")
    assert res.code == 0, res.err
    clone = project(tmp_path / "b")
    monkeypatch.setenv("BAKERY_CACHE", str(tmp_path / "cache"))
    res = run_cli("bake", clone, "tiles")
    assert res.code == 0 and res.err.count("from cache") == 4, res.err
    res = run_cli("bake", clone, "--cache", tmp_path / "a" / "r.yaml")
    assert res.code == 2 and "is not a folder" in res.err


def test_a_cache_that_cannot_be_written_is_a_warning(tmp_path, run_cli):
    if os.geteuid() == 0:
        blocker = tmp_path / "cache"
        blocker.mkdir()
        (blocker / "ac").write_text("a file where a folder goes")
    else:   # pragma: no cover - root ignores permissions
        blocker = tmp_path / "cache"
        blocker.mkdir(mode=0o500)
    path = project(tmp_path / "a")
    res = run_cli("bake", path, "tiles[t0]", "--cache", blocker)
    assert res.code == 0, res.err
    assert "could not store 'tiles[t0]' in the cache" in res.err
    assert (tmp_path / "a" / "out" / "t0_n.png").exists()


def test_parse_size():
    assert parse_size("500M") == 500 << 20 and parse_size("1.5G") == int(1.5 * (1 << 30))
    assert parse_size("4096") == 4096 and parse_size("2GiB") == 2 << 30


# ------------------------------------------------------------------ HTTP (Bazel protocol)

class _Store:
    """A minimal Bazel-protocol cache server on the loopback address, for these tests."""

    def __init__(self, auth: str | None = None):
        import http.server
        import threading

        self.data: dict = {}
        self.requests: list = []
        store = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def _allowed(self) -> bool:
                if auth is not None and self.headers.get("Authorization") != auth:
                    self.send_response(401)
                    self.end_headers()
                    return False
                return True

            def do_GET(self):
                store.requests.append(("GET", self.path))
                if not self._allowed():
                    return
                body = store.data.get(self.path)
                self.send_response(200 if body is not None else 404)
                self.send_header("Content-Length", str(len(body or b"")))
                self.end_headers()
                self.wfile.write(body or b"")

            def do_HEAD(self):
                store.requests.append(("HEAD", self.path))
                if not self._allowed():
                    return
                self.send_response(200 if self.path in store.data else 404)
                self.end_headers()

            def do_PUT(self):
                store.requests.append(("PUT", self.path))
                if not self._allowed():
                    return
                n = int(self.headers["Content-Length"])
                store.data[self.path] = self.rfile.read(n)
                self.send_response(200)
                self.end_headers()

        self.server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/bakery"

    def close(self):
        self.server.shutdown()
        self.server.server_close()


@pytest.fixture
def http_store():
    store = _Store()
    yield store
    store.close()


def test_an_http_cache_serves_a_fresh_clone(tmp_path, http_store, run_cli):
    first = project(tmp_path / "a")
    res = run_cli("bake", first, "--cache", http_store.url)
    assert res.code == 0, res.err
    assert any(p.startswith("/bakery/ac/") for p in http_store.data)
    assert any(p.startswith("/bakery/cas/") for p in http_store.data)
    clone = project(tmp_path / "b")
    res = run_cli("bake", clone, "--cache", http_store.url)
    assert res.code == 0 and res.err.count("from cache") == 6, res.err
    assert outputs(tmp_path / "b") == outputs(tmp_path / "a")


def test_a_corrupt_http_blob_is_never_served_and_is_replaced(tmp_path, http_store):
    path = project(tmp_path / "a")
    run(load_recipe(path), ["tiles[t0]"], cache=http_store.url)
    good = (tmp_path / "a" / "out" / "t0_n.png").read_bytes()
    blob = next(p for p in http_store.data if "/cas/" in p)
    http_store.data[blob] = b"not the bytes"
    clone = project(tmp_path / "b")
    result = run(load_recipe(clone), ["tiles[t0]"], cache=http_store.url)
    assert [o.status for o in result.outcomes if o.name == "tiles[t0]"] == [Status.RAN]
    assert (tmp_path / "b" / "out" / "t0_n.png").read_bytes() == good
    assert http_store.data[blob] == good          # the bad blob was sent again, whole
    third = project(tmp_path / "c")
    result = run(load_recipe(third), ["tiles[t0]"], cache=http_store.url)
    assert [o.status for o in result.outcomes if o.name == "tiles[t0]"] == [Status.CACHED]
    assert (tmp_path / "c" / "out" / "t0_n.png").read_bytes() == good


def test_an_unreachable_http_cache_is_a_warning_not_a_failure(tmp_path, run_cli):
    import socket

    with socket.socket() as s:   # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    path = project(tmp_path / "a")
    res = run_cli("bake", path, "--cache", f"http://127.0.0.1:{port}/c")
    assert res.code == 0, res.err
    assert res.err.count("warning") == 1 and "cache was off" in res.err
    assert len(outputs(tmp_path / "a")) == 11
    res = run_cli("cache", "info", f"http://127.0.0.1:{port}/c")
    assert res.code == 2 and "looked after by its server" in res.err


def test_http_cache_basic_authentication(tmp_path):
    import base64

    store = _Store(auth="Basic " + base64.b64encode(b"ci:s3cret").decode())
    try:
        path = project(tmp_path / "a")
        url = store.url.replace("http://", "http://ci:s3cret@")
        run(load_recipe(path), ["tiles[t0]"], cache=url)
        assert any("/ac/" in p for p in store.data)
        warned = []
        run(load_recipe(project(tmp_path / "b")), ["tiles[t0]"], cache=store.url,
            on_warning=warned.append)
        assert warned and "401" in warned[0]
    finally:
        store.close()
