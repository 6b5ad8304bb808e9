"""Native steps that can kill the interpreter, run in a child process.

xatlas can segfault on some meshes. :func:`run_contained` runs such a step in a child
process with a timeout: a crash, an exit or a timeout becomes a
:class:`~bakery.errors.BakeryError` naming what was being done, and the caller carries on
(its cleanup code runs: temporary files go).

The child is never a :mod:`multiprocessing` child, so the same mechanism works in every
process bakery bakes in: the CLI, a ``-j`` worker, and a daemonic Dask worker (which
:mod:`multiprocessing` forbids to have children). A process with one thread forks (some
milliseconds: the child has the caller's modules and arrays); a process with other
threads (a Dask worker) starts a fresh interpreter (``python -c``, a few tenths of a
second: it imports the target's modules), since a fork there can inherit a lock another
thread holds. The fresh interpreter reads the caller's ``sys.path``, then
``(target, args)``, pickled on its standard input. Either child pickles ``("ok", value)``
or ``("error", text)`` onto a pipe of its own (its standard output and error are the
caller's, for what native code prints); ``target`` must be importable by name (a
module-level function). The child runs in a session of its own, so a Ctrl-C at the
terminal reaches only the caller, which kills the child as it stops.
"""

from __future__ import annotations

import os
import pickle
import selectors
import signal
import subprocess
import sys
import threading
import time

from bakery.errors import BakeError

#: The child's first lines: the caller's ``sys.path`` (where the target's module is found,
#: tests included), then the call.
_BOOTSTRAP = ("import pickle, sys\n"
              "sys.path[:] = pickle.load(sys.stdin.buffer)\n"
              "from bakery.contain import _child_main\n"
              "_child_main(int(sys.argv[1]))\n")


def _report(result_fd: int, target, args) -> None:
    """Run ``target(*args)`` and pickle its outcome onto ``result_fd`` (the child's side)."""
    import faulthandler

    # a crash here is reported by the parent in one line; the child must not print the
    # interpreter's fault dump (PYTHONFAULTHANDLER, python -X faulthandler) on stderr
    faulthandler.disable()
    try:
        outcome = ("ok", target(*args))
    except BaseException as exc:  # noqa: BLE001 -- report anything to the parent
        outcome = ("error", f"{type(exc).__name__}: {exc}".strip())
    with os.fdopen(result_fd, "wb") as out:
        try:
            pickle.dump(outcome, out, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 -- an unpicklable result
            pickle.dump(("error", f"{type(exc).__name__}: {exc}".strip()), out)


def _child_main(result_fd: int) -> None:
    """The fresh interpreter's side: read the call from stdin, run it, report it."""
    target, args = pickle.load(sys.stdin.buffer)
    _report(result_fd, target, args)


class _Forked:
    """A forked child running the call (a process with one thread)."""

    def __init__(self, target, args: tuple, read_fd: int, write_fd: int):
        self.pid = os.fork()
        if self.pid == 0:   # the child: never returns into the caller's code
            try:
                os.close(read_fd)
                os.setsid()
                _report(write_fd, target, args)
            finally:
                os._exit(0)
        self.code = None

    def poll(self):
        if self.code is None:
            pid, status = os.waitpid(self.pid, os.WNOHANG)
            if pid:
                self.code = os.waitstatus_to_exitcode(status)
        return self.code

    def wait(self) -> int:
        if self.code is None:
            self.code = os.waitstatus_to_exitcode(os.waitpid(self.pid, 0)[1])
        return self.code

    def kill(self) -> None:
        if self.poll() is None:
            os.kill(self.pid, signal.SIGKILL)
            self.wait()

    def close(self) -> None:
        self.kill()


class _Spawned:
    """A fresh interpreter running the call (a process with other threads)."""

    def __init__(self, target, args: tuple, write_fd: int):
        payload = pickle.dumps(list(sys.path)) + pickle.dumps(
            (target, args), protocol=pickle.HIGHEST_PROTOCOL)
        self.proc = subprocess.Popen([sys.executable, "-c", _BOOTSTRAP, str(write_fd)],
                                     stdin=subprocess.PIPE, pass_fds=(write_fd,),
                                     close_fds=True, start_new_session=True)
        # the call goes in from a thread: a child that never reads it (stuck while
        # starting) must not hold the caller past the timeout
        self.feeder = threading.Thread(target=_feed, args=(self.proc.stdin, payload),
                                       daemon=True)
        self.feeder.start()

    def poll(self):
        return self.proc.poll()

    def wait(self) -> int:
        return self.proc.wait()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def close(self) -> None:
        self.kill()
        self.feeder.join()   # done: the child read its call, or is gone


def _feed(pipe, payload: bytes) -> None:
    try:
        with pipe:
            pipe.write(payload)
    except (BrokenPipeError, ValueError):   # the child died (or was killed) before reading
        pass


def _read_until(fd: int, deadline: float) -> tuple[bytes, bool]:
    """Everything ``fd`` gives until its end (True) or ``deadline`` (False)."""
    chunks = []
    with selectors.DefaultSelector() as sel:
        sel.register(fd, selectors.EVENT_READ)
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not sel.select(left):
                return b"".join(chunks), False
            data = os.read(fd, 1 << 20)
            if not data:
                return b"".join(chunks), True
            chunks.append(data)


def run_contained(target, args: tuple, timeout: float, what: str, *, tool: str,
                  error: type = BakeError, crash_hint: str | None = None,
                  timeout_hint: str | None = None):
    """``target(*args)`` in a child process; its return value, or ``error`` on a crash,
    an exit without a result, an exception (one line) or a timeout (``timeout`` in
    seconds, counted from the child's start, a fresh interpreter's imports included)."""
    read_fd, write_fd = os.pipe()
    try:
        if hasattr(os, "fork") and threading.active_count() == 1:
            child = _Forked(target, args, read_fd, write_fd)
        else:
            child = _Spawned(target, args, write_fd)
    except BaseException:
        os.close(read_fd)
        os.close(write_fd)
        raise
    os.close(write_fd)
    deadline = time.monotonic() + timeout
    try:
        data, ended = _read_until(read_fd, deadline)
        if not ended:
            child.kill()
            raise error(f"{tool} did not finish {what} in {timeout:g} s", hint=timeout_hint)
        code = child.wait()
    finally:
        os.close(read_fd)
        child.close()   # interrupted: the child goes with the caller's run
    try:
        status, value = pickle.loads(data)
    except Exception:  # noqa: BLE001 -- no (or a torn) result: the child died
        raise error(f"{tool} crashed while {what} (exit code {code})",
                    hint=crash_hint) from None
    if status != "ok":
        raise error(f"{tool} failed while {what}: {value}",
                    hint=crash_hint or "rerun with --verbose for details")
    return value
