"""Executing a recipe: content keys, up-to-date checks, parallel jobs, reports, depfiles.

Each product has a content key: the op and its version, bakery's version,
the normalised parameters, and the content hashes of its input files (or
the keys of the products it reads). File hashes are memoised by size and
modification time in ``.bakery-state.json`` beside the recipe, which also
records each product's key and the size and time stamp of its outputs. A
product whose key is unchanged and whose outputs are present and untouched
is skipped; the plan says why every product runs or not.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

from bakery import __version__
from bakery.errors import BakeryError, InputError
from bakery.recipe.graph import check_cycles, dependencies, needed
from bakery.recipe.schema import Product, Recipe

STATE_NAME = ".bakery-state.json"


# ----------------------------------------------------------------------------- state

class State:
    """Memoised file hashes and what each product last produced."""

    def __init__(self, path: Path):
        self.path = path
        self.files: dict = {}
        self.products: dict = {}
        if path.exists():
            try:
                data = json.loads(path.read_text())
                if data.get("format") == 1:
                    self.files = data.get("files", {})
                    self.products = data.get("products", {})
            except (OSError, ValueError):
                pass  # a damaged state only costs a rebuild

    def file_hash(self, path: Path) -> str:
        st = path.stat()
        key = str(path)
        memo = self.files.get(key)
        if memo and memo[0] == st.st_size and memo[1] == st.st_mtime_ns:
            return memo[2]
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        digest = h.hexdigest()
        self.files[key] = [st.st_size, st.st_mtime_ns, digest]
        return digest

    def save(self) -> None:
        from bakery.io.files import write_text_atomic

        write_text_atomic(self.path, json.dumps({"format": 1, "files": self.files,
                                                 "products": self.products},
                                                indent=1, sort_keys=True) + "\n")


def _stat(path: str) -> list | None:
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]


# ----------------------------------------------------------------------------- plan

@dataclass
class Step:
    name: str
    action: str          # "run", "up to date", "left out"
    reason: str
    key: str = ""
    parts: dict = field(default_factory=dict)


def _input_path(recipe: Recipe, product: Product, slot: str) -> Path:
    ref = product.inputs[slot]
    if ref.kind == "input":
        return recipe.inputs[ref.name][0]
    if ref.kind == "product":
        return recipe.products[ref.name].output
    return Path(ref.name)


def _key(recipe: Recipe, product: Product, state: State, keys: dict) -> tuple[str, dict]:
    inputs = {}
    for slot, ref in sorted(product.inputs.items()):
        if ref.kind == "product":
            inputs[slot] = "product:" + keys[ref.name]
        else:
            path = _input_path(recipe, product, slot)
            if not path.is_file():
                where = recipe.inputs[ref.name][1] if ref.kind == "input" else product.where
                raise InputError(f"{where}: input file {path} of product '{product.name}' "
                                 "does not exist", hint="check the path in the recipe "
                                 "(relative to the recipe file)")
            inputs[slot] = "file:" + state.file_hash(path)
    params = json.dumps(product.params, sort_keys=True, default=str)
    outputs = json.dumps([str(p) for p in product.all_outputs])
    parts = {"op": f"{product.op.name}/{product.op.version}", "bakery": __version__,
             "params": hashlib.sha256((params + outputs).encode()).hexdigest()[:16],
             "inputs": hashlib.sha256(json.dumps(inputs, sort_keys=True).encode())
             .hexdigest()[:16]}
    key = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()
    return key, parts


def plan(recipe: Recipe, targets: list[str] | None = None, *, force: bool = False,
         state: State | None = None) -> list[Step]:
    """What a run would do, in execution order, each with its reason."""
    check_cycles(recipe)
    state = state or State(recipe.root / STATE_NAME)
    order = needed(recipe, targets)
    wanted = set(order)
    steps, keys, runs = [], {}, set()
    for name in order:
        product = recipe.products[name]
        key, parts = _key(recipe, product, state, keys)
        keys[name] = key
        old = state.products.get(name)
        reason = None
        if force:
            reason = "forced"
        elif old is None:
            reason = "never built"
        elif old.get("bakery") != parts["bakery"] or old.get("op") != parts["op"]:
            reason = "bakery version changed"
        elif old.get("params") != parts["params"]:
            reason = "parameter changed"
        elif old.get("inputs") != parts["inputs"]:
            reason = "input changed"
        elif not old.get("outputs") or any(_stat(p) is None for p in old["outputs"]):
            reason = "output missing"
        elif any(_stat(p) != st for p, st in old.get("outputs", {}).items()):
            reason = "output changed since it was baked"
        elif any(d in runs for d in dependencies(recipe, name)):
            reason = "a dependency runs"
        if reason:
            runs.add(name)
            steps.append(Step(name, "run", reason, key, parts))
        else:
            steps.append(Step(name, "up to date", "same inputs, parameters and outputs",
                              key, parts))
    for name in recipe.products:
        if name not in wanted:
            steps.append(Step(name, "left out", "not needed by the targets"))
    return steps


# ----------------------------------------------------------------------------- baking

def bake_product(recipe: Recipe, product: Product):
    """Run one product's op through :mod:`bakery.bakes`; returns its Report."""
    from bakery import bakes

    p = dict(product.params)
    path = {slot: _input_path(recipe, product, slot) for slot in product.inputs}
    out = product.output
    op = product.op.name
    if op in ("normal", "normal_object"):
        from bakery.ops.normals import NormalOptions

        options = NormalOptions(scale=p["scale"], per_texel_strength=p["per_texel_strength"],
                                kernel=p["kernel"], border=p["border"], green=p["convention"],
                                presmooth=p["presmooth"])
        if op == "normal":
            return bakes.bake_normal(path["height"], out, options=options, channel=p["channel"],
                                     invert=p["invert"], depth=p["depth"], xy=p["xy"],
                                     mips=p["mips"], compression=p["compression"],
                                     on_nonfinite=p["on_nonfinite"])
        return bakes.bake_object_normal(out, mesh_path=path["mesh"],
                                        height_path=path.get("height"),
                                        tangent_map_path=path.get("tangent_map"),
                                        size=p["size"], padding=p["padding"], axes=p["axes"],
                                        supersample=p["supersample"], options=options,
                                        channel=p["channel"], invert=p["invert"],
                                        if_no_uvs=p["if_no_uvs"], depth=p["depth"],
                                        compression=p["compression"],
                                        coverage_path=product.extra_outputs.get("coverage"))
    if op == "unwrap":
        from bakery.ops.unwrap import UnwrapOptions

        options = UnwrapOptions(resolution=p["resolution"], padding=p["padding"],
                                texels_per_unit=p["texels_per_unit"], rotate=p["rotate"],
                                brute_force=p["brute_force"], max_chart_area=p["max_chart_area"],
                                block_align=p["block_align"], timeout_s=p["timeout"])
        return bakes.bake_unwrap(path["mesh"], out, options=options,
                                 preview_path=product.extra_outputs.get("preview"))
    if op == "displace":
        return bakes.bake_displace(path["mesh"], path["height"], out, scale=p["scale"],
                                   midlevel=p["midlevel"], subdivide=p["subdivide"],
                                   border=p["border"], channel=p["channel"], invert=p["invert"])
    if op == "cubemap":
        return bakes.bake_cubemap(path["equirect"], out, size=p["size"],
                                  convention=p["convention"], rotate=p["rotate"],
                                  filter=p["filter"], samples=p["samples"], layout=p["layout"],
                                  mips=p["mips"], depth=p["depth"], compression=p["compression"],
                                  face_names=p["face_names"], colorspace=p["colorspace"])
    if op == "equirect":
        return bakes.bake_equirect(path["cube"], out, layout=p["layout"], width=p["width"],
                                   convention=p["convention"], rotate=p["rotate"],
                                   samples=p["samples"], depth=p["depth"],
                                   compression=p["compression"], face_names=p["face_names"],
                                   colorspace=p["colorspace"])
    if op == "preview":
        return bakes.bake_preview(path["cube"], out, layout=p["layout"], size=p["size"],
                                  normal_map_path=path.get("normal_map"),
                                  convention_green=p["normal_convention"],
                                  exposure=p["exposure"], tiles=p["tiles"],
                                  face_names=p["face_names"], colorspace=p["colorspace"])
    raise AssertionError(f"no runner for op {op}")


