"""The ``bakery`` command's entry point: hand the command to the resident worker, or run it
in this process.

Standard library only until the command runs in process, and of it the C modules the
interpreter holds (``_socket``, ``_signal``, ``marshal``: not ``socket``, ``signal`` or
``json``, whose imports cost more than the rest of the hand-over): a command the worker serves
costs this process an interpreter start and a socket, not numpy, OpenImageIO or numba.
:mod:`bakery.worker` describes the whole arrangement.
"""

from __future__ import annotations

import bakery._startup  # noqa: F401 -- first: a Ctrl-C while starting exits 130

# isort: split
import _signal as signal
import _socket as socket
import os
import sys
import time

from bakery import clock
from bakery.worker import identity, protocol

#: Seconds the worker has to accept a request before the command runs in process instead.
ANSWER_S = 10.0

#: Seconds a start of the worker may take before another command may start one again.
STARTING_S = 120.0

#: Seconds without a request after which the worker exits, unless ``BAKERY_WORKER_IDLE``
#: says otherwise.
DEFAULT_IDLE_S = 600.0

#: Idle times beyond this many seconds (about 30 years) mean the worker never idles out.
NEVER_S = 1e9

#: What a worker that failed to start writes into its ``.starting`` lock.
FAILED = b"failed"

#: Values of ``BAKERY_WORKER`` that run every command in its own process.
OFF_VALUES = ("off", "0", "no", "false")

#: Commands that always run in the command's own process: the worker's own, and the
#: benchmarks (they time start-up and kernel loading themselves).
IN_PROCESS = ("worker", "bench")

#: The signals a client forwards to the command running in the worker.
FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)


def enabled() -> bool:
    """Whether commands go to the resident worker: ``BAKERY_WORKER`` is not ``off``, and the
    system can pass open files over a socket, tell a peer's user and fork (Linux)."""
    return (os.environ.get("BAKERY_WORKER", "").strip().lower() not in OFF_VALUES
            and hasattr(socket, "SO_PEERCRED") and hasattr(socket, "AF_UNIX")
            and hasattr(os, "fork"))


def idle_seconds(text: str | None) -> float:
    """``BAKERY_WORKER_IDLE``: seconds (``600``), or with a unit (``90s``, ``10m``, ``1h``);
    ``inf`` or more than :data:`NEVER_S`: infinity (never); empty, negative or unreadable:
    :data:`DEFAULT_IDLE_S`. Zero: a worker would exit as soon as it started, so none is."""
    text = (text or "").strip().lower()
    scale = {"s": 1.0, "m": 60.0, "h": 3600.0}.get(text[-1:], None)
    try:
        value = float(text[:-1] if scale else text) * (scale or 1.0)
    except ValueError:
        return DEFAULT_IDLE_S
    if not value >= 0:   # negative, or not a number
        return DEFAULT_IDLE_S
    return float("inf") if value > NEVER_S else value


def _command_name(args: list[str]) -> str | None:
    """The first word of ``args`` that is not an option (nor ``--max-samples``' value)."""
    skip = False
    for arg in args:
        if skip:
            skip = False
        elif arg == "--max-samples":
            skip = True
        elif not arg.startswith("-"):
            return arg
    return None


def main(argv: list[str] | None = None) -> None:
    """Run ``bakery ARGS``: through the worker when one serves this install, else in this
    process (starting a worker in the background for the commands that follow)."""
    args = list(sys.argv[1:] if argv is None else argv)
    code = None
    if enabled() and _command_name(args) not in IN_PROCESS:
        code = run_in_worker(args)
    if code is None:
        from bakery.cli import main as run_here

        clock.set_command_started(clock.process_started())   # its report's start-up
        run_here(args)   # exits
    sys.exit(code)


def _connect(path: str):
    """A socket connected to ``path`` (answers awaited :data:`ANSWER_S`), or None."""
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.settimeout(ANSWER_S)
    try:
        sock.connect(path)
    except OSError:
        sock.close()
        return None
    return sock


def _stdio() -> tuple[list[int], list[bool], list[list[str | None]]]:
    """The standard descriptors that are open, which of 0, 1, 2 they are, and each text
    stream's encoding, error handler and ``write_through`` (``python -u``): the child's
    streams are made alike."""
    fds, present, text = [], [], []
    for fd, stream in ((0, sys.stdin), (1, sys.stdout), (2, sys.stderr)):
        try:   # None: closed when the interpreter started (fd may be another file since)
            os.fstat(fd)
            is_open = stream is not None
        except OSError:
            is_open = False
        present.append(is_open)
        if is_open:
            fds.append(fd)
        text.append([getattr(stream, "encoding", None), getattr(stream, "errors", None),
                     getattr(stream, "write_through", False)])
    return fds, present, text


