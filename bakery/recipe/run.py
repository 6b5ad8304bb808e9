"""Executing a plan: each product that must run is baked through its op, in order or in
parallel processes; the state records what finished.

The plan (:mod:`bakery.recipe.plan`) says what runs and why; the state
(:mod:`bakery.recipe.state`) what the last runs left; the summary
(:mod:`bakery.recipe.summary`) how outcomes are shown. Dispatch is a lookup:
each product's op (a :class:`~bakery.registry.OpSpec`) runs the bake function
it declares.
"""

from __future__ import annotations

import os
import time
from collections import deque
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

from bakery.errors import BakeryError
from bakery.recipe.graph import dependencies
from bakery.recipe.model import Product, Recipe
from bakery.recipe.plan import Action, companions, input_files, input_path, plan
from bakery.recipe.state import State, file_stamp, state_path

#: A temporary file untouched this long before a run starts counts as a killed run's leftover.
LEFTOVER_GRACE_S = 30.0


class Status(StrEnum):
    """How a product's run ended."""

    RAN = "ran"
    CACHED = "from cache"
    UP_TO_DATE = "up to date"
    FAILED = "failed"
    SKIPPED = "skipped"
    LEFT_OUT = "left out"
    WOULD_RUN = "would run"


# ----------------------------------------------------------------------------- baking

def _work(recipe: Recipe, name: str) -> tuple:
    """What a worker needs for one product: the product and the files its slots read (never
    the whole recipe: sending that to every worker would cost the recipe's size each time)."""
    product = recipe.products[name]
    return product, {slot: input_path(recipe, product, slot) for slot in product.inputs}


def _reads_meshes(product: Product) -> bool:
    return any(slot.kind == "mesh" for slot in product.op.slots)


def warm_mesh_kernels() -> float:
    """Compile (the first time on a machine) or load the mesh bakes' numba kernels in this
    process; seconds spent. Before ``-j`` workers start, so that they find them on disk
    instead of each compiling them."""
    from bakery.bakes.common import announce_kernels
    from bakery.ops import raster, tangents

    announce_kernels("mesh", raster.kernels_cached, tangents.kernels_cached)
    return raster.compile_kernels() + tangents.compile_kernels()


@dataclass
class Outcome:
    name: str
    status: Status
    reason: str
    seconds: float = 0.0
    report: object = None
    error: str = ""
    exit_code: int = 0


@dataclass
class RunResult:
    outcomes: list
    files_read: list
    outputs: dict = field(default_factory=dict)   # product -> the files it wrote (or has)

    @property
    def exit_code(self) -> int:
        return next((o.exit_code for o in self.outcomes if o.status is Status.FAILED), 0)


def run(recipe: Recipe, targets: list[str] | None = None, *, force: bool = False,
        jobs: int = 1, keep_going: bool = False, dry_run: bool = False,
        progress=None, state_dir: Path | None = None, on_start=None,
        on_warning=None, executor: str = "local", scheduler: str | None = None,
        shared_fs: bool = False, cache=None, on_plan=None) -> RunResult:
    """Bake what the targets need; see the module docstring.

    ``progress(outcome)`` is called as each product finishes, ``on_start(name)``
    as each starts, ``on_plan(count)`` once with the number of products to bake. ``executor`` is ``"local"`` (``jobs`` processes) or ``"dask"``
    (:mod:`bakery.recipe.executors`); ``cache`` a :mod:`bakery.io.cache` cache (or its
    location: a folder or an ``http(s)://`` URL): a product whose entry is there is fetched
    instead of baked (``from cache``), and every product baked is stored.
    """
    say = progress or (lambda _o: None)
    started = on_start or (lambda _n: None)
    warn = on_warning or (lambda _w: None)
    state = State(state_path(recipe.path, state_dir))
    if state.warning:
        warn(state.warning)
    if cache is not None and not hasattr(cache, "lookup"):
        from bakery.io.cache import open_cache

        cache = open_cache(cache)
    steps = plan(recipe, targets, force=force, state=state)
    wanted = [s.name for s in steps if s.action is not Action.LEFT_OUT]
    read = {recipe.path} | {path for name in wanted for slot in recipe.products[name].inputs
                             for path in input_files(recipe, recipe.products[name], slot)}
    read |= {c for p in list(read) for c in companions(p) if c.is_file()}   # .gltf buffers
    read |= set(recipe.glob_folders(wanted))   # a file added to a globbed folder reruns make
    files_read = sorted({str(p.resolve()) for p in read})   # each file resolved once
    outcomes: dict[str, Outcome] = {}
    for s in steps:
        if s.action is not Action.RUN or dry_run:
            status = Status.WOULD_RUN if s.action is Action.RUN else Status(s.action.value)
            outcomes[s.name] = Outcome(s.name, status, s.reason)
    if dry_run:
        return RunResult([outcomes[s.name] for s in steps], files_read)
    to_run = [s for s in steps if s.action is Action.RUN]
    if on_plan:
        on_plan(len(to_run))
    by_name = {s.name: s for s in to_run}
    queue = deque(by_name)                # products start in plan order
    unfinished = set(by_name)             # queued or running
    failed: set[str] = set()
    stop = False
    running: dict = {}   # future -> (name, start time)

    def record(name: str, status: Status, report, seconds: float) -> None:
        step = by_name[name]
        outs = {str(p): file_stamp(str(p)) for p in report.outputs}
        outs = {p: st for p, st in outs.items() if st is not None}
        state.record(name, {**step.parts, "key": step.key, "outputs": outs})
        outcomes[name] = Outcome(name, status, step.reason, seconds, report)

    def finish(name: str, result, seconds: float) -> None:
        nonlocal stop
        unfinished.discard(name)
        step = by_name[name]
        if result[0] == "ok":
            record(name, Status.RAN, result[1], seconds)
            if cache is not None:
                _store(cache, recipe, step, result[1], warn)
        else:
            state.record(name, None)
            failed.add(name)
            outcomes[name] = Outcome(name, Status.FAILED, step.reason, seconds, None, result[2],
                                     result[1])
            if not keep_going:
                stop = True
        say(outcomes[name])

    def from_cache(name: str) -> bool:
        start = time.perf_counter()
        report = _fetch(cache, recipe, by_name[name])
        if report is None:
            return False
        unfinished.discard(name)
        record(name, Status.CACHED, report, time.perf_counter() - start)
        say(outcomes[name])
        return True

    def ready(name: str) -> bool:  # every dependency finished (or was not run at all)
        return all(d not in unfinished for d in dependencies(recipe, name))

    def blocked(name: str) -> bool:
        return any(d in failed or (d in outcomes and outcomes[d].status is Status.SKIPPED)
                   for d in dependencies(recipe, name))

    def skip(name: str, why: str) -> None:
        unfinished.discard(name)
        outcomes[name] = Outcome(name, Status.SKIPPED, why)
        say(outcomes[name])

    from bakery.recipe.executors import make_executor

    if to_run and (jobs > 1 or executor != "local") and \
            any(_reads_meshes(recipe.products[s.name]) for s in to_run):
        warm_mesh_kernels()      # fills numba's disk cache once, so workers load it
    pool = make_executor(executor, jobs, scheduler, shared_fs=shared_fs,
                         file_hash=state.file_hash) if to_run else None
    # leftovers of killed runs: older than this run, and untouched for a while (a file that
    # another bakery is writing right now is modified as it goes, and is left alone)
    remove_leftovers(recipe, [s.name for s in to_run], time.time() - LEFTOVER_GRACE_S)
    try:
        while queue or running:
            waiting = []
            while queue and (pool is None or len(running) < pool.capacity):
                name = queue.popleft()
                if stop:
                    skip(name, "an earlier product failed")
                elif blocked(name):
                    skip(name, "a dependency failed")
                elif not ready(name):
                    waiting.append(name)
                elif cache is not None and from_cache(name):
                    continue
                else:
                    started(name)
                    product, paths = _work(recipe, name)
                    related = {slot: list(state.products.get(ref.name, {}).get("outputs", {}))
                               for slot, ref in product.inputs.items() if ref.kind == "product"}
                    running[pool.submit(product, paths, related)] = (name, time.perf_counter())
            queue.extendleft(reversed(waiting))
            if running:
                for fut in pool.wait(running):
                    name, start = running.pop(fut)
                    finish(name, pool.result(fut), time.perf_counter() - start)
            elif queue and waiting and len(waiting) == len(queue):
                break  # cannot happen in an acyclic plan; guard against a hang
    except BaseException:
        # interrupted (a signal) or failed: stop the workers now, not after their products,
        # and remove the temporary files they were writing
        if pool is not None:
            pool.stop()
            pool = None
            remove_leftovers(recipe, [n for n, _ in running.values()], None)
        raise
    finally:
        if pool is not None:
            pool.close()
        state.save()   # compacts the journal of what finished into the state file
    if getattr(cache, "problem", None):
        warn(f"the cache was off for the rest of the run after: {cache.problem}")
    done = [outcomes[s.name] for s in steps if s.name in outcomes]
    outputs = {o.name: sorted(state.products[o.name].get("outputs", {}))
               for o in done if o.status in (Status.RAN, Status.CACHED, Status.UP_TO_DATE)
               and o.name in state.products}
    return RunResult(done, files_read, outputs)