def _bake_in_child(recipe: Recipe, name: str):
    """Worker entry: never raises, returns ("ok", report) or ("error", code, text)."""
    try:
        return ("ok", bake_product(recipe, recipe.products[name]))
    except BakeryError as exc:
        return ("error", exc.exit_code, f"{exc.kind}: {exc}")
    except Exception as exc:  # noqa: BLE001 -- a bug in one product must not kill the run
        return ("error", 1, f"internal error: {type(exc).__name__}: {exc}")


@dataclass
class Outcome:
    name: str
    status: str                 # "ran", "up to date", "failed", "skipped", "left out"
    reason: str
    seconds: float = 0.0
    report: object = None
    error: str = ""
    exit_code: int = 0


@dataclass
class RunResult:
    outcomes: list
    files_read: list

    @property
    def exit_code(self) -> int:
        return next((o.exit_code for o in self.outcomes if o.status == "failed"), 0)


def run(recipe: Recipe, targets: list[str] | None = None, *, force: bool = False,
        jobs: int = 1, keep_going: bool = False, dry_run: bool = False,
        progress=None, state_dir: Path | None = None, on_start=None) -> RunResult:
    """Bake what the targets need; see the module docstring.

    ``progress(outcome)`` is called as each product finishes, ``on_start(name)``
    as each starts.
    """
    say = progress or (lambda _o: None)
    started = on_start or (lambda _n: None)
    state = State((state_dir or recipe.root) / STATE_NAME)
    steps = plan(recipe, targets, force=force, state=state)
    files_read = sorted({str(recipe.path.resolve())} | {
        str(_input_path(recipe, recipe.products[s.name], slot).resolve())
        for s in steps if s.action != "left out"
        for slot in recipe.products[s.name].inputs})
    outcomes: dict[str, Outcome] = {}
    for s in steps:
        if s.action != "run" or dry_run:
            outcomes[s.name] = Outcome(s.name, s.action if not dry_run or s.action != "run"
                                       else "would run", s.reason)
    if dry_run:
        return RunResult([outcomes[s.name] for s in steps], files_read)
    to_run = [s for s in steps if s.action == "run"]
    by_name = {s.name: s for s in to_run}
    pending = dict.fromkeys(s.name for s in to_run)  # ordered: products start in plan order
    failed: set[str] = set()
    stop = False

    running: dict = {}   # future -> (name, start time)

    def finish(name: str, result, seconds: float) -> None:
        nonlocal stop
        step = by_name[name]
        if result[0] == "ok":
            report = result[1]
            outs = {str(p): _stat(str(p)) for p in report.outputs}
            outs = {p: st for p, st in outs.items() if st is not None}
            state.products[name] = {**step.parts, "key": step.key, "outputs": outs}
            state.save()
            outcomes[name] = Outcome(name, "ran", step.reason, seconds, report)
        else:
            state.products.pop(name, None)
            state.save()
            failed.add(name)
            outcomes[name] = Outcome(name, "failed", step.reason, seconds, None, result[2],
                                     result[1])
            if not keep_going:
                stop = True
        say(outcomes[name])

    def ready(name: str) -> bool:  # every dependency finished (or was not run at all)
        busy = {n for n, _ in running.values()}
        return all(d not in pending and d not in busy for d in dependencies(recipe, name))

    def blocked(name: str) -> bool:
        return any(d in failed or (d in outcomes and outcomes[d].status == "skipped")
                   for d in dependencies(recipe, name))

    # spawn, not fork: a forked child inherits OpenImageIO's and numpy's thread pools in
    # whatever state they were, and can deadlock in them
    executor = ProcessPoolExecutor(jobs, mp_context=_spawn_context()) if jobs > 1 else None
    try:
        while pending or running:
            for name in [n for n in pending if ready(n) or blocked(n)]:
                if blocked(name) or stop:
                    del pending[name]
                    why = "a dependency failed" if blocked(name) else "an earlier product failed"
                    outcomes[name] = Outcome(name, "skipped", why)
                    say(outcomes[name])
                    continue
                if not ready(name):
                    continue
                if executor is None:
                    del pending[name]
                    started(name)
                    start = time.perf_counter()
                    finish(name, _bake_in_child(recipe, name), time.perf_counter() - start)
                elif len(running) < jobs:
                    del pending[name]
                    started(name)
                    running[executor.submit(_bake_in_child, recipe, name)] = (name,
                                                                               time.perf_counter())
            if running:
                done, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for fut in done:
                    name, start = running.pop(fut)
                    finish(name, fut.result(), time.perf_counter() - start)
            elif pending and not any(ready(n) or blocked(n) for n in pending):
                break  # cannot happen in an acyclic plan; guard against a hang
    finally:
        if executor is not None:
            executor.shutdown()
    return RunResult([outcomes[s.name] for s in steps if s.name in outcomes], files_read)


