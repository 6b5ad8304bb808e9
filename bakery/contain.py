"""Native steps that can kill the interpreter, run in a forked child.

xatlas can segfault on some meshes; libjpeg calls ``exit()`` when its output
fails (a full disk). :func:`run_contained` runs such a step in a forked
child process with a timeout: a crash, an exit or a timeout becomes a
:class:`~bakery.errors.BakeryError` naming what was being done, and the
parent carries on (its cleanup code runs: temporary files go).
"""

from __future__ import annotations

import multiprocessing as mp

from bakery.errors import BakeError


def _child(conn, target, args) -> None:
    import faulthandler

    # a crash here is reported by the parent in one line; the child must not print the
    # interpreter's fault dump (inherited from pytest or python -X faulthandler) on stderr
    faulthandler.disable()
    try:
        conn.send(("ok", target(*args)))
    except BaseException as exc:  # noqa: BLE001 -- report anything to the parent
        conn.send(("error", f"{type(exc).__name__}: {exc}".strip()))
    finally:
        conn.close()


def run_contained(target, args: tuple, timeout: float, what: str, *, tool: str,
                  error: type = BakeError, crash_hint: str | None = None,
                  timeout_hint: str | None = None):
    """``target(*args)`` in a forked child; its return value, or ``error`` on a crash,
    an exit without a result, an exception (one line) or a timeout."""
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else mp.get_context()
    parent, child = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(child, target, args), daemon=True)
    proc.start()
    child.close()
    try:
        if not parent.poll(timeout):
            proc.kill()
            proc.join()
            raise error(f"{tool} did not finish {what} in {timeout:g} s", hint=timeout_hint)
        try:
            status, payload = parent.recv()
        except EOFError:
            proc.join()
            raise error(f"{tool} crashed while {what} (exit code {proc.exitcode})",
                        hint=crash_hint) from None
    finally:
        parent.close()
    proc.join()
    if status != "ok":
        raise error(f"{tool} failed while {what}: {payload}",
                    hint=crash_hint or "rerun with --verbose for details")
    return payload