def run_in_worker(args: list[str]) -> int | None:
    """The exit code of ``bakery ARGS`` run by the worker, or None when the worker cannot
    serve it (none runs, it does not answer, refuses or dies first): then the caller runs
    the command itself. Signals that arrive meanwhile are forwarded to the command."""
    try:
        base = identity.private_folder(identity.folder())
    except identity.FolderNotPrivate as exc:
        sys.stderr.write(f"bakery: warning: the resident worker is not used: {exc}\n"
                         f"  hint: {exc.hint}\n")
        return None
    except OSError:
        return None
    try:   # a working folder that was removed: only this process can still work in it
        cwd = os.getcwd()
        here = os.stat(".")
    except OSError:
        return None
    path = identity.socket_path(base)
    sock = _connect(path)
    if sock is None:
        start_worker(path)
        return None
    try:
        fds, present, text = _stdio()
        request = {"op": "run", "identity": identity.identity(), "argv": args,
                   "started": clock.process_started(),
                   "cwd": cwd, "cwd_id": [here.st_dev, here.st_ino],
                   "env": dict(os.environ), "umask": _umask(),
                   "stdio": present, "text": text}
        try:
            protocol.send(sock, request, fds)
            reader = protocol.Reader(sock)
            answer = reader.next()
        except (OSError, protocol.ProtocolError):
            return None
        if not answer.get("accepted"):
            if answer.get("reason") == "identity":   # that worker now exits: start ours
                start_worker(path, wait_free=True)
            return None
        return _follow(reader)
    finally:
        sock.close()


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _follow(reader: protocol.Reader) -> int | None:
    """Wait for the command's end, forwarding signals to it; None when the worker died
    before the command finished (no signal of ours stopped it), when its child could not
    take the command over, or when a command waiting for a free core hears nothing from the
    worker for :data:`ANSWER_S` (the worker hangs; it sends a frame every second)."""
    child = {"pid": None, "signal": None}

    def forward(signum, _frame):
        child["signal"] = signum
        if child["pid"] is None:   # still waiting for a free core: nothing started
            if signum == signal.SIGHUP:
                _die_of(signum)
            sys.stderr.write("bakery: " + ("interrupted" if signum == signal.SIGINT
                                           else "terminated") + " while starting\n")
            raise SystemExit(128 + signum)
        try:
            os.kill(child["pid"], signum)
        except OSError:
            pass

    for signum in FORWARDED:
        if signal.getsignal(signum) != signal.SIG_IGN:
            signal.signal(signum, forward)
    reader.sock.settimeout(ANSWER_S)   # until the command runs: the worker's frames
    while True:
        try:
            message = reader.next()
        except (OSError, protocol.ProtocolError):
            if child["signal"] is not None:
                if child["signal"] == signal.SIGHUP:   # the child died of it, as this would
                    _die_of(signal.SIGHUP)
                return 128 + child["signal"]
            if child["pid"] is not None:
                sys.stderr.write("bakery: warning: the resident worker stopped before the "
                                 "command finished; running it in this process\n")
            return None
        if "pid" in message:
            child["pid"] = int(message["pid"])
            reader.sock.settimeout(None)   # the command runs: as long as it takes
        elif "exit" in message:
            return int(message["exit"])
        elif "fallback" in message:   # the child could not take over (a folder it cannot enter)
            return None


def _die_of(signum: int) -> None:
    """End this process by ``signum`` with its default action, as a command in its own
    process ends on a signal it does not handle (SIGHUP)."""
    signal.signal(signum, signal.SIG_DFL)
    os.kill(os.getpid(), signum)
    raise SystemExit(128 + signum)   # not reached: the default action ends the process


def start_worker(path: str, wait_free: bool = False, retry: bool = False):
    """Start a worker for ``path`` in the background, unless another command is starting
    one (or did within :data:`STARTING_S` and failed: ``retry`` starts one all the same),
    or ``BAKERY_WORKER_IDLE`` is 0 (it would exit at once): its process (a
    :class:`subprocess.Popen`), or None. ``wait_free``: first give a replaced worker a
    moment to free the socket."""
    if idle_seconds(os.environ.get("BAKERY_WORKER_IDLE")) == 0:
        return None
    import subprocess

    lock = path + ".starting"
    try:
        age = time.time() - os.stat(lock).st_mtime
    except OSError:
        age = None
    if age is not None:
        if age < STARTING_S and not (retry and _failed(lock)):
            return None
        try:
            os.unlink(lock)
        except OSError:
            return None
    try:
        os.close(os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600))
    except OSError:
        return None
    if wait_free:
        for _ in range(50):
            if not os.path.exists(path):
                break
            time.sleep(0.01)
    try:
        with open(log_path(path), "wb") as out:
            return subprocess.Popen([sys.executable, "-m", "bakery.worker.server", path],
                                    stdin=subprocess.DEVNULL, stdout=out,
                                    stderr=subprocess.STDOUT, cwd=os.path.dirname(path),
                                    start_new_session=True)
    except OSError:
        os.unlink(lock)
        return None


def _failed(lock: str) -> bool:
    """Whether the start that made ``lock`` failed (the worker marks it so)."""
    try:
        with open(lock, "rb") as marks:
            return marks.read(6) == FAILED
    except OSError:
        return False


def log_path(path: str) -> str:
    """The log of the worker on socket ``path`` (what it printed, a failed start's
    traceback)."""
    return path[:-len(".sock")] + ".log"
