"""``bakery worker status|start|stop``: ask the resident worker of this install about itself,
start it, or stop it. Standard library only."""

from __future__ import annotations

import _socket as socket
import time

from bakery.worker import client, identity, protocol

#: Seconds ``bakery worker start`` waits for a new worker to answer (its imports).
START_WAIT_S = 120.0


def _ask(message: dict) -> dict | None:
    """The worker's answer to ``message``, or None when no worker answers."""
    try:
        base = identity.private_folder(identity.folder(), create=False)
    except (OSError, identity.FolderNotPrivate):
        return None
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(client.ANSWER_S)
    try:
        sock.connect(identity.socket_path(base))
        protocol.send(sock, message)
        return protocol.Reader(sock).next()
    except (OSError, protocol.ProtocolError):
        return None
    finally:
        sock.close()


def status() -> dict:
    """The worker's state (``running`` False when none answers), with its socket's path and
    whether it serves this very install and code (``current``)."""
    answer = _ask({"op": "status"})
    path = identity.socket_path()
    if answer is None:
        return {"running": False, "socket": path}
    answer["running"] = True
    answer["current"] = answer.pop("identity", None) == identity.identity()
    return answer


def stop() -> dict:
    """Stop the worker (the commands it runs finish); ``stopped`` False when none ran."""
    answer = _ask({"op": "stop"})
    return {"stopped": answer is not None, "pid": (answer or {}).get("pid"),
            "socket": identity.socket_path()}


def start(wait_s: float = START_WAIT_S) -> dict:
    """Start the worker unless one answers, and wait until it does: its :func:`status`.
    :class:`~bakery.worker.identity.FolderNotPrivate` when its folder is not private; a
    :class:`~bakery.errors.UsageError` when ``BAKERY_WORKER_IDLE`` is 0, a
    :class:`~bakery.errors.BakeryError` when the worker exits before it answers."""
    import os

    from bakery.errors import BakeryError, UsageError

    path = identity.socket_path(identity.private_folder(identity.folder()))
    if client.idle_seconds(os.environ.get("BAKERY_WORKER_IDLE")) == 0:
        raise UsageError("BAKERY_WORKER_IDLE is 0: a worker would exit as soon as it started",
                         hint="unset it, or give it seconds (600, 10m)")
    found = status()
    if found["running"] and found["current"]:
        return found
    if found["running"]:
        stop()
        time.sleep(0.05)
    process = client.start_worker(path, wait_free=True, retry=True)
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        found = status()
        if found["running"]:
            return found
        if process is not None and process.poll() is not None:
            try:
                with open(client.log_path(path), errors="replace") as log:
                    last = (log.read().strip().splitlines() or [""])[-1]
            except OSError:
                last = ""
            raise BakeryError(f"the worker exited as it started ({last or 'no message'}); "
                              f"its log: {client.log_path(path)}")
        time.sleep(0.05)
    return found
