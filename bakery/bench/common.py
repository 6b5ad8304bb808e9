"""Helpers shared by the benchmarks: timing, JSON output, an optional matplotlib."""

from __future__ import annotations

import json
import statistics
import time


def median_time(fn, repeat: int) -> float:
    """Median wall time (seconds) of ``repeat`` calls of ``fn``, after one warm-up call."""
    fn()  # warm up: imports, thread pools, caches
    times = []
    for _ in range(max(1, repeat)):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def first_time(fn) -> float:
    """Wall time (seconds) of one call: the cold cost, caches and all."""
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def write_json(result: dict, path: str) -> None:
    from bakery.io.files import write_text_atomic

    write_text_atomic(path, json.dumps(result, indent=2) + "\n")


def pyplot():
    """matplotlib.pyplot with the file-only Agg backend, or None when not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt
