"""Loading bakery's numba kernels: from numba's disk cache where it holds them, cheaply.

A group of kernels (:class:`Kernels`) is what one kind of bake runs: the rasteriser, the
texel kernel, MikkTSpace. Each op module names its groups; a bake loads the groups it
runs and no others (:func:`bakery.bakes.common.load_kernels`).

Loading a cached kernel through numba's dispatcher first fills numba's whole typing and
lowering tables (``refresh``: every ``numba.cpython`` and ``numba.np`` implementation,
``scipy.linalg`` with them), about a second of CPU, which only a compile needs. Where the
cache holds a kernel compiled from its current source, :meth:`Kernels.compile_kernels`
reads the compiled machine code straight from the cache instead (numba's runtime
initialised, nothing compiled, nothing typed), some 0.02-0.1 s a kernel; where it does
not, or where this numba does not read its cache that way, the kernels are compiled (or
loaded) by calling them, as numba does by itself.
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable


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


def load_cached(dispatcher) -> bool:
    """Put every compiled version of ``dispatcher`` that numba's disk cache holds for its
    current source and this machine into the process, without numba's typing tables;
    whether at least one was loaded. False (nothing changed) when the cache holds none or
    this numba's cache cannot be read this way: calling the kernel then loads or compiles
    it as numba does."""
    try:
        from numba.core.runtime import rtsys

        ctx = dispatcher.targetctx
        rtsys.initialize(ctx)            # the runtime the kernels' arrays live in
        cache = dispatcher._cache
        magic = ctx.codegen().magic_tuple()
        loaded = 0
        for key in cache._cache_file._load_index():
            sig = key[0]               # the argument types (a tuple or a signature)
            if key[1] != magic or tuple(getattr(sig, "args", sig)) in dispatcher.overloads:
                continue
            cres = cache._load_overload(sig, ctx)   # None: compiled from other bytecode
            if cres is None or cres.objectmode:
                continue
            ctx.insert_user_function(cres.entry_point, cres.fndesc, [cres.library])
            dispatcher.add_overload(cres)
            loaded += 1
        return loaded > 0 or bool(dispatcher.overloads)
    except Exception:  # noqa: BLE001 -- another numba: its own loading does the work
        return False


class Kernels:
    """A group of numba kernels loaded together: the functions ``names`` of the module
    ``module`` and ``warm``, a call of each on tiny inputs of the types the bakes pass
    (which compiles a kernel the cache lacks; where the cache had it, it runs as loaded).

    Loaded once a process; the methods have the names
    :func:`bakery.bakes.common.load_kernels` asks for."""

    def __init__(self, module: str, names: tuple[str, ...], warm: Callable[[object], None]):
        self.module, self.names, self.warm = module, names, warm
        self.loaded = False

    def dispatchers(self) -> list:
        mod = importlib.import_module(self.module)
        return [getattr(mod, name) for name in self.names]

    def kernels_cached(self) -> bool:
        """Whether the kernels are loaded in this process or in numba's disk cache
        (:meth:`compile_kernels` then loads rather than compiles them)."""
        return self.loaded or cached(*self.dispatchers())

    def compile_kernels(self) -> float:
        """Load the kernels from numba's disk cache, or compile them (the first time on a
        machine, or after their source changed); seconds spent (0 if done in this process)."""
        if self.loaded:
            return 0.0
        start = time.perf_counter()
        for dispatcher in self.dispatchers():
            load_cached(dispatcher)
        self.warm(importlib.import_module(self.module))
        self.loaded = True
        return time.perf_counter() - start
