"""The resident worker process: ``python -m bakery.worker.server SOCKET``.

Started in the background by the first command that finds none
(:func:`bakery.worker.client.start_worker`), in a session of its own. It imports what
commands use, listens on ``SOCKET`` (in a folder of mode 0700), and forks one child per
request; :mod:`bakery.worker` describes the whole arrangement.
"""

from __future__ import annotations

import collections
import fcntl
import io
import marshal
import os
import pickle
import select
import signal
import socket
import struct
import sys
import time

from bakery import _startup, clock
from bakery.worker import client, identity, protocol

#: Seconds a client has to send its request once connected.
REQUEST_S = 5.0

#: Seconds between the frames a command waiting for a free core receives (its client takes
#: :data:`~bakery.worker.client.ANSWER_S` without one for a worker that hangs).
BEAT_S = 1.0

#: The signals a client forwards to its command.
FORWARDED = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

#: Modules every command needs or most bakes use: imported once, before the first request.
PRELOAD = ("numpy", "click", "yaml", "OpenImageIO", "numba", "scipy.ndimage", "trimesh",
           "PIL.Image", "fpng", "isal.isal_zlib", "zstandard", "etcpak", "texture2ddecoder",
           "xatlas", "embreex.rtcore_scene")

#: bakery's modules that are not imported: the worker itself, benchmarks and test helpers.
NOT_PRELOADED = ("bakery.worker", "bakery.bench", "bakery.pytest_plugin",
                 "bakery.registry.docs", "bakery.__main__")


def preload() -> None:
    """Import the packages and every bakery module commands use (a missing optional package
    is skipped: its command imports it, or fails, as in its own process)."""
    import importlib
    import pkgutil

    import bakery

    for name in PRELOAD:
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001, S112 -- an optional package: the command decides
            continue
    for module in pkgutil.walk_packages(bakery.__path__, "bakery."):
        if module.name.startswith(NOT_PRELOADED):
            continue
        try:
            importlib.import_module(module.name)
        except Exception:  # noqa: BLE001, S112 -- as in its own process, at its command
            continue


def kernel_signatures() -> dict[tuple[str, str], set]:
    """The numba kernels bakery's imported modules hold, by the module and name that define
    them, with the argument types each has been compiled (or loaded from numba's cache)
    for."""
    if "numba" not in sys.modules:
        return {}
    from numba.core.dispatcher import Dispatcher

    found = {}
    for name, module in list(sys.modules.items()):
        if not name.startswith("bakery.") or module is None:
            continue
        for value in list(vars(module).values()):
            if isinstance(value, Dispatcher):   # named where it is defined, not where held
                key = (value.py_func.__module__, value.py_func.__name__)
                found[key] = set(value.signatures)
    return found


def load_kernel(module: str, name: str, signature) -> bool:
    """Load one kernel for ``signature`` (from numba's cache when it holds it); False when it
    cannot be loaded here (a ``parallel=True`` kernel: the worker forks)."""
    import importlib

    dispatcher = getattr(importlib.import_module(module), name, None)
    if (not hasattr(dispatcher, "compile") or dispatcher.targetoptions.get("parallel")
            or signature in dispatcher.signatures):
        return False
    dispatcher.compile(signature)
    return True


def _peer_uid(conn: socket.socket) -> int:
    creds = conn.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED, struct.calcsize("3i"))
    return struct.unpack("3i", creds)[1]


def _rss_kib() -> int | None:
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


