"""Where products are baked: in this process, in local worker processes, or on Dask.

Each executor takes a product whose dependencies have finished (``submit``), says which
submitted products are done (``wait``) and hands back each one's result (``result``) as
``("ok", report)`` or ``("error", exit_code, text)``; the runner
(:mod:`bakery.recipe.run`) does the rest (state, cache, progress), so progress and the
summary are the same whatever the executor.

* :class:`LocalExecutor`: ``-j 1`` bakes in this process; ``-j N`` in N spawned processes.
* :class:`DaskExecutor` (``--executor dask``): products run as Dask tasks on a
  ``distributed`` cluster, the one at ``--scheduler ADDRESS`` or a local one started for
  the run (N worker processes). Without a shared file system (the default) every input file
  is read once on this machine, shipped to the cluster once per run under its SHA-256 (two
  products reading one file share one copy) and written into a scratch folder on the worker;
  the product bakes there and its output files come back as bytes, written here atomically.
  Nothing is written here before a product has finished, so a worker that dies mid-product
  leaves nothing partial: Dask reruns the task on another worker (up to
  ``distributed.scheduler.allowed-failures`` times, then the product fails as any other
  does, and ``--keep-going`` goes on). With ``--shared-fs`` the workers read inputs and write
  outputs at their paths, as local workers do (every worker must see the recipe's folder at
  the same path).

``$BAKERY_DASK_CONNECT_TIMEOUT`` (default ``20s``) bounds the wait for ``--scheduler``.
A worker lost beyond the retries fails its product with an ``executor error`` naming it.
Every scratch folder is removed: a local cluster's workers keep theirs in one folder
(``bakery-dask-*`` in the temporary folder) that goes when the run ends or is interrupted.
"""

from __future__ import annotations

import contextlib
import copy
import os
import shutil
import tempfile
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path

from bakery.errors import BakeryError, UsageError

EXECUTORS = ("local", "dask")


def bake_product(product, paths: dict):
    """Bake one product (any process): ``("ok", report)`` or ``("error", code, text)``;
    never raises."""
    try:
        return ("ok", product.op(output=product.output, inputs=paths,
                                 params=product.resolved_params))
    except BakeryError as exc:
        return ("error", exc.exit_code, f"{exc.kind}: {exc}")
    except Exception as exc:  # noqa: BLE001 -- a bug in one product must not kill the run
        return ("error", 1, f"internal error: {type(exc).__name__}: {exc}")


def _done(value) -> Future:
    fut: Future = Future()
    fut.set_result(value)
    return fut


class LocalExecutor:
    """In this process (``jobs == 1``) or in ``jobs`` spawned worker processes."""

    name = "local"

    def __init__(self, jobs: int = 1):
        self.jobs = jobs
        # spawn, not fork: a forked child inherits OpenImageIO's and numpy's thread pools in
        # whatever state they were, and can deadlock in them
        self.pool = ProcessPoolExecutor(jobs, mp_context=_spawn_context(),
                                        initializer=_worker_init) if jobs > 1 else None

    @property
    def capacity(self) -> int:
        return self.jobs

    def submit(self, product, paths: dict, related: dict | None = None) -> Future:
        if self.pool is None:
            return _done(bake_product(product, paths))
        return self.pool.submit(bake_product, product, paths)

    def wait(self, futures) -> set:
        done, _ = wait(list(futures), return_when=FIRST_COMPLETED)
        return done

    def result(self, fut) -> tuple:
        return fut.result()

    def stop(self) -> None:
        """Stop the workers now (an interrupt), not after their products."""
        if self.pool is None:
            return
        processes = list(getattr(self.pool, "_processes", {}).values())
        for proc in processes:
            proc.terminate()
        for proc in processes:
            proc.join(5)
            if proc.is_alive():
                proc.kill()
        self.pool.shutdown(wait=False, cancel_futures=True)
        self.pool = None

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()
            self.pool = None


