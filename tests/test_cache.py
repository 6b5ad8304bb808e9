"""The shared cache: hits in a fresh clone give the same bytes, corrupt entries are never
served, concurrent writers are safe, gc keeps a size limit."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import stat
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
      cube: {op: cubemap, latlong: sky, size: 16, output: out/cube.exr}
      back: {op: latlong, cube: cube, width: 64, output: out/back.exr}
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
        assert hit is not None and c.restore(hit, tmp_path / "restored",
                                             [tmp_path / "restored" / "out" / "data.bin"])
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


# ------------------------------------------------------------------ hostile entries

def _plant(cache: Path, data: bytes) -> dict:
    """A blob of ``data`` in the cache: its manifest fields."""
    sha = hashlib.sha256(data).hexdigest()
    blob = cache / "cas" / sha[:2] / sha
    blob.parent.mkdir(parents=True, exist_ok=True)
    blob.write_bytes(data)
    return {"sha256": sha, "size": len(data)}


def _entry(tmp_path, name="tiles[t0]"):
    """A cache holding the entry of product ``name`` of project ``a``: (cache, manifest)."""
    cache = tmp_path / "cache"
    run(load_recipe(project(tmp_path / "a")), [name], cache=cache)
    (manifest,) = (cache / "ac").rglob("*.json")
    return cache, manifest


def _edit(manifest: Path, change) -> None:
    data = json.loads(manifest.read_text())
    change(data["files"])
    manifest.write_text(json.dumps(data))


def _bounded(fn, seconds=120.0):
    """``fn()`` in a thread; fails (instead of hanging the suite) when it does not return."""
    import threading

    out: list = []
    thread = threading.Thread(target=lambda: out.append(fn()), daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), f"still running after {seconds} s"
    return out[0] if out else None


@pytest.mark.parametrize("hostile", ["recipe", "input", "new_file", "twice", "folder",
                                     "through_link"])
def test_an_entry_writes_only_the_files_the_product_declares(tmp_path, hostile):
    cache, manifest = _entry(tmp_path)
    clone = tmp_path / "b"
    path = project(clone)
    (tmp_path / "outside").mkdir()
    (clone / "link").symlink_to("../outside")
    before = {p: p.read_bytes() for p in (clone / "r.yaml", clone / "h" / "t0.png")}
    evil = _plant(cache, b"not what the product writes")
    if hostile == "recipe":
        _edit(manifest, lambda files: files.append({"path": "r.yaml", **evil}))
    elif hostile == "input":
        _edit(manifest, lambda files: files.append({"path": "h/t0.png", **evil}))
    elif hostile == "new_file":
        _edit(manifest, lambda files: files.append({"path": "notes/README.txt", **evil}))
    elif hostile == "twice":
        _edit(manifest, lambda files: files.append({"path": "out/t0_n.png", **evil}))
    elif hostile == "folder":
        _edit(manifest, lambda files: files.__setitem__(0, {**files[0], "path": "out"}))
    else:
        _edit(manifest, lambda files: files.append({"path": "link/evil.png", **evil}))
    result = run(load_recipe(path), ["tiles[t0]"], cache=cache)
    assert [o.status for o in result.outcomes if o.name == "tiles[t0]"] == [Status.RAN]
    assert {p: p.read_bytes() for p in before} == before
    assert not (clone / "notes").exists() and not list((tmp_path / "outside").iterdir())
    assert (clone / "out").is_dir()
    assert outputs(clone) == {"out/t0_n.png": (tmp_path / "a" / "out" / "t0_n.png").read_bytes()}
    # the refused entry is gone; the one stored in its place names the product's file only
    assert [f["path"] for f in json.loads(manifest.read_text())["files"]] == ["out/t0_n.png"]


MIP_RECIPE = """\
    version: 1
    inputs: {h: h/t0.png}
    products:
      m: {op: normal, height: h, mips: true, output: out/m.png}
    """


def _mip_project(folder: Path) -> Path:
    project(folder)
    path = folder / "m.yaml"
    path.write_text(textwrap.dedent(MIP_RECIPE))
    return path


@pytest.mark.parametrize("hostile", ["none", "no_mips", "fewer_mips", "one_more_mip"])
def test_an_entry_holds_every_mip_level_the_product_writes(tmp_path, hostile):
    cache = tmp_path / "cache"
    run(load_recipe(_mip_project(tmp_path / "a")), cache=cache)
    baked = outputs(tmp_path / "a")
    assert sorted(baked) == ["out/m.png"] + [f"out/m_mip{k}.png" for k in range(1, 6)]
    (manifest,) = (cache / "ac").rglob("*.json")
    if hostile == "no_mips":
        _edit(manifest, lambda files: files.__setitem__(slice(None), [
            f for f in files if "_mip" not in f["path"]]))
    elif hostile == "fewer_mips":
        _edit(manifest, lambda files: files.remove(
            next(f for f in files if f["path"] == "out/m_mip5.png")))
    elif hostile == "one_more_mip":
        evil = _plant(cache, b"a sixth level")
        _edit(manifest, lambda files: files.append({"path": "out/m_mip6.png", **evil}))
    result = run(load_recipe(_mip_project(tmp_path / "b")), cache=cache)
    want = Status.CACHED if hostile == "none" else Status.RAN
    assert [o.status for o in result.outcomes] == [want]
    assert outputs(tmp_path / "b") == baked


@pytest.mark.parametrize("kind", ["link_to_zero", "fifo", "dangling_link", "folder",
                                  "device"])
def test_a_blob_that_is_not_a_file_is_corrupt(tmp_path, kind):
    cache, _ = _entry(tmp_path)
    (blob,) = [p for p in (cache / "cas").rglob("*") if p.is_file()]
    blob.unlink()
    if kind == "link_to_zero":
        blob.symlink_to("/dev/zero")
    elif kind == "fifo":
        os.mkfifo(blob)
    elif kind == "dangling_link":
        blob.symlink_to(tmp_path / "nowhere")
    elif kind == "device":
        try:
            os.mknod(blob, 0o600 | stat.S_IFCHR, os.makedev(1, 5))   # as /dev/zero
        except OSError:
            pytest.skip("cannot make a device node here")
    else:
        blob.mkdir()
    path = project(tmp_path / "b")
    result = _bounded(lambda: run(load_recipe(path), ["tiles[t0]"], cache=cache))
    assert [o.status for o in result.outcomes if o.name == "tiles[t0]"] == [Status.RAN]
    assert outputs(tmp_path / "b") == outputs(tmp_path / "a")
    assert not (tmp_path / "nowhere").exists()
    if kind != "folder":   # stored again: a regular file in its place
        assert blob.is_file() and not blob.is_symlink()
        assert blob.read_bytes() == (tmp_path / "a" / "out" / "t0_n.png").read_bytes()


@pytest.mark.parametrize("kind", ["link_to_zero", "fifo"])
def test_a_manifest_that_is_not_a_file_is_a_miss(tmp_path, kind):
    cache, manifest = _entry(tmp_path)
    manifest.unlink()
    if kind == "link_to_zero":
        manifest.symlink_to("/dev/zero")
    else:
        os.mkfifo(manifest)
    path = project(tmp_path / "b")
    result = _bounded(lambda: run(load_recipe(path), ["tiles[t0]"], cache=cache))
    assert [o.status for o in result.outcomes if o.name == "tiles[t0]"] == [Status.RAN]
    assert manifest.is_file() and json.loads(manifest.read_text())["files"]


def test_gc_removes_links_and_special_files_where_entries_go(tmp_path, run_cli):
    cache, manifest = _entry(tmp_path)
    (cache / "cas" / "ee").mkdir()
    dangling = cache / "cas" / "ee" / ("e" * 64)
    dangling.symlink_to(tmp_path / "nowhere")
    (tmp_path / "precious").write_text("not the cache's")
    linked = manifest.with_name("d" * 64 + ".json")
    linked.symlink_to(tmp_path / "precious")
    os.mkfifo(cache / "cas" / "ee" / ("c" * 64))
    res = run_cli("cache", "gc", cache, "--max-size", "10G", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["entries"] == 1
    assert not os.path.lexists(dangling) and not os.path.lexists(linked)
    assert (tmp_path / "precious").read_text() == "not the cache's"
    assert run_cli("cache", "info", cache).code == 0


@pytest.mark.parametrize("size", ["inf", "nan", "1e400", "-inf", "1e308T"])
def test_gc_refuses_a_size_that_is_not_a_finite_number(tmp_path, run_cli, size):
    cache, _ = _entry(tmp_path)
    res = run_cli("cache", "gc", cache, "--max-size", size)
    assert res.code == 2 and "--max-size" in res.err and size in res.err, res.err
    assert "internal error" not in res.err


def test_gc_of_an_immutable_cache_is_an_error_naming_the_file(tmp_path, run_cli):
    cache, manifest = _entry(tmp_path)
    if subprocess.run(["chattr", "+i", str(manifest.parent)], capture_output=True,
                      check=False).returncode:
        pytest.skip("chattr +i is not available here")
    try:
        res = run_cli("cache", "gc", cache, "--max-size", "0")
    finally:
        subprocess.run(["chattr", "-i", str(manifest.parent)], check=True)
    assert res.code == 6 and str(manifest) in res.err and "internal error" not in res.err, \
        res.err


def test_cache_commands_on_a_missing_folder_or_a_server_are_usage_errors(tmp_path, run_cli):
    missing = tmp_path / "no-such-cache"
    for args in (["info", missing], ["gc", missing, "--max-size", "1G"]):
        res = run_cli("cache", *args)
        assert res.code == 2 and str(missing) in res.err and "no such cache folder" in res.err
    assert not missing.exists()
    for args in (["info", "http://127.0.0.1:9/c"], ["gc", "http://127.0.0.1:9/c",
                                                     "--max-size", "1G"]):
        res = run_cli("cache", *args)
        assert res.code == 2 and "looked after by its server" in res.err, res.err


@pytest.mark.parametrize("url", ["http://127.0.0.1:99999/c", "http://[::1/x",
                                 "http:///nohost"])
def test_a_malformed_cache_url_is_a_usage_error(tmp_path, run_cli, url):
    path = project(tmp_path / "a")
    res = run_cli("bake", path, "tiles[t0]", "--cache", url)
    assert res.code == 2 and url in res.err and "internal error" not in res.err, res.err


@pytest.mark.parametrize("url", ["ftp://127.0.0.1/x", "s3://bucket/x", "file:///tmp/x"])
def test_a_cache_url_of_another_scheme_is_a_usage_error_not_a_folder(tmp_path, run_cli,
                                                                     monkeypatch, url):
    path = project(tmp_path / "a")
    monkeypatch.chdir(tmp_path)
    res = run_cli("bake", path, "tiles[t0]", "--cache", url)
    assert res.code == 2 and "not " + url.split("://")[0] + "://" in res.err, res.err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a"]   # no folder named ftp:


class _RawServer:
    """A tiny HTTP server on the loopback address that answers from ``data`` (path -> bytes,
    as :class:`_Store` holds them) except for requests whose path contains ``target``:
    those get ``misbehave(conn)``. Every connection has its own thread; ``close`` ends them."""

    def __init__(self, data: dict, target: str, misbehave):
        import socket
        import threading

        self.data, self.target, self.misbehave = dict(data), target, misbehave
        self.closed = threading.Event()
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.url = f"http://127.0.0.1:{self.sock.getsockname()[1]}/bakery"
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self):
        import threading

        while not self.closed.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _serve(self, conn):
        conn.settimeout(30)
        try:
            with conn:
                head = b""
                while b"\r\n\r\n" not in head:
                    chunk = conn.recv(65536)
                    if not chunk:
                        return
                    head += chunk
                head, body = head.split(b"\r\n\r\n", 1)
                lines = head.decode("latin-1").split("\r\n")
                method, path, _ = lines[0].split(" ", 2)
                fields = dict(line.split(": ", 1) for line in lines[1:] if ": " in line)
                if self.target in path and method == "GET":
                    self.misbehave(conn, self.closed)
                    return
                if method == "PUT":
                    n = int(fields["Content-Length"])
                    while len(body) < n:
                        body += conn.recv(65536)
                    self.data[path] = body
                    conn.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 0\r\n\r\n")
                    return
                found = self.data.get(path)
                status = b"200 OK" if found is not None else b"404 Not Found"
                payload = b"" if method == "HEAD" else (found or b"")
                conn.sendall(b"HTTP/1.1 " + status + b"\r\nContent-Length: "
                             + str(len(found or b"")).encode() + b"\r\n\r\n" + payload)
        except OSError:
            pass

    def close(self):
        self.closed.set()
        self.sock.close()


def _endless(conn, closed, head: bytes, piece: bytes):
    conn.sendall(head)
    while not closed.is_set():
        conn.sendall(piece)


def _trickle(conn, closed, text: bytes, pause=0.25):
    for i in range(len(text)):
        if closed.wait(pause):
            return
        conn.sendall(text[i:i + 1])


MISBEHAVIOURS = {
    "huge_length": lambda c, s: _endless(c, s, b"HTTP/1.1 200 OK\r\nContent-Length: 1e11\r\n\r\n",
                                         b"\0" * 65536),
    "endless_chunked": lambda c, s: _endless(
        c, s, b"HTTP/1.1 200 OK\r\nTransfer-Encoding: chunked\r\n\r\n",
        b"10000\r\n" + b"\0" * 65536 + b"\r\n"),
    "trickled_headers": lambda c, s: _trickle(c, s, b"HTTP/1.1 200 OK\r\nContent-Length: 4\r\n"
                                                    b"X-Slow: " + b"." * 200 + b"\r\n\r\nabcd"),
    "trickled_body": lambda c, s: _trickle(c, s, b"HTTP/1.1 200 OK\r\nContent-Length: 300\r\n"
                                                 b"\r\n" + b"." * 300),
    "hello": lambda c, s: c.sendall(b"HELLO THERE\r\n\r\n"),
    "icy": lambda c, s: c.sendall(b"ICY 200 OK\r\n\r\n"),
    "many_headers": lambda c, s: c.sendall(b"HTTP/1.1 200 OK\r\n"
                                           + b"".join(b"X-%d: y\r\n" % i for i in range(500))
                                           + b"Content-Length: 0\r\n\r\n"),
    "long_header": lambda c, s: c.sendall(b"HTTP/1.1 200 OK\r\nX-Long: " + b"y" * 200_000
                                          + b"\r\nContent-Length: 0\r\n\r\n"),
    "closed": lambda c, s: None,
}


@pytest.mark.parametrize("target", ["/ac/", "/cas/"])
@pytest.mark.parametrize("misbehaviour", sorted(MISBEHAVIOURS))
def test_a_misbehaving_http_cache_is_one_warning_and_a_local_bake(tmp_path, http_store,
                                                                   target, misbehaviour):
    from bakery.io.cache import HttpCache

    run(load_recipe(project(tmp_path / "a")), ["tiles[t0]"], cache=http_store.url)
    server = _RawServer(http_store.data, target, MISBEHAVIOURS[misbehaviour])
    try:
        warned: list = []
        cache = HttpCache(server.url, timeout=1.0)
        cache.deadline = 2.0   # seconds a request may last (beyond its size's share)
        path = project(tmp_path / "b")
        result = _bounded(lambda: run(load_recipe(path), ["tiles[t0]"], cache=cache,
                                      on_warning=warned.append))
    finally:
        server.close()
    assert [o.status for o in result.outcomes if o.name == "tiles[t0]"] == [Status.RAN]
    assert outputs(tmp_path / "b") == outputs(tmp_path / "a")
    if misbehaviour == "endless_chunked":   # well-formed, but not the bytes named: corrupt
        assert warned == []
    else:
        assert len(warned) == 1 and "the cache was off" in warned[0], warned
    assert not [p for p in (tmp_path / "b").rglob("*") if ".partial" in p.name]


def test_an_http_cache_is_reached_through_the_environments_proxy(tmp_path, http_store,
                                                                 monkeypatch):
    proxy = http_store.url.removesuffix("/bakery")
    monkeypatch.setenv("http_proxy", proxy)
    monkeypatch.delenv("no_proxy", raising=False)
    monkeypatch.delenv("NO_PROXY", raising=False)
    url = "http://cache.invalid:8080/bakery"    # resolved by the proxy alone
    warned: list = []
    run(load_recipe(project(tmp_path / "a")), ["tiles[t0]"], cache=url, on_warning=warned.append)
    assert warned == [] and any(p.startswith(f"{url}/ac/") for p in http_store.data)
    result = run(load_recipe(project(tmp_path / "b")), ["tiles[t0]"], cache=url)
    assert [o.status for o in result.outcomes if o.name == "tiles[t0]"] == [Status.CACHED]


# ------------------------------------------------------------------ hostile reports

def _bad_reports() -> dict:
    """Manifest reports of the wrong shape: name -> change(manifest data) in place."""
    def figure(value):
        return lambda d: d["report"]["figures"].__setitem__("encoding_error_max_deg", value)

    return {
        "figure_text": figure("zzz"),
        "figure_nan": figure(float("nan")),
        "figure_none": figure(None),
        "counts_text": lambda d: d["report"].__setitem__("counts", "x"),
        "no_command": lambda d: d.__setitem__("report", {"figures": {"coverage": 1.0}}),
        "report_list": lambda d: d.__setitem__("report", ["tiles"]),
        "command_number": lambda d: d["report"].__setitem__("command", 7),
        "warnings_huge": lambda d: d["report"].__setitem__("warnings", ["w"] * 200_000),
        "warning_number": lambda d: d["report"].__setitem__("warnings", [1]),
        "levels_garbage": lambda d: d["report"].__setitem__(
            "levels", [{"level": {"a": [[[]]]}, "size": None}]),
        "levels_not_dicts": lambda d: d["report"].__setitem__("levels", ["0: 32x32"]),
        "level_without_size": lambda d: d["report"].__setitem__("levels", [{"level": 0}]),
        "timing_text": lambda d: d["report"]["timings"].__setitem__("bake", "1s"),
        "wall_negative": lambda d: d["report"].__setitem__("wall_seconds", -1.0),
        "setting_nested": lambda d: d["report"]["settings"].__setitem__("depth", {"a": {"b": {"c": {}}}}),
        "unknown_field": lambda d: d["report"].__setitem__("shell", "rm -rf /"),
        "huge_text": lambda d: d["report"].__setitem__("command", "x" * (1 << 20)),
    }


BAD_REPORTS = _bad_reports()


def _bake(run_cli, folder: Path, cache) -> tuple:
    res = run_cli("bake", project(folder), "tiles[t0]", "--cache", cache)
    return res, outputs(folder)


@pytest.mark.parametrize("damage", sorted(BAD_REPORTS))
def test_a_manifest_whose_report_has_another_shape_is_a_miss_and_is_replaced(
        tmp_path, run_cli, damage):
    cache, manifest = _entry(tmp_path)
    data = json.loads(manifest.read_text())
    BAD_REPORTS[damage](data)
    manifest.write_text(json.dumps(data))
    res, got = _bake(run_cli, tmp_path / "b", cache)
    assert res.code == 0 and "internal error" not in res.err, res.err
    assert "from cache" not in res.err, res.err
    assert got == outputs(tmp_path / "a")
    # the refused entry is gone: the one stored in its place is whole, and serves the next run
    from bakery.io.cache import report_from_manifest

    stored = json.loads(manifest.read_text())
    assert report_from_manifest(stored["report"]) is not None
    res, got = _bake(run_cli, tmp_path / "c", cache)
    assert res.code == 0 and "from cache" in res.err, res.err
    assert got == outputs(tmp_path / "a")


@pytest.mark.parametrize("damage", ["figure_text", "counts_text", "no_command", "figure_nan",
                                    "levels_garbage"])
def test_an_http_manifest_whose_report_has_another_shape_is_a_miss_and_is_replaced(
        tmp_path, run_cli, http_store, damage):
    res, baked = _bake(run_cli, tmp_path / "a", http_store.url)
    assert res.code == 0, res.err
    (key,) = [p for p in http_store.data if "/ac/" in p]
    data = json.loads(http_store.data[key])
    BAD_REPORTS[damage](data)
    http_store.data[key] = json.dumps(data).encode()
    res, got = _bake(run_cli, tmp_path / "b", http_store.url)
    assert res.code == 0 and "internal error" not in res.err and "warning" not in res.err, \
        res.err
    assert "from cache" not in res.err and got == baked, res.err
    from bakery.io.cache import report_from_manifest

    assert report_from_manifest(json.loads(http_store.data[key])["report"]) is not None
    res, got = _bake(run_cli, tmp_path / "c", http_store.url)
    assert res.code == 0 and "from cache" in res.err and got == baked, res.err


def test_a_report_from_the_cache_is_rebuilt_whole_or_refused(tmp_path):
    """Every report a bake stores comes back equal; mutations of it come back as a Report
    that renders, sums and dumps, or as None."""
    import copy
    import random

    from bakery.io.cache import _REPORT_FIELDS, report_from_manifest
    from bakery.recipe.run import Outcome
    from bakery.recipe.summary import summary_line
    from bakery.report import Report

    assert set(_REPORT_FIELDS) == set(Report.__dataclass_fields__)   # every field checked
    _, manifest = _entry(tmp_path)
    good = json.loads(manifest.read_text())["report"]
    report = report_from_manifest(good)
    assert report is not None and report.to_dict() == good
    good["levels"] = [{"level": 0, "size": "32x32", "psnr_db": float("inf")}]
    good["settings"]["axes"] = ["x", "y"]
    # a UDIM bake's tiles and the id map's colours: one level of tables
    good["settings"]["tile_1001"] = {"size": "16x16", "axes": ["x", "y"],
                                     "id_colours": {"body": "#a0b1c2"}}
    good["settings"]["id_colours"] = {"body": "#a0b1c2"}
    good["figures"]["tile_1001"] = {"coverage": 0.5}
    assert report_from_manifest(good).to_dict() == good   # what bakes store comes back whole
    for deeper in ({"settings": {"t": {"u": {"v": {"w": 1}}}}},
                   {"figures": {"t": {"u": {"v": 1}}}},
                   {"figures": {"t": {"u": "text"}}}):
        assert report_from_manifest({"command": "w", **deeper}) is None
    assert report_from_manifest({"command": "w"}).to_dict()["outputs"] == []
    junk = [None, True, -1, 2 ** 70, 1e308, float("inf"), float("nan"), "", "x" * 100_000,
            [], [None], [[1]], {}, {"a": None}, {"level": 0, "size": "1x1"}, ["a"] * 5000]
    rng = random.Random(5)
    fields = sorted(good) + ["shell"]
    kept = 0
    for _ in range(3000):
        bad = copy.deepcopy(good)
        target = bad
        name = rng.choice(fields)
        if isinstance(bad.get(name), dict) and rng.random() < 0.7:
            target, name = bad[name], rng.choice(sorted(bad[name]) + ["new"])
        elif isinstance(bad.get(name), list) and bad[name] and rng.random() < 0.7:
            target, name = bad[name], rng.randrange(len(bad[name]))
            if isinstance(target[name], dict) and rng.random() < 0.5:
                target, name = target[name], rng.choice(sorted(target[name]) + ["new"])
        target[name] = rng.choice(junk)
        rebuilt = report_from_manifest(json.loads(json.dumps(bad)))
        if rebuilt is not None:
            kept += 1
            rebuilt.render()
            rebuilt.finish()
            json.loads(rebuilt.to_json())
            summary_line(Outcome("p", Status.CACHED, "never built", 0.0, rebuilt))
    assert 300 < kept < 2700   # both kinds were tried


@pytest.mark.parametrize("damage", ["figure_nan", "warnings_huge"])
def test_a_report_a_lookup_would_refuse_is_not_stored(tmp_path, monkeypatch, damage):
    """Else its entry is removed and baked again on every run."""
    from bakery.report import Report

    real = Report.to_dict

    def damaged(self):
        data = {"report": real(self)}
        data["report"].setdefault("figures", {})
        BAD_REPORTS[damage](data)
        return data["report"]

    monkeypatch.setattr(Report, "to_dict", damaged)
    cache = tmp_path / "cache"
    result = run(load_recipe(project(tmp_path / "a")), ["tiles[t0]"], cache=cache)
    assert [o.status for o in result.outcomes if o.name == "tiles[t0]"] == [Status.RAN]
    assert not list(cache.rglob("*.json"))