class Worker:
    """The accept loop: requests in, one forked child per command, kernels learned."""

    def __init__(self, path: str):
        self.path = path
        self.identity = identity.identity()
        self.idle_s = client.idle_seconds(os.environ.get("BAKERY_WORKER_IDLE"))
        self.jobs = max(1, os.cpu_count() or 1)
        self.started = time.time()
        self.served = 0
        self.kernels_loaded = 0
        self.children: dict[int, int] = {}          # pid -> read end of its report pipe
        self.queue: collections.deque = collections.deque()   # (conn, request, fds)
        self.to_learn: collections.deque = collections.deque()
        self.last_activity = time.monotonic()
        self.listener: socket.socket | None = None
        self.wake_r, self.wake_w = os.pipe()
        self.stop_requested = False
        self.last_beat = time.monotonic()
        self.known: dict[tuple[str, str], set] = {}

    # ------------------------------------------------------------------ lifetime
    def listen(self) -> bool:
        """Bind the socket (replacing a stale one); False when another worker answers on
        it."""
        probe = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            probe.connect(self.path)
        except OSError:
            pass
        else:
            return False
        finally:
            probe.close()
        staging = f"{self.path}.{os.getpid()}"
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        mask = os.umask(0o177)
        try:
            listener.bind(staging)
        finally:
            os.umask(mask)
        try:
            listener.listen(64)
            os.rename(staging, self.path)
        except OSError:   # the socket's path is a folder, say: no staging socket left behind
            listener.close()
            os.unlink(staging)
            raise
        self.listener = listener
        self.inode = os.stat(self.path).st_ino
        return True

    def release(self) -> None:
        """Stop listening and remove the socket, if it is still this worker's."""
        if self.listener is None:
            return
        try:
            if os.stat(self.path).st_ino == self.inode:
                os.unlink(self.path)
        except OSError:
            pass
        self.listener.close()
        self.listener = None

    def run(self) -> None:
        self.settle()
        try:
            self.serve()
        finally:   # an error of the loop itself leaves no socket that nobody answers
            self.release()

    def serve(self) -> None:
        for fd in (self.wake_r, self.wake_w):
            os.set_blocking(fd, False)
        signal.set_wakeup_fd(self.wake_w)
        signal.signal(signal.SIGCHLD, lambda *_: None)
        signal.signal(signal.SIGTERM, self.terminated)
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGHUP, signal.SIG_IGN)
        while self.listener is not None or self.children:
            if self.stop_requested:
                self.release()
            self.reap()
            while self.queue and len(self.children) < self.jobs and self.listener is not None:
                conn, request, fds = self.queue.popleft()
                if _client_left(conn):   # it stopped waiting (a worker that hung meanwhile)
                    _close_all(fds)
                    conn.close()
                else:
                    self.start(conn, request, fds)
            if self.listener is None:   # stopping: the running children finish on their own
                break
            waiting = [self.listener, self.wake_r] + [conn for conn, _, _ in self.queue]
            timeout = self.timeout()
            ready, _, _ = select.select(waiting, [], [], timeout)
            self.beat()
            if not ready:
                if self.to_learn and not self.queue:
                    self.learn_one()
                elif not self.children and not self.queue and self.idle_over():
                    self.release()
                continue
            if self.wake_r in ready:
                try:
                    while os.read(self.wake_r, 512):
                        pass
                except BlockingIOError:
                    pass
            if self.listener is not None and self.listener in ready:
                self.accept()
            for conn, request, fds in list(self.queue):
                if conn in ready:   # a waiting client went away (its only frame was read)
                    self.queue.remove((conn, request, fds))
                    _close_all(fds)
                    conn.close()

    def terminated(self, _signum, _frame) -> None:
        """SIGTERM: stop serving (the wake-up pipe ends the wait; the loop releases)."""
        self.stop_requested = True

    def timeout(self) -> float | None:
        if self.to_learn and not self.queue:
            return 0.0
        if self.queue:
            return max(0.0, self.last_beat + BEAT_S - time.monotonic())
        if self.children or self.idle_s == float("inf"):
            return None
        return max(0.0, self.last_activity + self.idle_s - time.monotonic())

    def beat(self) -> None:
        """Tell the commands waiting for a free core, every :data:`BEAT_S`, that the worker
        is alive (without a frame for a while, a client runs its command itself)."""
        now = time.monotonic()
        if now < self.last_beat + BEAT_S:
            return
        self.last_beat = now
        for place, entry in enumerate(list(self.queue)):
            frame = _BEAT_FRAMES[min(place, len(_BEAT_FRAMES) - 1)]
            try:
                sent = entry[0].send(frame, socket.MSG_DONTWAIT)
            except BlockingIOError:   # a full buffer (a stopped client): no beat this time
                continue
            except OSError:
                sent = 0
            if sent != len(frame):   # gone, or half a frame: that client runs it itself
                self.queue.remove(entry)
                _close_all(entry[2])
                entry[0].close()

    def idle_over(self) -> bool:
        return time.monotonic() >= self.last_activity + self.idle_s

    # ------------------------------------------------------------------ requests
    def accept(self) -> None:
        try:
            conn, _ = self.listener.accept()
        except OSError:
            return
        reader = protocol.Reader(conn)
        try:
            if _peer_uid(conn) != os.getuid():
                conn.close()
                return
            conn.settimeout(REQUEST_S)
            request = reader.next()
        except (OSError, protocol.ProtocolError):
            _close_all(reader.fds)   # descriptors of a request cut short
            conn.close()
            return
        fds = reader.fds
        op = request.get("op")
        try:
            if op == "status":
                protocol.send(conn, self.status())
            elif op == "stop":
                protocol.send(conn, {"stopping": True, "pid": os.getpid()})
                self.release()
            elif op == "run" and request.get("identity") != self.identity:
                protocol.send(conn, {"accepted": False, "reason": "identity"})
                self.release()   # another install or code: the client starts its own
            elif op == "run":   # a command (not a status) keeps the worker from idling out
                self.last_activity = time.monotonic()
                protocol.send(conn, {"accepted": True})
                conn.settimeout(None)
                self.queue.append((conn, request, fds))
                return
        except OSError:
            pass
        _close_all(fds)
        conn.close()

    def status(self) -> dict:
        return {"pid": os.getpid(), "socket": self.path, "version": self.identity["version"],
                "started": self.started, "served": self.served,
                "busy": len(self.children), "waiting": len(self.queue),
                "jobs": self.jobs, "idle_s": self.idle_s, "kernels": self.kernels_loaded,
                "rss_kib": _rss_kib(), "identity": self.identity}

    def start(self, conn: socket.socket, request: dict, fds: list[int]) -> None:
        report_r, report_w = os.pipe()
        pid = os.fork()
        if pid == 0:   # the child: never returns
            os.close(report_r)
            _child(conn, request, fds, report_w, self)
        os.close(report_w)
        _close_all(fds)
        conn.close()
        self.children[pid] = report_r
        self.served += 1

    def reap(self) -> None:
        while self.children:
            try:
                pid, _status = os.waitpid(-1, os.WNOHANG)
            except ChildProcessError:
                self.children.clear()
                return
            if pid == 0:
                return
            self.last_activity = time.monotonic()   # idle time counts from a command's end
            report = self.children.pop(pid, None)
            if report is not None:
                self.read_report(report)

    def read_report(self, fd: int) -> None:
        """Learn the kernels an ended child reports on ``fd``: what its pipe holds, never
        waited for (a process the command forked may hold the pipe open after its end)."""
        data = b""
        os.set_blocking(fd, False)
        try:
            while chunk := os.read(fd, 65536):
                data += chunk
        except OSError:   # BlockingIOError: all there is
            pass
        os.close(fd)
        try:
            learned = pickle.loads(data) if data else []
        except Exception:  # noqa: BLE001 -- a child that died mid-report: nothing learned
            learned = []
        self.to_learn.extend(learned)

    def learn_one(self) -> None:
        module, name, signature = self.to_learn.popleft()
        try:
            if load_kernel(module, name, signature):
                self.kernels_loaded += 1
        except Exception as exc:  # noqa: BLE001 -- the children load it themselves
            print(f"bakery worker: {module}.{name}{signature}: {exc}", flush=True)
        if not self.to_learn:
            self.settle()

    def settle(self) -> None:
        """Take stock of the kernels held and freeze what the worker holds out of the
        garbage collector's reach: a child's collections then never walk (and so never
        copy) the pages of the worker's objects, which it shares until it writes them."""
        import gc

        self.known = kernel_signatures()
        gc.collect()
        gc.freeze()


def _close_all(fds: list[int]) -> None:
    for fd in fds:
        try:
            os.close(fd)
        except OSError:
            pass


def _frame(message: dict) -> bytes:
    data = marshal.dumps(message)
    return len(data).to_bytes(4, "big") + data


#: The frames :meth:`Worker.beat` sends: a command's place in the queue (the last: further).
_BEAT_FRAMES = [_frame({"waiting": place}) for place in range(8)]


def _client_left(conn: socket.socket) -> bool:
    """Whether the client at the other end of ``conn`` closed it."""
    try:
        return conn.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT) == b""
    except BlockingIOError:
        return False
    except OSError:
        return True


def _text_stream(fd: int, mode: str, text: list) -> io.TextIOWrapper:
    """A text stream on ``fd`` made as the interpreter makes its standard streams (its
    encoding, error handler and ``write_through`` are the client's, ``text``)."""
    encoding, errors, write_through = (list(text) + [None, None, False])[:3]
    buffering = 0 if write_through and mode == "w" else -1
    binary = open(fd, mode + "b", buffering=buffering, closefd=False)  # noqa: SIM115
    interactive = os.isatty(fd)
    return io.TextIOWrapper(binary, encoding=encoding or "utf-8", errors=errors or "strict",
                            newline="\n", line_buffering=not write_through and (interactive
                                                                                 or fd == 2),
                            write_through=bool(write_through))


