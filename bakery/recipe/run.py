"""Executing a plan: each product that must run is baked through its op, in order or in
parallel processes; the state records what finished.

The plan (:mod:`bakery.recipe.plan`) says what runs and why; the state
(:mod:`bakery.recipe.state`) what the last runs left; the summary
(:mod:`bakery.recipe.summary`) how outcomes are shown. Dispatch is a lookup:
each product's op (a :class:`~bakery.registry.OpSpec`) runs the bake function
it declares.
"""

from __future__ import annotations

import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

from bakery.errors import BakeryError
from bakery.recipe.graph import dependencies
from bakery.recipe.plan import Action, input_path, plan
from bakery.recipe.schema import Product, Recipe
from bakery.recipe.state import State, file_stamp, state_path

#: A temporary file untouched this long before a run starts counts as a killed run's leftover.
LEFTOVER_GRACE_S = 30.0


class Status(StrEnum):
    """How a product's run ended."""

    RAN = "ran"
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
    from bakery.ops import raster
    from bakery.ops.tangents import compile_kernels

    return raster.compile_kernels() + compile_kernels()


def _bake_in_child(product: Product, paths: dict):
    """Worker entry: never raises, returns ("ok", report) or ("error", code, text)."""
    try:
        return ("ok", product.op(output=product.output, inputs=paths,
                                 params=product.resolved_params))
    except BakeryError as exc:
        return ("error", exc.exit_code, f"{exc.kind}: {exc}")
    except Exception as exc:  # noqa: BLE001 -- a bug in one product must not kill the run
        return ("error", 1, f"internal error: {type(exc).__name__}: {exc}")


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
        on_warning=None) -> RunResult:
    """Bake what the targets need; see the module docstring.

    ``progress(outcome)`` is called as each product finishes, ``on_start(name)``
    as each starts.
    """
    say = progress or (lambda _o: None)
    started = on_start or (lambda _n: None)
    state = State(state_path(recipe.path, state_dir))
    if state.warning and on_warning is not None:
        on_warning(state.warning)
    steps = plan(recipe, targets, force=force, state=state)
    wanted = [s.name for s in steps if s.action is not Action.LEFT_OUT]
    read = {recipe.path} | {input_path(recipe, recipe.products[name], slot)
                             for name in wanted for slot in recipe.products[name].inputs}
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
    by_name = {s.name: s for s in to_run}
    queue = deque(by_name)                # products start in plan order
    unfinished = set(by_name)             # queued or running
    failed: set[str] = set()
    stop = False
    running: dict = {}   # future -> (name, start time)

    def finish(name: str, result, seconds: float) -> None:
        nonlocal stop
        unfinished.discard(name)
        step = by_name[name]
        if result[0] == "ok":
            report = result[1]
            outs = {str(p): file_stamp(str(p)) for p in report.outputs}
            outs = {p: st for p, st in outs.items() if st is not None}
            state.record(name, {**step.parts, "key": step.key, "outputs": outs})
            outcomes[name] = Outcome(name, Status.RAN, step.reason, seconds, report)
        else:
            state.record(name, None)
            failed.add(name)
            outcomes[name] = Outcome(name, Status.FAILED, step.reason, seconds, None, result[2],
                                     result[1])
            if not keep_going:
                stop = True
        say(outcomes[name])

    def ready(name: str) -> bool:  # every dependency finished (or was not run at all)
        return all(d not in unfinished for d in dependencies(recipe, name))

    def blocked(name: str) -> bool:
        return any(d in failed or (d in outcomes and outcomes[d].status is Status.SKIPPED)
                   for d in dependencies(recipe, name))

    def skip(name: str, why: str) -> None:
        unfinished.discard(name)
        outcomes[name] = Outcome(name, Status.SKIPPED, why)
        say(outcomes[name])

    # spawn, not fork: a forked child inherits OpenImageIO's and numpy's thread pools in
    # whatever state they were, and can deadlock in them
    if jobs > 1 and any(_reads_meshes(recipe.products[s.name]) for s in to_run):
        warm_mesh_kernels()      # fills numba's disk cache once, so workers load it
    executor = ProcessPoolExecutor(jobs, mp_context=_spawn_context(),
                                   initializer=_worker_init) if jobs > 1 else None
    # leftovers of killed runs: older than this run, and untouched for a while (a file that
    # another bakery is writing right now is modified as it goes, and is left alone)
    remove_leftovers(recipe, [s.name for s in to_run], time.time() - LEFTOVER_GRACE_S)
    try:
        while queue or running:
            waiting = []
            while queue and (executor is None or len(running) < jobs):
                name = queue.popleft()
                if stop:
                    skip(name, "an earlier product failed")
                elif blocked(name):
                    skip(name, "a dependency failed")
                elif not ready(name):
                    waiting.append(name)
                elif executor is None:
                    started(name)
                    start = time.perf_counter()
                    finish(name, _bake_in_child(*_work(recipe, name)),
                           time.perf_counter() - start)
                else:
                    started(name)
                    running[executor.submit(_bake_in_child, *_work(recipe, name))] = (
                        name, time.perf_counter())
            queue.extendleft(reversed(waiting))
            if running:
                done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for fut in done:
                    name, start = running.pop(fut)
                    finish(name, fut.result(), time.perf_counter() - start)
            elif queue and waiting and len(waiting) == len(queue):
                break  # cannot happen in an acyclic plan; guard against a hang
    except BaseException:
        # interrupted (a signal) or failed: stop the workers now, not after their products,
        # and remove the temporary files they were writing
        if executor is not None:
            _stop_workers(executor)
            executor = None
            remove_leftovers(recipe, [n for n, _ in running.values()], None)
        raise
    finally:
        if executor is not None:
            executor.shutdown()
        state.save()   # compacts the journal of what finished into the state file
    done = [outcomes[s.name] for s in steps if s.name in outcomes]
    outputs = {o.name: sorted(state.products[o.name].get("outputs", {}))
               for o in done if o.status in (Status.RAN, Status.UP_TO_DATE)
               and o.name in state.products}
    return RunResult(done, files_read, outputs)


def _worker_init() -> None:
    import signal

    # the parent decides what a Ctrl-C does: it stops the workers itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _stop_workers(executor: ProcessPoolExecutor) -> None:
    processes = list(getattr(executor, "_processes", {}).values())
    for proc in processes:
        proc.terminate()
    for proc in processes:
        proc.join(5)
        if proc.is_alive():
            proc.kill()
    executor.shutdown(wait=False, cancel_futures=True)


def remove_leftovers(recipe: Recipe, names: list[str], before: float | None, *,
                     every: bool = False) -> list[str]:
    """Remove bakery's temporary files beside the outputs of products ``names``: all of them
    that are older than ``before`` (a run's start: what a killed run left), or, with None,
    those of exactly these outputs (a run being interrupted; ``every``: all of them, for
    ``bakery clean``)."""
    from bakery.io.files import leftover_temps, remove_quietly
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
            remove_quietly(path)
            removed.append(str(path))
    return removed


def _spawn_context():
    import multiprocessing as mp

    return mp.get_context("spawn")
