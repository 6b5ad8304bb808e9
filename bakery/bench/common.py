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
    from bakery.io.files import write_text

    write_text(path, json.dumps(result, indent=2) + "\n")


def pyplot():
    """matplotlib.pyplot with the file-only Agg backend, or None when not installed."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    return plt


def axes_plot(path: str, draw, size=(6, 4)) -> bool:
    """One matplotlib axes drawn by ``draw(ax)`` saved to ``path`` (PNG); False without
    matplotlib."""
    plt = pyplot()
    if plt is None:
        return False
    fig, ax = plt.subplots(figsize=size)
    draw(ax)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return True


def error_time_plot(points, path: str, *, ylabel: str, title: str, floor: float) -> bool:
    """Log-log scatter of (time s, error, label, marker) points to a PNG; False without
    matplotlib. Errors below ``floor`` are drawn at ``floor``."""
    plt = pyplot()
    if plt is None:
        return False
    fig, ax = plt.subplots(figsize=(8, 5))
    for t, err, label, marker in points:
        ax.scatter(t, max(err, floor), marker=marker)
        ax.annotate(label, (t, max(err, floor)), fontsize=5)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("median time (s)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return True
