"""Progress of long work on a terminal: one-time notices and done/total bars on stderr.

The command line installs a :class:`TerminalProgress` for the length of a command when
stderr is a terminal and the command is not ``-q``; everywhere else (stderr to a file or a
pipe, ``-q``, worker processes, library callers) :func:`current` is the silent
:class:`Progress`, whose tasks do nothing; no progress goes into a ``--report`` file. Bakes ask :func:`current` for a task and
hand its :meth:`Task.advance` to the ops as a plain callback, so ops know no terminal.

Bars are click's :func:`click.progressbar`: click is loaded by every command already and its
bar module adds some 11 ms of imports, where ``rich.progress`` adds 50-70 ms (``python -X
importtime``, 2 loaded cores, 2026-12-17) and would be one more dependency. Neither this
module nor click's bar is imported at ``bakery --help``.
"""

from __future__ import annotations

import sys
import threading
import time
from contextlib import contextmanager

#: The notice before numba compiles the kernels of ``what`` for the first time on a
#: machine (its disk cache holds none of them).
KERNEL_NOTICE = ("compiling the {what} kernels once (about {seconds} on 2 cores); later "
                 "runs load them from the cache")


class Task:
    """Work of a known size; :meth:`advance` by the units done (thread-safe)."""

    def advance(self, done: int = 1) -> None:
        """``done`` more units of the work are finished."""

    def close(self) -> None:
        """The work is over (finished or not)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class Progress:
    """Shows nothing: the progress of every caller but a command on a terminal."""

    shown = False

    def notice(self, line: str) -> None:
        """A one-line notice (``bakery: line``)."""

    def task(self, label: str, total: int) -> Task:
        """A :class:`Task` of ``total`` units named ``label``."""
        return Task()


class _BarTask(Task):
    def __init__(self, label: str, total: int, stream) -> None:
        import click

        self._lock = threading.Lock()
        self._bar = click.progressbar(length=max(int(total), 1), label=f"bakery: {label}",
                                      file=stream, show_eta=True, show_percent=False,
                                      show_pos=True, width=24)
        self._bar.__enter__()

    def advance(self, done: int = 1) -> None:
        with self._lock:
            self._bar.update(done)

    def close(self) -> None:
        with self._lock:
            if self._bar is not None:
                self._bar.__exit__(None, None, None)
                self._bar = None


class TerminalProgress(Progress):
    """Notices and bars on ``stream`` (a terminal)."""

    shown = True

    def __init__(self, stream) -> None:
        self.stream = stream
        self.tasks: list[Task] = []

    def notice(self, line: str) -> None:
        self.stream.write(f"bakery: {line}\n")
        self.stream.flush()

    def task(self, label: str, total: int) -> Task:
        self.tasks.append(_BarTask(label, total, self.stream))
        return self.tasks[-1]

    def close(self) -> None:
        """End the bars still open (work stopped by an error), each on its own line."""
        for t in self.tasks:
            t.close()
        self.tasks = []


_SILENT = Progress()
_current: Progress = _SILENT


def current() -> Progress:
    """The progress of the running command (silent unless the CLI installed one)."""
    return _current


@contextmanager
def shown(on: bool, stream=None):
    """Within: :func:`current` shows progress on ``stream`` (stderr) when ``on`` and the
    stream is a terminal; silent otherwise."""
    global _current
    stream = stream or sys.stderr
    before = _current
    _current = TerminalProgress(stream) if on and stream.isatty() else _SILENT
    try:
        yield _current
    finally:
        if isinstance(_current, TerminalProgress):
            _current.close()
        _current = before


class Batch:
    """Products of a recipe run: how many of ``total`` are done, and an estimate of the time
    left from the mean time per product so far."""

    def __init__(self) -> None:
        self.total = 0
        self.done = 0
        self.start = time.monotonic()

    def planned(self, total: int) -> None:
        self.total, self.done, self.start = total, 0, time.monotonic()

    def finished(self) -> None:
        """One more of the products to bake is done (baked, fetched, failed or skipped)."""
        self.done = min(self.done + 1, self.total)

    def status(self) -> str:
        """``[done/total]``, and ``about N s left`` once a product is done."""
        text = f"[{self.done}/{self.total} done"
        if 0 < self.done < self.total:
            left = (time.monotonic() - self.start) / self.done * (self.total - self.done)
            text += f", about {_duration(left)} left"
        return text + "]"


def _duration(seconds: float) -> str:
    if seconds < 90:
        return f"{max(1, round(seconds))} s"
    return f"{round(seconds / 60)} min"


def kernel_notice(what: str, seconds: str) -> None:
    """Tell the terminal that the kernels of ``what`` are being compiled (first run)."""
    current().notice(KERNEL_NOTICE.format(what=what, seconds=seconds))