class _Fallback(Exception):
    """The child cannot run the command as the client's own process would (a working
    folder it cannot enter): the client runs it itself."""


def _child(conn: socket.socket, request: dict, fds: list[int], report_w: int,
           worker: Worker) -> None:
    """Run one command as its own process would, then report its exit code to the client
    and the kernels it loaded to the worker."""
    code = 1
    try:
        worker.listener.close()
        signal.set_wakeup_fd(-1)
        os.close(worker.wake_r)
        os.close(worker.wake_w)
        for other in list(worker.children.values()):
            os.close(other)
        for queued, _, queued_fds in worker.queue:
            queued.close()
            _close_all(queued_fds)
        # as the command's own process while it starts: a signal ends it with one line
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, _startup._interrupted)
        for signum in (signal.SIGCHLD, signal.SIGHUP):
            signal.signal(signum, signal.SIG_DFL)
        try:
            argv = _take_over(request, fds)
        except (_Fallback, OSError) as exc:
            code = 0
            _tell(conn, {"fallback": str(exc)})
            return
        before = worker.known   # the worker's own kernels: no scan of its modules here
        if not _tell(conn, {"pid": os.getpid()}):
            code = 0   # the client left: nothing to run, nobody to tell
            return
        code = _run_command(argv, conn)
        signal.pthread_sigmask(signal.SIG_BLOCK, (*FORWARDED, signal.SIGIO))  # it is over
        for stream in (sys.stdout, sys.stderr):
            try:
                if stream is not None:
                    stream.flush()
            except (OSError, ValueError):
                pass
        learned = [(module, name, signature)
                   for (module, name), signatures in kernel_signatures().items()
                   for signature in signatures - before.get((module, name), set())]
        try:   # a pipe's buffer (64 KiB) holds it; more is not learned, never waited for
            os.set_blocking(report_w, False)
            os.write(report_w, pickle.dumps(learned))
        except Exception:  # noqa: BLE001, S110 -- a type that does not pickle: not learned
            pass
        _tell(conn, {"exit": code})
    except SystemExit as exc:   # a signal sent to it before it told its client its pid
        code = exc.code
    except BaseException:  # noqa: BLE001 -- nothing of a child may reach the accept loop
        import traceback

        traceback.print_exc()
    finally:
        os._exit(code if isinstance(code, int) else 1)


