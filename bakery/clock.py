"""When the command started, on the system's boot-time clock (seconds since boot,
``CLOCK_BOOTTIME``): a report's ``start-up`` stage is the time from there to the start of
the bake, so its total is the whole command as a user runs it. Standard library only.

The ``bakery`` program sets it (:func:`set_command_started`): in its own process a command
started when the process did (``/proc/self/stat``, to the clock tick); a command the
resident worker runs started when its ``bakery`` client did (the client sends that time).
A program that calls :func:`bakery.cli.main` itself sets nothing, and its reports count no
start-up.
"""

from __future__ import annotations

import os
import time

_command_started: float | None = None


def process_started() -> float | None:
    """The boot-time clock when this process started; None where the system does not say."""
    try:
        with open("/proc/self/stat", "rb") as stat:
            fields = stat.read().rsplit(b")", 1)[1].split()
        return int(fields[19]) / os.sysconf("SC_CLK_TCK")   # field 22: starttime, in ticks
    except (OSError, ValueError, IndexError, AttributeError):
        return None


def now() -> float | None:
    """The boot-time clock now (None where the system has none)."""
    try:
        return time.clock_gettime(time.CLOCK_BOOTTIME)
    except (AttributeError, OSError):
        return None


def set_command_started(when: float | None) -> None:
    """The command started at ``when`` (boot-time clock), not when this process did."""
    global _command_started
    _command_started = when


def seconds_since_command_started() -> float | None:
    """Seconds from the command's start until now; None when no start was set."""
    current = now()
    if _command_started is None or current is None:
        return None
    return max(0.0, current - _command_started)