def _worker_init() -> None:
    import signal

    # the parent decides what a Ctrl-C does: it stops the workers itself
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _spawn_context():
    import multiprocessing as mp

    return mp.get_context("spawn")


# ----------------------------------------------------------------------------- Dask

def _relocated(product, scratch: Path):
    """A copy of ``product`` whose outputs go into ``scratch`` (one subfolder per output
    folder), and the map from those subfolders back to the product's own folders."""
    folders: dict = {}

    def move(p: Path) -> Path:
        parent = str(Path(p).parent)
        sub = folders.setdefault(parent, scratch / f"o{len(folders)}")
        return sub / Path(p).name

    moved = copy.copy(product)
    moved.output = move(product.output)
    moved.extra_outputs = {k: move(v) for k, v in product.extra_outputs.items()}
    moved.moved()
    return moved, {str(sub): parent for parent, sub in folders.items()}


def bake_shipped(product, sources: dict, blobs: dict):
    """Dask task: bake ``product`` in a scratch folder from input bytes and return its output
    files as bytes keyed by the paths they belong at on the client: ``("ok", report, files)``
    or the error tuple.

    ``sources``: slot -> the path the op reads on the client (its name is kept);
    ``blobs``: slot -> {file name: bytes} of that file and the files beside it that belong
    to it (a cube's face files, mip levels), all laid into one folder per slot.

    The scratch folder lives in the Dask worker's own folder: a worker killed mid-product
    cannot remove it, and Dask purges a dead worker's folder as the next worker starts
    beside it (bakery's local cluster keeps every worker's folder in one that it removes
    when it closes)."""
    with tempfile.TemporaryDirectory(prefix="bakery-dask-", dir=_worker_folder()) as tmp:
        scratch = Path(tmp)
        paths = {}
        for slot, files in blobs.items():
            folder = scratch / "in" / slot
            folder.mkdir(parents=True)
            for name, data in files.items():   # names relative to the input's folder
                (folder / name).parent.mkdir(parents=True, exist_ok=True)
                (folder / name).write_bytes(data)
            paths[slot] = folder / Path(sources[slot]).name
        moved, back = _relocated(product, scratch / "out")
        result = bake_product(moved, paths)
        if result[0] != "ok":
            return result
        report = result[1]

        def home(p: str) -> str:
            q = Path(p)
            return str(Path(back.get(str(q.parent), str(q.parent))) / q.name)

        files = {}
        for p in report.outputs:
            files[home(p)] = Path(p).read_bytes()
        report.outputs = [home(p) for p in report.outputs]
        client = {str(paths[slot]): source for slot, source in sources.items()}
        report.inputs = [client.get(str(p), p) for p in report.inputs]
        return ("ok", report, files)


def _worker_folder() -> str | None:
    """The folder of the Dask worker this runs in (None outside a worker: the system's
    temporary folder)."""
    try:
        from distributed import get_worker

        return get_worker().local_directory
    except (ImportError, ValueError):
        return None


def _held(data: bytes) -> bytes:
    return data


def connect_timeout() -> float:
    """``$BAKERY_DASK_CONNECT_TIMEOUT`` in seconds (a number of seconds or a Dask duration:
    ``20s``, ``1.5m``, ``500ms``; default 20 s)."""
    from dask.utils import parse_timedelta

    text = os.environ.get("BAKERY_DASK_CONNECT_TIMEOUT", "").strip() or "20s"
    try:
        seconds = float(parse_timedelta(text, default="s"))
    except (KeyError, ValueError, TypeError, OverflowError):
        seconds = float("nan")
    if not 0 < seconds < float("inf"):
        raise UsageError(f"BAKERY_DASK_CONNECT_TIMEOUT={text!r} is not a duration",
                         hint="give seconds (20) or a duration with its unit (20s, 1.5m, "
                              "500ms), greater than 0; unset it for 20 s")
    return seconds