def _cacheable(recipe: Recipe, step, paths) -> bool:
    """Whether the files a product wrote (``paths``) can be cached: exactly the files its
    declaration says (the only entry a restore accepts), each inside the recipe's folder
    with its links followed (entries hold relative paths)."""
    from bakery.io.cache import declared_files, entry_levels, inside

    declared = declared_files(recipe.products[step.name].all_outputs, recipe.root)
    rel = [Path(os.path.relpath(p, recipe.root)).as_posix() for p in paths]
    return (declared is not None and entry_levels(rel, declared) is not None
            and all(inside(p, recipe.root) for p in paths))


def _store(cache, recipe: Recipe, step, report, warn) -> None:
    """Store a baked product in the cache; a cache that cannot be written is a warning, never
    a failed product. A report a lookup would refuse (a NaN figure, more than
    :data:`~bakery.io.cache.MAX_REPORT_ITEMS` warnings) is not stored: its entry would be
    removed and baked again on every run."""
    import json

    from bakery.io.cache import cache_key, report_from_manifest

    paths = [Path(os.path.abspath(p)) for p in report.outputs]
    if not paths or not _cacheable(recipe, step, paths):
        return
    stored = report.to_dict()
    try:
        if report_from_manifest(json.loads(json.dumps(stored))) is None:   # as a lookup reads it
            return
    except (TypeError, ValueError):   # a value JSON does not hold
        return
    try:
        cache.store(cache_key(step.key), paths, recipe.root, stored)
    except (OSError, BakeryError) as exc:
        if not hasattr(cache, "problem"):   # a remote cache says why once, after the run
            warn(f"could not store '{step.name}' in the cache {cache}: {exc}")


def _fetch(cache, recipe: Recipe, step):
    """The report of a product restored from the cache, or None (a miss, or a corrupt entry:
    then removed, and the product is baked). The lookup checked the entry's report and
    rebuilt it (:func:`~bakery.io.cache.report_from_manifest`) before any file was
    restored."""
    from bakery.io.cache import cache_key

    try:
        hit = cache.lookup(cache_key(step.key))
        if hit is None or not cache.restore(hit, recipe.root,
                                            recipe.products[step.name].all_outputs):
            return None
    except (OSError, BakeryError):   # an unreachable cache is a miss, never a failure
        return None
    report = hit.report
    report.outputs = [str(recipe.root / f["path"]) for f in hit.files]
    return report


def remove_leftovers(recipe: Recipe, names: list[str], before: float | None, *,
                     every: bool = False) -> list[str]:
    """Remove bakery's temporary files beside the outputs of products ``names``: all of them
    that are older than ``before`` (a run's start: what a killed run left), or, with None,
    those of exactly these outputs (a run being interrupted; ``every``: all of them, for
    ``bakery clean``). Older or all: a file a live process is still writing (another bake)
    is left alone."""
    from bakery.io.files import leftover_temps, remove_quietly, temp_in_use
    from bakery.registry import MipFamily

    removed = []
    folders: dict = {}
    for name in names:
        for out in recipe.products[name].all_outputs:
            base = out.base if isinstance(out, MipFamily) else Path(out)
            folders.setdefault(base.parent, set()).add(base.name)
    for folder, outputs in folders.items():
        for path in leftover_temps(folder, None if before is not None or every else outputs,
                                   before):
            if (before is not None or every) and temp_in_use(path):
                continue
            remove_quietly(path)
            removed.append(str(path))
    return removed