MAIN_FIGURES = ("encoding_error_max_deg", "mean_radiance_rel_error", "coverage", "charts",
                "utilization", "offset_max")


def summary_line(o: Outcome) -> str:
    """One line per product: status, time, its main error figure, NaN texels fixed."""
    text = f"{o.status:>10}  {o.name}"
    if o.status in ("ran", "failed"):
        text += f"  {o.seconds:.2f}s"
    if o.report is not None:
        figs = [f"{k}={o.report.figures[k]:.4g}" for k in MAIN_FIGURES if k in o.report.figures]
        fixed = {k: v for k, v in o.report.counts.items() if "nonfinite" in k and v}
        figs += [f"{k}={v}" for k, v in fixed.items()]
        if figs:
            text += "  " + " ".join(figs)
    if o.status in ("up to date", "left out", "skipped", "would run") or \
            (o.status == "ran" and o.reason != "never built"):
        text += f"  ({o.reason})"
    if o.error:
        text += "\n            " + o.error.replace("\n", "\n            ")
    return text


def _spawn_context():
    import multiprocessing as mp

    return mp.get_context("spawn")


def write_depfile(path: str | os.PathLike, result: RunResult, recipe: Recipe,
                  target: str | None = None) -> None:
    """A Make-style depfile: the outputs of the needed products (or ``target``, as gcc's -MT)
    depend on every file the run read (the recipe and the input files)."""
    from bakery.io.files import write_text_atomic

    def esc(p: str) -> str:
        return p.replace(" ", "\\ ").replace("#", "\\#").replace("$", "$$")

    targets = [target] if target else []
    for o in result.outcomes if not target else []:
        if o.status in ("ran", "up to date"):
            targets += [str(p.resolve()) for p in recipe.products[o.name].all_outputs]
    text = " ".join(esc(t) for t in targets) + ": " + " \\\n  ".join(
        esc(f) for f in result.files_read) + "\n"
    write_text_atomic(path, text)