#: Exceptions (by class name) that say a task's worker went away, not that its product failed.
WORKER_LOSS = ("KilledWorker", "CommClosedError", "FutureCancelledError", "CancelledError",
               "StreamClosedError")


class DaskExecutor:
    """Products as tasks on a Dask ``distributed`` cluster (see the module docstring)."""

    name = "dask"

    def __init__(self, jobs: int, scheduler: str | None = None, *, shared_fs: bool = False,
                 file_hash=None):
        try:
            import distributed
        except ImportError:
            raise UsageError("--executor dask needs Dask's distributed scheduler",
                             hint="pip install 'bakery[dask]' (or dask[distributed])") from None
        import logging

        self.distributed = distributed
        self.shared_fs = shared_fs
        self.file_hash = file_hash or (lambda p: None)
        self.cluster = None
        self.client = None
        self.scratch: str | None = None   # the local cluster's workers' folders, removed
        self._asked = -1e9
        self._threads = 1
        self.shipped: dict = {}     # sha256 -> the future of those bytes on the cluster
        self.names: dict = {}       # task key -> product name
        timeout = connect_timeout() if scheduler else None
        try:
            if scheduler:
                self.client = distributed.Client(scheduler, timeout=timeout)
            else:
                import dask

                self.scratch = tempfile.mkdtemp(prefix="bakery-dask-")
                # the scheduler's and the workers' folders (dask-scratch-space) go in there;
                # bakery removes it whole, so Dask's own late clean-up of a folder in it
                # (after an interrupt) has nothing to say
                logging.getLogger("distributed.diskutils").setLevel(logging.CRITICAL)
                with dask.config.set({"temporary-directory": self.scratch}):
                    self.cluster = distributed.LocalCluster(
                        n_workers=jobs, threads_per_worker=1, processes=True,
                        dashboard_address=None, silence_logs=logging.ERROR,
                        local_directory=self.scratch)
                self.client = distributed.Client(self.cluster)
        except (ValueError, TypeError) as exc:   # not an address
            self.close()
            if not scheduler:
                raise
            raise UsageError(f"--scheduler {scheduler!r} is not a scheduler address: {exc}",
                             hint="give the address the scheduler prints, such as "
                                  "tcp://host:8786") from None
        except (OSError, TimeoutError) as exc:
            self.close()
            where = scheduler or "a local cluster"
            raise UsageError(f"--executor dask: cannot reach {where}: {exc}",
                             hint="start a scheduler (dask scheduler) and workers "
                                  "(dask worker ADDRESS), then pass --scheduler ADDRESS") \
                from None
        except BaseException:   # interrupted while starting: no cluster left behind
            self.close()
            raise

    @property
    def capacity(self) -> int:
        """Products in flight: two per worker thread (one queued behind each running one
        keeps workers busy); the count of threads asked of the scheduler at most every
        few seconds (workers may join or leave during a run)."""
        import time

        now = time.monotonic()
        if now - self._asked > 5.0:
            self._threads = sum(self.client.nthreads().values()) or 1
            self._asked = now
        return 2 * self._threads

    def _ship(self, path: Path):
        """The future of a file's bytes on the cluster, once per content. Shipped as a task
        whose only work is to hold them (not scattered): the scheduler keeps its lineage, so
        when the worker that held the bytes dies they are made again on another, and the
        products that read them are retried there."""
        sha = self.file_hash(path) or str(path)
        fut = self.shipped.get(sha)
        if fut is None:
            fut = self.shipped[sha] = self.client.submit(
                _held, path.read_bytes(), key=f"bakery-input-{sha}", pure=False)
        return fut

    def submit(self, product, paths: dict, related: dict | None = None):
        """``related``: slot -> the files that make up that input (the outputs of the product
        it names: a cube's faces, mip levels), shipped beside it."""
        import secrets

        key = f"bake-{product.name}-{secrets.token_hex(4)}"
        self.names[key] = product.name
        if self.shared_fs:
            return self.client.submit(bake_product, product, paths, key=key, pure=False)
        from bakery.recipe.plan import companions

        blobs = {}
        for slot, p in paths.items():
            p = Path(p)
            files = [Path(f) for f in (related or {}).get(slot, [])]
            files += [f for f in product.op.slot_files(slot, p, product.params)
                      if f.is_file() and f not in files]       # a UDIM input's tiles
            files += [c for c in companions(p) if c.is_file()]   # a .gltf's buffers
            blobs[slot] = {Path(os.path.relpath(f, p.parent)).as_posix(): self._ship(f)
                           for f in files if not os.path.relpath(f, p.parent).startswith("..")}
        sources = {slot: str(p) for slot, p in paths.items()}
        return self.client.submit(bake_shipped, product, sources, blobs, key=key, pure=False)

    def wait(self, futures) -> set:
        done, _ = self.distributed.wait(list(futures), return_when="FIRST_COMPLETED")
        return set(done)

    def result(self, fut) -> tuple:
        from bakery.io.files import write_bytes_atomic

        name = self.names.pop(fut.key, fut.key)
        try:
            result = fut.result()
        except Exception as exc:  # noqa: BLE001 -- a lost worker, a cancelled task
            return ("error", 1, self._lost(name, exc))
        if self.shared_fs or result[0] != "ok":
            return result
        _, report, files = result
        try:
            for path, data in files.items():
                write_bytes_atomic(path, data)
        except BakeryError as exc:
            return ("error", exc.exit_code, f"{exc.kind}: {exc}")
        return ("ok", report)

    def _lost(self, name: str, exc: Exception) -> str:
        """The message of a product whose task raised ``exc`` outside the op (which returns
        its errors): a worker lost (killed, out of memory, its folder removed) or a task
        cancelled."""
        kind = type(exc).__name__
        if kind == "KilledWorker":
            import dask

            limit = dask.config.get("distributed.scheduler.allowed-failures", 3)
            why = ("its worker died while baking it, on every try (killed, or out of memory; "
                   f"distributed.scheduler.allowed-failures = {limit} retries)")
        elif kind in WORKER_LOSS or isinstance(exc, OSError):
            why = f"its worker was lost while baking it ({kind}: {exc})"
        else:
            why = f"{kind}: {exc}"
        return (f"executor error: product '{name}': {why}\n  hint: see the workers' logs; "
                "rerun to bake it again (finished products are kept)")

    def stop(self) -> None:
        with contextlib.suppress(Exception):   # stopping anyway
            self.client.cancel(list(self.client.futures.values()), force=True)
        self.close()

    def close(self) -> None:
        if self.client is not None:
            with contextlib.suppress(Exception):   # closing anyway
                self.client.close()
        self._close_cluster()

    def _close_cluster(self) -> None:
        if self.cluster is not None:
            with contextlib.suppress(Exception):   # closing anyway
                self.cluster.close()
            self.cluster = None
        if self.scratch is not None:   # what killed or interrupted workers left there
            shutil.rmtree(self.scratch, ignore_errors=True)
            self.scratch = None


def make_executor(kind: str, jobs: int, scheduler: str | None = None, *,
                  shared_fs: bool = False, file_hash=None):
    """The executor named ``kind`` (:data:`EXECUTORS`)."""
    if kind == "local":
        if scheduler or shared_fs:
            raise UsageError("--scheduler and --shared-fs go with --executor dask")
        return LocalExecutor(jobs)
    if kind == "dask":
        return DaskExecutor(jobs, scheduler, shared_fs=shared_fs, file_hash=file_hash)
    raise UsageError(f"unknown executor '{kind}'", hint=f"use one of {', '.join(EXECUTORS)}")


__all__ = ["EXECUTORS", "DaskExecutor", "LocalExecutor", "bake_product", "bake_shipped",
           "make_executor"]
