"""Whether numba's disk cache already holds the compiled code of some kernels."""

from __future__ import annotations


def cached(*dispatchers) -> bool:
    """Whether numba's disk cache holds code for every one of ``dispatchers`` (``njit``
    functions with ``cache=True``) compiled from their current source.

    Reads each kernel's small index file where numba keeps it (``__pycache__`` beside the
    source, ``NUMBA_CACHE_DIR`` or the user-wide cache); an index numba would not use (its
    source changed since) counts as empty. Compiles nothing. True when numba's cache cannot
    be read this way, so that no compile is announced that may not come."""
    for dispatcher in dispatchers:
        try:
            if not dispatcher._cache._cache_file._load_index():
                return False
        except Exception:  # noqa: BLE001 -- another numba: say nothing
            return True
    return True
