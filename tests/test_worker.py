"""The resident worker: commands it serves give the bytes, messages and exit codes of their
own process; it is private to its user, replaced when the code differs, and never the reason
a command fails (it falls back to running in process)."""

from __future__ import annotations

import json
import os
import pickle
import shutil
import signal
import socket
import stat
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import bakery_command, worker_status

from bakery.io.images import write_image
from bakery.worker import client, identity, protocol

_status = worker_status


def test_worker_status_prints_json():
    folder = tempfile.mkdtemp(prefix="bw-")
    res = bakery_command("worker", "status", "--json", timeout=60,
                         env=dict(os.environ, BAKERY_WORKER_DIR=folder))
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["running"] is False
    shutil.rmtree(folder)


@pytest.mark.parametrize("args", [
    ["--help"],
    ["normal", "--help"],
    ["normal", "missing.png", "-o", "n.png"],            # input error, exit 4
    ["normal", "h.png", "-o", "n.png", "--scale", "x"],  # usage error, exit 2
    ["normal", "h.png", "-o", "n.png", "--scale", "2"],  # a bake: its summary
    ["plan", "nowhere.yaml"],
])
def test_a_command_prints_and_exits_as_in_its_own_process(tmp_path, shared_worker_env, args):
    worker_env = shared_worker_env
    h = np.linspace(0, 1, 32 * 32, dtype=np.float32).reshape(32, 32)
    write_image(tmp_path / "h.png", h, depth="uint16")
    off = dict(worker_env, BAKERY_WORKER="off")
    here = bakery_command(*args, env=off, cwd=tmp_path, timeout=300)
    (tmp_path / "n.png").unlink(missing_ok=True)
    served = _status(worker_env)["served"]
    there = bakery_command(*args, env=worker_env, cwd=tmp_path, timeout=300)
    assert _status(worker_env)["served"] == served + 1   # the worker ran it
    assert there.returncode == here.returncode
    strip = (lambda text: "\n".join(line for line in text.splitlines()
                                    if " s" not in line and "time" not in line))
    assert strip(there.stdout) == strip(here.stdout)
    assert strip(there.stderr) == strip(here.stderr)


@pytest.mark.parametrize("worker", ["off", "on"])
def test_a_report_counts_the_whole_command_start_up_included(tmp_path, shared_worker_env,
                                                             worker):
    write_image(tmp_path / "h.png", np.zeros((16, 16), np.float32), depth="uint16")
    env = dict(shared_worker_env, BAKERY_WORKER=worker)
    started = time.perf_counter()
    res = bakery_command("normal", "h.png", "-o", "n.png", "--report", "r.json", env=env,
                         cwd=tmp_path, timeout=300)
    elapsed = time.perf_counter() - started
    assert res.returncode == 0, res.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    assert "start-up" in report["timings"]
    assert 0 < report["timings"]["start-up"] < report["wall_seconds"] <= elapsed + 0.02
    assert sum(report["timings"].values()) <= report["wall_seconds"] + 1e-6


def test_a_program_calling_the_cli_counts_no_start_up(tmp_path, run_cli):
    write_image(tmp_path / "h.png", np.zeros((16, 16), np.float32), depth="uint16")
    res = run_cli("normal", tmp_path / "h.png", "-o", tmp_path / "n.png", "--report",
                  tmp_path / "r.json")
    assert res.code == 0, res.err
    assert "start-up" not in json.loads((tmp_path / "r.json").read_text())["timings"]


def test_files_are_written_in_the_callers_folder_with_its_umask(tmp_path, shared_worker_env):
    worker_env = shared_worker_env
    h = np.zeros((16, 16), np.float32)
    write_image(tmp_path / "h.png", h, depth="uint16")
    code = ("import os, runpy, sys; os.umask(0o077); sys.argv = ['bakery', 'normal', 'h.png',"
            " '-o', 'n.png', '-q']; runpy.run_module('bakery', run_name='__main__')")
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=worker_env,
                         capture_output=True, text=True, timeout=300, check=False)
    assert res.returncode == 0, res.stderr
    assert stat.S_IMODE((tmp_path / "n.png").stat().st_mode) == 0o600
    assert _status(worker_env)["served"] >= 1