def _take_over(request: dict, fds: list[int]) -> list[str]:
    """Become the client's process: its standard streams (a stream it had closed stays
    closed, ``None`` in :mod:`sys`), working folder, environment and umask; its
    arguments."""
    present = list(request.get("stdio") or [False, False, False])
    text = request.get("text") or [[None, None]] * 3
    received = iter(fds)
    for target in (0, 1, 2):
        if present[target]:
            source = next(received)
            os.dup2(source, target)
            os.close(source)
        else:
            try:
                os.close(target)
            except OSError:
                pass
    sys.stdin = sys.__stdin__ = _text_stream(0, "r", text[0]) if present[0] else None
    sys.stdout = sys.__stdout__ = _text_stream(1, "w", text[1]) if present[1] else None
    sys.stderr = sys.__stderr__ = _text_stream(2, "w", text[2]) if present[2] else None
    os.chdir(request["cwd"])
    here = os.stat(".")
    if request.get("cwd_id") not in (None, [here.st_dev, here.st_ino]):
        raise _Fallback(f"{request['cwd']} is another folder here")
    os.environ.clear()
    os.environ.update(request["env"])
    os.umask(int(request["umask"]))
    argv = list(request["argv"])
    sys.argv = ["bakery", *argv]
    clock.set_command_started(request.get("started"))
    return argv


def _tell(conn: socket.socket, message: dict) -> bool:
    """Send ``message`` to the client; False when it has gone."""
    try:
        protocol.send(conn, message)
    except OSError:
        return False
    return True


def _run_command(argv: list[str], conn: socket.socket) -> int:
    """``bakery ARGV`` in this process: its exit code (a signal before the command's own
    handlers were installed: 130 or 143, as while a process starts)."""
    try:
        _stop_when_client_leaves(conn)
        from bakery.cli import main

        main(argv)
    except SystemExit as exc:
        if exc.code is None:
            return 0
        if isinstance(exc.code, int):
            return exc.code
        if sys.stderr is not None:
            sys.stderr.write(f"{exc.code}\n")
        return 1
    return 0


def _stop_when_client_leaves(conn: socket.socket) -> None:
    """A client that goes away (killed, its terminal closed) stops its command as a SIGTERM
    would, silently (nobody reads its messages any more): the connection's end raises
    SIGIO, whose handler sends this process SIGTERM."""
    def gone(_signum, _frame):
        try:
            data = conn.recv(1, socket.MSG_PEEK | socket.MSG_DONTWAIT)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            data = b""
        if not data:
            signal.signal(signal.SIGIO, signal.SIG_IGN)
            null = os.open(os.devnull, os.O_WRONLY)
            for fd in (1, 2):
                if fd != null:
                    os.dup2(null, fd)
            if null > 2:
                os.close(null)
            os.kill(os.getpid(), signal.SIGTERM)

    signal.signal(signal.SIGIO, gone)
    fd = conn.fileno()
    fcntl.fcntl(fd, fcntl.F_SETOWN, os.getpid())
    fcntl.fcntl(fd, fcntl.F_SETFL, fcntl.fcntl(fd, fcntl.F_GETFL) | os.O_ASYNC)
    gone(signal.SIGIO, None)   # a client gone before SIGIO was armed raises none


def main(argv: list[str] | None = None) -> None:
    """Serve on the socket given as the only argument until idle, stopped or replaced."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        sys.stderr.write("usage: python -m bakery.worker.server SOCKET\n")
        sys.exit(2)
    path = os.path.abspath(args[0])
    lock = path + ".starting"
    try:
        identity.private_folder(os.path.dirname(path), create=False)
        preload()
        worker = Worker(path)
        listening = worker.listen()
    except BaseException:   # the lock stays: commands try again after STARTING_S, not each
        try:
            with open(lock, "wb") as marks:
                marks.write(client.FAILED)
        except OSError:
            pass
        raise
    try:
        os.unlink(lock)
    except OSError:
        pass
    if not listening:
        return
    print(f"bakery worker {os.getpid()} serving on {path} (idle exit after "
          f"{worker.idle_s:g} s)", flush=True)
    worker.run()


if __name__ == "__main__":
    main()
