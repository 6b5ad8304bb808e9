"""The memory budget of reading an image: refuse, before any allocation, what cannot fit.

Sizes are in *samples* (width x height x channels of one image) and bytes. The sample
budget is ``BAKERY_MAX_SAMPLES`` (set by ``bakery --max-samples N``), by default
:data:`DEFAULT_MAX_SAMPLES`; the memory check compares a bake's estimated peak (the image
as float32, :data:`PEAK_COPIES` times) with the memory this machine has available (Linux
``MemAvailable``; no check where that is unknown). A refusal is an :class:`InputError`
naming the file (exit 4); a malformed ``BAKERY_MAX_SAMPLES`` a :class:`UsageError`.
"""

from __future__ import annotations

import os
from pathlib import Path

from bakery.errors import InputError, UsageError

#: Largest width x height x channels read by default (16384 x 16384 x 4); see
#: :func:`sample_budget`.
DEFAULT_MAX_SAMPLES = 16384 * 16384 * 4
#: Full-size float32 copies of an input a bake may hold at once (estimate of peak memory).
PEAK_COPIES = 4


def sample_budget() -> int:
    """Largest width x height x channels bakery reads (``BAKERY_MAX_SAMPLES``, or
    :data:`DEFAULT_MAX_SAMPLES`)."""
    text = os.environ.get("BAKERY_MAX_SAMPLES", "")
    try:
        return int(text) if text else DEFAULT_MAX_SAMPLES
    except ValueError:
        raise UsageError(f"BAKERY_MAX_SAMPLES must be a whole number, not '{text}'") from None


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux ``MemAvailable``), or None."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        return None
    return None


def check_budget(path: Path, width: int, height: int, channels: int) -> None:
    """Refuse, before any allocation, an image beyond the sample budget or this machine's
    memory (its float32 copy times :data:`PEAK_COPIES`, the most a bake holds at once)."""
    samples = int(width) * int(height) * int(channels)
    budget = sample_budget()
    if width < 1 or height < 1 or channels < 1:
        raise InputError(f"{path} claims an empty image ({width} x {height} x {channels})",
                         hint="the header is damaged; re-export the file")
    if samples > budget:
        raise InputError(f"{path} is {width} x {height} x {channels} channels: beyond bakery's "
                         f"budget of {budget:,} samples",
                         hint="is the header right? To read it anyway, raise the budget with "
                              "--max-samples N or BAKERY_MAX_SAMPLES=N")
    need = samples * 4 * PEAK_COPIES
    have = available_memory()
    if have is not None and need > have:
        raise InputError(f"{path} is {width} x {height} x {channels} channels: a bake of it "
                         f"needs about {need / 2**30:.1f} GiB, and {have / 2**30:.1f} GiB are "
                         "available", hint="free memory, or bake a smaller image")