def _big_height(tmp_path) -> Path:
    h = np.random.default_rng(0).random((4096, 4096), dtype=np.float32)
    path = tmp_path / "h.exr"
    write_image(path, h)
    return path


def _wait_for_busy(env, timeout=120.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if _status(env)["busy"]:
            return
        time.sleep(0.05)
    raise AssertionError("the worker never ran the command")


def _wait_until_idle(env, timeout=120.0) -> None:
    deadline = time.monotonic() + timeout
    while _status(env)["busy"] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert _status(env)["busy"] == 0


def test_a_ctrl_c_on_the_client_stops_the_command_in_the_worker(tmp_path, shared_worker_env):
    worker_env = shared_worker_env
    _big_height(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "bakery", "normal", "h.exr", "-o",
                             "n.png"], cwd=tmp_path, env=worker_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_busy(worker_env)
    proc.send_signal(signal.SIGINT)
    _out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    _wait_until_idle(worker_env)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.exr"]   # nothing half-written


def test_a_client_that_goes_away_stops_its_command(tmp_path, shared_worker_env):
    worker_env = shared_worker_env
    _big_height(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "bakery", "normal", "h.exr", "-o",
                             "n.png"], cwd=tmp_path, env=worker_env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    _wait_for_busy(worker_env)
    proc.kill()
    proc.wait(60)
    _wait_until_idle(worker_env)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["h.exr"]


def test_a_worker_that_dies_mid_command_does_not_fail_it(tmp_path, worker_env):
    h = np.linspace(0, 1, 64 * 64, dtype=np.float32).reshape(64, 64)
    write_image(tmp_path / "h.png", h, depth="uint16")
    _big_height(tmp_path)
    proc = subprocess.Popen([sys.executable, "-m", "bakery", "normal", "h.exr", "-o",
                             "n.png"], cwd=tmp_path, env=worker_env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for_busy(worker_env)
    worker = _status(worker_env)["pid"]
    children = _children_of(worker)
    assert children
    for pid in [worker, *children]:   # the worker and the command's child
        os.kill(pid, signal.SIGKILL)
    _out, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert "running it in this process" in err
    assert (tmp_path / "n.png").is_file()


def _children_of(worker: int) -> list[int]:
    """The worker's children (the commands it runs), from /proc."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == worker:
                found.append(int(entry.name))
    return found


def test_no_worker_runs_when_it_is_off(tmp_path):
    folder = tempfile.mkdtemp(prefix="bw-")
    env = dict(os.environ, BAKERY_WORKER="off", BAKERY_WORKER_DIR=folder)
    res = bakery_command("--version", env=env, timeout=120)
    assert res.returncode == 0
    time.sleep(0.5)
    assert os.listdir(folder) == []
    shutil.rmtree(folder)


def test_the_first_command_starts_a_worker_that_serves_the_next(tmp_path):
    folder = tempfile.mkdtemp(prefix="bw-")
    env = dict(os.environ, BAKERY_WORKER="on", BAKERY_WORKER_DIR=folder,
               BAKERY_WORKER_IDLE="1")
    try:
        first = bakery_command("--version", env=env, timeout=120)
        assert first.returncode == 0
        deadline = time.monotonic() + 120
        while not _status(env)["running"] and time.monotonic() < deadline:
            time.sleep(0.1)
        info = _status(env)
        assert info["running"] and info["current"] and info["idle_s"] == 1.0
        assert stat.S_IMODE(os.stat(folder).st_mode) == 0o700
        assert stat.S_IMODE(os.stat(info["socket"]).st_mode) == 0o600
        second = bakery_command("--version", env=env, timeout=120)
        assert second.stdout == first.stdout
        deadline = time.monotonic() + 60   # idle for a second: it exits
        while _status(env)["running"] and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not _status(env)["running"]
    finally:
        bakery_command("worker", "stop", env=env, timeout=60)
        shutil.rmtree(folder, ignore_errors=True)


def test_a_folder_others_can_open_is_not_used(tmp_path):
    folder = tempfile.mkdtemp(prefix="bw-")
    os.chmod(folder, 0o755)
    env = dict(os.environ, BAKERY_WORKER="on", BAKERY_WORKER_DIR=folder)
    res = bakery_command("--version", env=env, timeout=120)
    assert res.returncode == 0
    assert "the resident worker is not used" in res.stderr and "mode 755" in res.stderr
    time.sleep(0.5)
    assert os.listdir(folder) == []
    shutil.rmtree(folder)


@pytest.mark.skipif(os.getuid() != 0, reason="needs root to act as another user")
def test_another_user_cannot_reach_the_socket(shared_worker_env):
    path = _status(shared_worker_env)["socket"]
    pid = os.fork()
    if pid == 0:
        code = 1
        try:
            os.setgid(65534)
            os.setuid(65534)
            sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
            try:
                sock.connect(path)
            except PermissionError:
                code = 0
        finally:
            os._exit(code)
    assert os.waitpid(pid, 0)[1] == 0


def test_a_request_from_other_code_is_refused_and_the_worker_makes_way(worker_env):
    path = _status(worker_env)["socket"]
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
        sock.settimeout(30)
        sock.connect(path)
        other = dict(identity.identity(), code="another install")
        protocol.send(sock, {"op": "run", "identity": other, "argv": ["--version"],
                             "cwd": "/", "env": {}, "umask": 0o022, "stdio": [False] * 3})
        assert protocol.Reader(sock).next() == {"accepted": False, "reason": "identity"}
    assert not os.path.exists(path)   # the socket goes at once: the next client starts anew
    deadline = time.monotonic() + 30
    while _status(worker_env)["running"] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _status(worker_env)["running"]


def test_a_worker_that_does_not_answer_is_passed_by(tmp_path, monkeypatch):
    folder = tempfile.mkdtemp(prefix="bw-")
    monkeypatch.setenv("BAKERY_WORKER_DIR", folder)
    monkeypatch.setattr(client, "ANSWER_S", 0.3)
    mute = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    mute.bind(identity.socket_path(folder))
    mute.listen(1)   # connects, never answers
    try:
        started = time.monotonic()
        assert client.run_in_worker(["--version"]) is None   # the caller runs it itself
        assert time.monotonic() - started < 30
    finally:
        mute.close()
        shutil.rmtree(folder, ignore_errors=True)


@pytest.mark.parametrize(("text", "seconds"), [("", 600.0), ("90", 90.0), ("2m", 120.0),
                                                ("1h", 3600.0), ("soon", 600.0),
                                                ("-5", 600.0), ("0", 0.0), ("nan", 600.0),
                                                ("inf", float("inf")),
                                                ("1e12", float("inf"))])
def test_the_idle_time_reads_seconds_or_a_unit(text, seconds):
    from bakery.worker.client import idle_seconds

    assert idle_seconds(text) == seconds


def test_the_worker_module_and_client_stay_light():
    code = ("import sys, bakery.worker.client, bakery.worker.control\n"
            "heavy = {'numpy', 'click', 'OpenImageIO', 'numba', 'yaml'} & set(sys.modules)\n"
            "print(sorted(heavy))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False, timeout=120)
    assert res.stdout.strip() == "[]", res.stderr


def test_commands_at_once_run_in_parallel_up_to_the_cores(tmp_path, worker_env):
    _big_height(tmp_path)
    jobs = _status(worker_env)["jobs"]
    procs = [subprocess.Popen([sys.executable, "-m", "bakery", "normal", "h.exr", "-o",
                               f"n{i}.png", "-q"], cwd=tmp_path, env=worker_env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
             for i in range(jobs + 1)]
    most = 0
    while any(p.poll() is None for p in procs):
        info = _status(worker_env)
        most = max(most, info["busy"])
        assert info["busy"] <= jobs
        time.sleep(0.02)
    assert [p.returncode for p in procs] == [0] * (jobs + 1)
    assert _status(worker_env)["served"] == jobs + 1
    assert most >= min(2, jobs)
    sums = {(tmp_path / f"n{i}.png").read_bytes() for i in range(jobs + 1)}
    assert len(sums) == 1


def test_sigterm_stops_the_worker_and_removes_its_socket(worker_env):
    info = _status(worker_env)
    os.kill(info["pid"], signal.SIGTERM)
    deadline = time.monotonic() + 60
    while os.path.exists(info["socket"]) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not os.path.exists(info["socket"])
    assert not _status(worker_env)["running"]
    res = bakery_command("worker", "status", env=worker_env, timeout=60)
    assert "no worker is running" in res.stdout


def test_the_pipeline_benchmark_runs_and_compares_bytes(monkeypatch):
    import shutil as sh

    from bakery.bench import pipeline

    if sh.which("make") is None:
        pytest.skip("make is not installed")
    monkeypatch.setattr(pipeline, "NORMALS", 3)
    monkeypatch.setattr(pipeline, "OBJECTS", 1)
    monkeypatch.setattr(pipeline, "CUBES", 1)
    result = pipeline.run(jobs=2, singles=False)
    p = result["pipeline"]
    assert p["rules"] == 5 and p["outputs"] == 5 and p["identical"] is True
    assert min(p["off_s"], p["cold_s"], p["warm_s"]) > 0
    table = pipeline.render(result)
    assert "worker on, warm" in table and "byte-identical to the worker-off run: yes" in table


def test_a_signal_as_the_command_starts_stops_it_in_one_line(tmp_path, shared_worker_env):
    # the client forwards a Ctrl-C as soon as it knows the child: wherever the child is
    # then (before or after the CLI's handlers), it exits 130 with one line, no traceback
    path = _status(shared_worker_env)["socket"]
    saved = dict(os.environ)
    os.environ.update(shared_worker_env)
    try:
        me = identity.identity()
    finally:
        os.environ.clear()
        os.environ.update(saved)
    for _ in range(5):
        err_r, err_w = os.pipe()
        null = os.open(os.devnull, os.O_RDWR)
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as sock:
            sock.settimeout(120)
            sock.connect(path)
            protocol.send(sock, {"op": "run", "identity": me, "argv": ["--version"],
                                 "cwd": str(tmp_path), "env": shared_worker_env,
                                 "umask": 0o022, "stdio": [True, True, True],
                                 "text": [["utf-8", "strict"]] * 3}, [null, null, err_w])
            os.close(null)
            os.close(err_w)
            reader = protocol.Reader(sock)
            assert reader.next() == {"accepted": True}
            frame = reader.next()
            while "pid" not in frame:   # the worker's keep-alive frames while it waits
                frame = reader.next()
            os.kill(frame["pid"], signal.SIGINT)
            try:
                ended = reader.next().get("exit")
            except protocol.ProtocolError:   # it died of the signal: the client says 130
                ended = 130
        with os.fdopen(err_r) as err:
            text = err.read()
        assert "Traceback" not in text
        if ended != 0:   # a --version that finished first exits 0
            assert ended == 130 and "interrupted" in text, (ended, text)


def _both(args: list[str], env: dict, cwd, shell_prefix: str = "") -> dict:
    """``bakery ARGS`` (after the shell words ``shell_prefix``) with the worker off and on:
    {mode: (exit code, stdout, stderr)}."""
    found = {}
    for mode in ("off", "on"):
        command = shell_prefix + " exec \"$0\" -m bakery \"$@\""
        res = subprocess.run(["sh", "-c", command, sys.executable, *args], cwd=cwd,
                             env=dict(env, BAKERY_WORKER=mode), capture_output=True,
                             text=True, timeout=300, check=False)
        found[mode] = (res.returncode, res.stdout, res.stderr)
    return found


def test_a_command_in_a_removed_folder_runs_as_in_its_own_process(tmp_path, shared_worker_env):
    write_image(tmp_path / "h.png", np.zeros((8, 8), np.float32), depth="uint16")
    found = _both(["info", str(tmp_path / "h.png")], shared_worker_env, tmp_path,
                  "mkdir gone && cd gone && rmdir ../gone &&")
    assert found["on"] == found["off"]
    assert found["on"][0] == 0 and "Traceback" not in found["on"][2]


@pytest.mark.parametrize("closed", ["<&-", ">&-", "2>&-", "<&- >&- 2>&-"])
def test_a_closed_standard_stream_is_closed_for_the_command_too(tmp_path, shared_worker_env,
                                                              closed):
    write_image(tmp_path / "h.png", np.zeros((8, 8), np.float32), depth="uint16")
    served = _status(shared_worker_env)["served"]
    found = _both(["info", "h.png"], shared_worker_env, tmp_path, f"exec {closed};")
    assert found["on"] == found["off"]
    assert _status(shared_worker_env)["served"] == served + 1


def _child_appears(worker: int, timeout: float = 120.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        children = _children_of(worker)
        if children:
            return children[0]
    raise AssertionError("the worker never ran the command")


def test_a_signal_as_the_command_starts_stops_it_with_one_line(tmp_path, shared_worker_env):
    write_image(tmp_path / "h.png", np.zeros((8, 8), np.float32), depth="uint16")
    worker = _status(shared_worker_env)["pid"]
    for delay in (0.0, 0.0, 0.002, 0.005, 0.01):
        _wait_until_idle(shared_worker_env)
        proc = subprocess.Popen([sys.executable, "-m", "bakery", "normal", "h.png", "-o",
                                 "n.png"], cwd=tmp_path, env=shared_worker_env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        child = _child_appears(worker)
        time.sleep(delay)
        os.kill(child, signal.SIGTERM)   # as the client forwards it, at once
        _out, err = proc.communicate(timeout=120)
        assert "Traceback" not in err
        if proc.returncode != 0:   # the command may have finished first
            assert proc.returncode == 143, err
            assert "terminated" in err


def test_sighup_ends_the_command_as_it_ends_its_own_process(tmp_path, shared_worker_env):
    _big_height(tmp_path)
    codes = {}
    for mode in ("off", "on"):
        env = dict(shared_worker_env, BAKERY_WORKER=mode)
        proc = subprocess.Popen([sys.executable, "-m", "bakery", "normal", "h.exr", "-o",
                                 "n.png"], cwd=tmp_path, env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        if mode == "on":
            _wait_for_busy(shared_worker_env)
        else:
            time.sleep(0.3)   # bakery leaves SIGHUP be: it ends the command wherever it is
        proc.send_signal(signal.SIGHUP)
        codes[mode] = proc.wait(120)
        _wait_until_idle(shared_worker_env)
    assert codes["on"] == codes["off"] == -signal.SIGHUP


def test_a_command_waiting_for_a_worker_that_hangs_runs_in_process(tmp_path, worker_env):
    _big_height(tmp_path)
    info = _status(worker_env)
    # its output to files: the hung worker holds the streams of the waiting command (passed
    # with its request), so a pipe from it would end only when the worker does
    procs = [subprocess.Popen([sys.executable, "-m", "bakery", "normal", "h.exr", "-o",
                               f"n{i}.png", "-q"], cwd=tmp_path, env=worker_env,
                              stdout=subprocess.DEVNULL,
                              stderr=open(tmp_path / f"err{i}", "w"))  # noqa: SIM115
             for i in range(info["jobs"] + 1)]
    deadline = time.monotonic() + 120
    while _status(worker_env)["waiting"] < 1 and time.monotonic() < deadline:
        time.sleep(0.02)
    os.kill(info["pid"], signal.SIGSTOP)   # a worker that hangs with a command waiting
    try:
        for i, proc in enumerate(procs):
            assert proc.wait(300) == 0, (tmp_path / f"err{i}").read_text()
    finally:
        os.kill(info["pid"], signal.SIGCONT)
    sums = {(tmp_path / f"n{i}.png").read_bytes() for i in range(len(procs))}
    assert len(sums) == 1


def test_an_idle_time_of_zero_starts_no_worker():
    folder = tempfile.mkdtemp(prefix="bw-")
    env = dict(os.environ, BAKERY_WORKER="on", BAKERY_WORKER_DIR=folder,
               BAKERY_WORKER_IDLE="0")
    try:
        assert bakery_command("--version", env=env, timeout=120).returncode == 0
        time.sleep(0.5)
        assert os.listdir(folder) == []
        res = bakery_command("worker", "start", env=env, timeout=120)
        assert res.returncode == 2 and "BAKERY_WORKER_IDLE is 0" in res.stderr
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_a_folder_too_long_for_a_socket_is_not_used():
    parent = tempfile.mkdtemp(prefix="bw-")
    folder = os.path.join(parent, "x" * 100)
    env = dict(os.environ, BAKERY_WORKER="on", BAKERY_WORKER_DIR=folder)
    try:
        res = bakery_command("--version", env=env, timeout=120)
        assert res.returncode == 0
        assert "too long a path for the worker's socket" in res.stderr
        time.sleep(0.5)
        assert os.listdir(parent) == []   # no worker started, to fail
    finally:
        shutil.rmtree(parent, ignore_errors=True)


def test_a_worker_that_cannot_start_is_not_started_by_every_command():
    folder = tempfile.mkdtemp(prefix="bw-")
    env = dict(os.environ, BAKERY_WORKER="on", BAKERY_WORKER_DIR=folder)
    os.mkdir(identity.socket_path(folder))   # its socket's path is a folder: it cannot bind
    lock = identity.socket_path(folder) + ".starting"
    log = identity.socket_path(folder)[:-len(".sock")] + ".log"
    try:
        assert bakery_command("--version", env=env, timeout=120).returncode == 0
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (not os.path.exists(lock)
                                               or Path(lock).read_bytes() != b"failed"):
            time.sleep(0.05)
        assert Path(lock).read_bytes() == b"failed"
        assert "Traceback" in Path(log).read_text()
        os.unlink(log)
        assert bakery_command("--version", env=env, timeout=120).returncode == 0
        time.sleep(0.5)
        assert not os.path.exists(log)   # the next command started none
        res = bakery_command("worker", "start", env=env, timeout=300)
        assert res.returncode == 1 and "the worker exited as it started" in res.stderr
        assert sorted(os.listdir(folder)) == sorted(
            os.path.basename(p) for p in (identity.socket_path(folder), lock, log))
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def test_an_ended_childs_report_is_read_without_waiting_for_its_pipe():
    from bakery.worker.server import Worker

    worker = Worker("/nonexistent/worker.sock")
    read_end, write_end = os.pipe()   # still open: as in a process the command forked
    os.write(write_end, pickle.dumps([("m", "k", ("int64",))]))
    reading = threading.Thread(target=worker.read_report, args=(read_end,))
    reading.start()
    reading.join(60)
    blocked = reading.is_alive()
    os.close(write_end)
    reading.join(60)
    assert not blocked
    assert list(worker.to_learn) == [("m", "k", ("int64",))]
