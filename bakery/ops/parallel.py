"""Running independent blocks of an array op on a pool of threads.

numpy releases the GIL inside its loops, so row blocks of one op run in
parallel on threads; each block writes its own slice of a preallocated
output, which keeps results identical whatever the thread count.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

#: Upper bound on threads, whatever the machine says.
MAX_THREADS = 8


def default_threads() -> int:
    """Threads to use: the machine's cores, at most :data:`MAX_THREADS`."""
    return max(1, min(MAX_THREADS, os.cpu_count() or 1))


def run_blocks(work: Callable, blocks: Sequence, threads: int | None = None) -> None:
    """Call ``work(block)`` for every block, on ``threads`` threads (default: the cores)."""
    threads = threads or default_threads()
    if threads > 1 and len(blocks) > 1:
        with ThreadPoolExecutor(threads) as pool:
            list(pool.map(work, blocks))
    else:
        for block in blocks:
            work(block)
