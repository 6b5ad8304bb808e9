"""Atomic, verified writes and special targets (bakery.io.files)."""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path

import numpy as np
import pytest

from bakery.errors import OutputError
from bakery.io import images
from bakery.io.files import (
    AtomicFile,
    is_temp_name,
    leftover_temps,
    temp_name,
    write_bytes_atomic,
    write_text,
)
from bakery.io.paths import Claims, identity


def _height(tmp_path: Path) -> Path:
    images.write_image(tmp_path / "h.png", np.random.default_rng(1).random((8, 8, 1),
                                                                           dtype=np.float32))
    return tmp_path / "h.png"


def test_a_failing_verification_leaves_the_older_file(tmp_path):
    target = tmp_path / "t.bin"
    target.write_bytes(b"old")

    def refuse(tmp):
        raise OutputError("not what was meant")

    with pytest.raises(OutputError), AtomicFile(target, refuse) as tmp:
        Path(tmp).write_bytes(b"new")
    assert target.read_bytes() == b"old"
    assert not [p for p in tmp_path.iterdir() if is_temp_name(p.name)]


def _damage_after_fsync(monkeypatch, how: str) -> None:
    """Make every file damaged on its way to the disk, as the read-back after ``fsync``
    sees it: ``short`` loses its last byte (a write cut short), ``flip`` flips a bit in
    its middle, ``long`` gains a byte."""
    from bakery.io import files

    real = files._fsync_path

    def damaged(path, directory=False):
        real(path, directory)
        if directory or not files.is_temp_name(Path(path).name):
            return
        data = bytearray(Path(path).read_bytes())
        if how == "short":
            del data[-1]
        elif how == "long":
            data.append(0)
        else:
            data[len(data) // 2] ^= 0x10
        Path(path).write_bytes(bytes(data))

    monkeypatch.setattr(files, "_fsync_path", damaged)


def _writers():
    from support import uv_sphere

    from bakery.io.gltf import write_tangent_glb
    from bakery.io.meshes import save_mesh
    from bakery.io.textures import Texture

    rng = np.random.default_rng(5)
    rgb = rng.random((64, 48, 3), dtype=np.float32)
    mesh = uv_sphere(8, 4)
    n = len(mesh.positions)
    tex = Texture("rgba8", 4, 4, 1, [[rng.integers(0, 255, (4, 4, 4), np.uint8).tobytes()]])
    return {
        "png8 (fpng)": ("n.png", lambda p: images.write_image(p, rgb)),
        "png16 (bakery)": ("n.png", lambda p: images.write_image(p, rgb, depth="uint16")),
        "png zlib": ("n.png", lambda p: images.write_image(p, rgb, compression="9")),
        "jpeg": ("n.jpg", lambda p: images.write_image(p, rgb)),
        "ktx2": ("n.ktx2", lambda p: images.write_texture(p, tex)),
        "dds": ("n.dds", lambda p: images.write_texture(p, tex)),
        "obj": ("m.obj", lambda p: save_mesh(p, mesh)),
        "glb": ("m.glb", lambda p: write_tangent_glb(
            p, positions=mesh.positions, normals=mesh.normals, uvs=mesh.uvs,
            tangents=np.tile(np.float32([1, 0, 0]), (n, 1)), signs=np.ones(n, np.float32),
            faces=mesh.faces, name="m")),
        "text": ("r.json", lambda p: write_text(p, '{"a": 1}\n')),
    }


@pytest.mark.parametrize("how", ["short", "flip", "long"])
@pytest.mark.parametrize("writer", list(_writers()))
def test_bytes_that_read_back_different_are_refused(tmp_path, monkeypatch, writer, how):
    name, write = _writers()[writer]
    target = tmp_path / name
    target.write_bytes(b"the older good file")
    _damage_after_fsync(monkeypatch, how)
    expected = {"short": r"only \d+ of \d+ bytes reached the disk",
                "long": r"the file reads back as \d+ bytes, \d+ were written",
                "flip": r"reads back different from the bytes written \(first at byte \d+"}
    with pytest.raises(OutputError, match=expected[how]) as err:
        write(target)
    assert err.value.exit_code == 6 and str(target) in str(err.value)
    assert target.read_bytes() == b"the older good file"
    assert not [p for p in tmp_path.iterdir() if is_temp_name(p.name)]


def test_a_flipped_byte_is_found_where_it_is(tmp_path):
    from bakery.io.files import COMPARE_BLOCK, first_difference

    data = bytes(range(256)) * (3 * COMPARE_BLOCK // 256 + 7)
    chunks = [data[:1000], memoryview(data)[1000:COMPARE_BLOCK + 5], data[COMPARE_BLOCK + 5:]]
    path = tmp_path / "f.bin"
    path.write_bytes(data)
    assert first_difference(path, chunks) is None
    for at in (0, 999, 1000, COMPARE_BLOCK + 4, COMPARE_BLOCK + 5, len(data) - 1):
        damaged = bytearray(data)
        damaged[at] ^= 1
        path.write_bytes(bytes(damaged))
        assert first_difference(path, chunks) == at
    path.write_bytes(data[:-3])
    assert first_difference(path, chunks) == len(data) - 3
    path.write_bytes(data + b"x")
    assert first_difference(path, chunks) == len(data)


def test_a_corrupt_write_is_exit_6_and_keeps_the_older_map(tmp_path, run_cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _height(tmp_path)
    Path("n.png").write_bytes(b"old")
    _damage_after_fsync(monkeypatch, "flip")
    res = run_cli("normal", "h.png", "-o", "n.png", "-q")
    assert res.code == 6, res.err
    assert "n.png" in res.err and "reads back different" in res.err
    assert Path("n.png").read_bytes() == b"old"
    assert not [p for p in tmp_path.iterdir() if is_temp_name(p.name)]


@pytest.mark.parametrize("name, kwargs", [
    ("o.exr", {}), ("o.exr", {"depth": "float", "compression": "none"}),
    ("o.tif", {"depth": "uint16"}), ("o.hdr", {}),
    ("o.png", {"attributes": {"Software": "x"}}),   # OpenImageIO's own PNG writer
])
def test_a_truncated_file_from_openimageio_is_refused(tmp_path, monkeypatch, name, kwargs):
    """What OpenImageIO writes itself is checked by its header and its last row or tile
    (a PNG by its chunks' CRCs): a file cut short on its way to the disk is refused."""
    from bakery.io import files

    real = files._fsync_path
    cut = {"at": 0.0}

    def truncate(path, directory=False):
        real(path, directory)
        if not directory and files.is_temp_name(Path(path).name):
            os.truncate(path, int(os.path.getsize(path) * cut["at"]))

    monkeypatch.setattr(files, "_fsync_path", truncate)
    pixels = np.random.default_rng(2).random((96, 80, 3), dtype=np.float32)
    target = tmp_path / name
    for at in (0.999, 0.9, 0.5, 0.1):
        target.write_bytes(b"old")
        cut["at"] = at
        with pytest.raises(OutputError, match="damaged|does not read back|missing") as err:
            images.write_image(target, pixels, **kwargs)
        assert err.value.exit_code == 6
        assert target.read_bytes() == b"old"
    assert not [p for p in tmp_path.iterdir() if is_temp_name(p.name)]


def test_a_truncated_mip_chain_is_refused(tmp_path, monkeypatch):
    from bakery.io import files

    real = files._fsync_path

    def truncate(path, directory=False):
        real(path, directory)
        if not directory and files.is_temp_name(Path(path).name):
            os.truncate(path, os.path.getsize(path) - 100)

    monkeypatch.setattr(files, "_fsync_path", truncate)
    level = np.random.default_rng(3).random((128, 128, 3), dtype=np.float32)
    with pytest.raises(OutputError, match="damaged"):
        images.write_image_chain(tmp_path / "c.exr", [level, level[::2, ::2], level[::4, ::4]])
    assert list(tmp_path.iterdir()) == []


def test_an_exception_while_writing_removes_the_temporary_file(tmp_path):
    with pytest.raises(RuntimeError), AtomicFile(tmp_path / "t.bin") as tmp:
        Path(tmp).write_bytes(b"half")
        raise RuntimeError("encoder died")
    assert list(tmp_path.iterdir()) == []


def test_unchanged_bytes_keep_the_file_and_its_time(tmp_path):
    p = tmp_path / "a.txt"
    assert write_bytes_atomic(p, b"x")
    os.utime(p, ns=(1, 1))
    assert not write_bytes_atomic(p, b"x")
    assert p.stat().st_mtime_ns == 1


@pytest.mark.parametrize("length", [200, 240, 250, 255])
def test_names_near_the_limit_get_short_temporary_names(tmp_path, length):
    name = "n" * (length - 4) + ".png"
    assert len(temp_name(tmp_path / name)) <= 255 and is_temp_name(temp_name(tmp_path / name))
    images.write_image(tmp_path / name, np.zeros((2, 2, 3), np.float32))
    assert (tmp_path / name).exists()


def test_a_symlinked_output_replaces_its_target_and_stays_a_link(tmp_path):
    real = tmp_path / "real.png"
    images.write_image(real, np.zeros((2, 2, 3), np.float32))
    link = tmp_path / "link.png"
    link.symlink_to(real)
    images.write_image(link, np.ones((2, 2, 3), np.float32))
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert images.read_image(real)[0].min() == 1.0


def test_an_image_onto_a_fifo_is_refused(tmp_path):
    fifo = tmp_path / "f.png"
    os.mkfifo(fifo)
    with pytest.raises(OutputError, match="special file"):
        images.write_image(fifo, np.zeros((2, 2, 3), np.float32))
    assert fifo.exists() and not fifo.is_file()


def test_a_report_into_a_fifo_is_streamed(tmp_path):
    fifo = tmp_path / "r.json"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()))
    reader.start()
    write_text(fifo, '{"a": 1}\n')
    reader.join(10)
    assert got == ['{"a": 1}\n'] and not fifo.is_file()


def test_report_dash_prints_json_on_stdout(tmp_path, run_cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _height(tmp_path)
    res = run_cli("normal", "h.png", "-o", "n.png", "--report", "-", "-q")
    assert res.code == 0, res.err
    assert json.loads(res.out)["command"] == "normal"
    assert not (tmp_path / "-").exists()


def test_dev_null_report_is_not_replaced(tmp_path, run_cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _height(tmp_path)
    res = run_cli("normal", "h.png", "-o", "n.png", "--report", "/dev/null", "-q")
    assert res.code == 0 and Path("/dev/null").is_char_device()


def test_identity_sees_through_links(tmp_path):
    a = tmp_path / "a"
    a.write_bytes(b"1")
    os.link(a, tmp_path / "b")
    (tmp_path / "c").symlink_to(a)
    assert identity(a) == identity(tmp_path / "b") == identity(tmp_path / "c")
    assert identity(tmp_path / "x" / ".." / "a") == identity(a)



def test_claims_refuse_a_write_onto_a_read_or_another_write_whatever_the_spelling(tmp_path):
    from bakery.registry import MipFamily

    a = tmp_path / "a.png"
    a.write_bytes(b"1")
    os.link(a, tmp_path / "hard.png")
    (tmp_path / "soft.png").symlink_to(a)
    claims = Claims()
    claims.read(a, "input a")
    for spelling in (tmp_path / "hard.png", tmp_path / "soft.png", tmp_path / "x" / ".." / "a.png"):
        clash = claims.write(spelling, "p")
        assert clash.read and clash.other == "input a" and clash.path == str(a)
    assert claims.write(tmp_path / "o.png", "p") is None
    assert claims.write(tmp_path / "." / "o.png", "p") is None          # one owner, one file
    clash = claims.write(tmp_path / "o.png", "q")
    assert not clash.read and clash.other == "p"
    assert claims.write_family(MipFamily(tmp_path / "m.png"), "p") is None
    clash = claims.write(tmp_path / "m_mip2.png", "q")                 # a level of p's family
    assert clash.mip and clash.other == "p"
    assert claims.write(tmp_path / "n_mip1.png", "q") is None
    clash = claims.write_family(MipFamily(tmp_path / "n.png"), "p")    # q writes a level
    assert clash.mip and clash.other == "q"
    claims.read(tmp_path / "r_mip1.png", "input r")
    clash = claims.write_family(MipFamily(tmp_path / "r.png"), "p")
    assert clash.read and clash.mip and clash.other == "input r"
    assert claims.written() == [(str(tmp_path / n), o) for n, o in (
        ("o.png", "p"), ("n_mip1.png", "q"), ("m.png", "p"), ("r.png", "p"))]   # no refused one

def test_leftovers_are_found_by_pattern_and_age(tmp_path):
    old = tmp_path / ".out.png.abcd1234.partial.png"
    old.write_bytes(b"x")
    os.utime(old, (1, 1))
    (tmp_path / "notes.partial.txt").write_bytes(b"user file")
    assert leftover_temps(tmp_path, None, older_than=100) == [old]
    assert leftover_temps(tmp_path, {"other.png"}) == []
