"""Native steps that can kill the interpreter, run in a child interpreter.

xatlas can segfault on some meshes; libjpeg calls ``exit()`` when its output
fails (a full disk). :func:`run_contained` runs such a step in a fresh Python
process (``python -c``) with a timeout: a crash, an exit or a
timeout becomes a :class:`~bakery.errors.BakeryError` naming what was being
done, and the caller carries on (its cleanup code runs: temporary files go).

The child is a plain subprocess, not a :mod:`multiprocessing` child, so the same
mechanism works in every process bakery bakes in: the CLI, a ``-j`` worker, and a
daemonic Dask worker (which :mod:`multiprocessing` forbids to have children).
It reads the caller's ``sys.path``, then ``(target, args)``, pickled on its standard
input, and pickles ``("ok", value)`` or ``("error", text)`` onto a pipe of its own
(its standard output and error are the caller's, for what native code prints).
``target`` must therefore be importable by name (a module-level function). The child runs
in a session of its own, so a Ctrl-C at the terminal reaches only the caller, which kills
the child as it stops.
"""

from __future__ import annotations

import os
import pickle
import selectors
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


def _child_main(result_fd: int) -> None:
    """The child's side: read the call from stdin, run it, pickle its outcome onto
    ``result_fd``."""
    import faulthandler

    # a crash here is reported by the parent in one line; the child must not print the
    # interpreter's fault dump (PYTHONFAULTHANDLER, python -X faulthandler) on stderr
    faulthandler.disable()
    try:
        target, args = pickle.load(sys.stdin.buffer)
        outcome = ("ok", target(*args))
    except BaseException as exc:  # noqa: BLE001 -- report anything to the parent
        outcome = ("error", f"{type(exc).__name__}: {exc}".strip())
    with os.fdopen(result_fd, "wb") as out:
        try:
            pickle.dump(outcome, out, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # noqa: BLE001 -- an unpicklable result
            pickle.dump(("error", f"{type(exc).__name__}: {exc}".strip()), out)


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
    """``target(*args)`` in a child interpreter; its return value, or ``error`` on a crash,
    an exit without a result, an exception (one line) or a timeout (``timeout`` in
    seconds, counted from the child's start, its imports included)."""
    payload = pickle.dumps(list(sys.path)) + pickle.dumps((target, args),
                                                          protocol=pickle.HIGHEST_PROTOCOL)
    read_fd, write_fd = os.pipe()
    try:
        proc = subprocess.Popen([sys.executable, "-c", _BOOTSTRAP, str(write_fd)],
                                stdin=subprocess.PIPE, pass_fds=(write_fd,),
                                close_fds=True, start_new_session=True)
    except BaseException:
        os.close(read_fd)
        os.close(write_fd)
        raise
    os.close(write_fd)
    deadline = time.monotonic() + timeout
    # the call goes in from a thread: a child that never reads it (stuck while starting)
    # must not hold this one past the timeout
    feeder = threading.Thread(target=_feed, args=(proc.stdin, payload), daemon=True)
    try:
        feeder.start()
        data, ended = _read_until(read_fd, deadline)
        if not ended:
            proc.kill()
            proc.wait()
            raise error(f"{tool} did not finish {what} in {timeout:g} s", hint=timeout_hint)
        code = proc.wait()
    finally:
        os.close(read_fd)
        if proc.poll() is None:   # interrupted: the child goes with the caller's run
            proc.kill()
            proc.wait()
        if feeder.ident is not None:   # done: the child read its call, or is gone
            feeder.join()
    try:
        status, value = pickle.loads(data)
    except Exception:  # noqa: BLE001 -- no (or a torn) result: the child died
        raise error(f"{tool} crashed while {what} (exit code {code})",
                    hint=crash_hint) from None
    if status != "ok":
        raise error(f"{tool} failed while {what}: {value}",
                    hint=crash_hint or "rerun with --verbose for details")
    return value
