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
