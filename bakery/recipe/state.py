"""What the last runs of a recipe left: memoised file hashes and each product's key and outputs.

Stored as JSON in ``.RECIPE.bakery-state.json`` beside the recipe (one file
per recipe, so several recipes in one folder never share one), written
atomically. Whatever is on disk is validated on load: a state that is not
JSON or not of the expected shape is set aside (renamed to
``... .bakery-state.json.bad``, with a one-line warning) and the run goes on
as if there were none; the cost is a rebuild.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
from pathlib import Path

STATE_SUFFIX = ".bakery-state.json"
STATE_FORMAT = 2
#: Largest state file read (bytes); a larger one is set aside.
MAX_STATE_BYTES = 256 << 20


def _read_own(path: Path, limit: int) -> bytes:
    """The bytes of one of bakery's own files beside the recipe (the state, its journal),
    read without following a link or blocking on a FIFO; :class:`OSError` when it is a link
    or not a regular file, :class:`ValueError` beyond ``limit`` bytes."""
    import stat

    fd = os.open(path, os.O_RDONLY | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise OSError(f"{path} is not a regular file")
        chunks, size = [], 0
        while chunk := os.read(fd, 1 << 20):
            chunks.append(chunk)
            size += len(chunk)
            if size > limit:
                raise ValueError("too large")
        return b"".join(chunks)
    finally:
        os.close(fd)


def state_path(recipe_path: Path, folder: Path | None = None) -> Path:
    """The state file of the recipe ``recipe_path`` (in ``folder``, by default beside it)."""
    return (folder or recipe_path.parent) / f".{recipe_path.name}{STATE_SUFFIX}"


def _valid_product(entry) -> bool:
    return (isinstance(entry, dict) and all(isinstance(entry.get(k), str) for k in
                                            ("op", "bakery", "params", "inputs", "key"))
            and isinstance(entry.get("outputs"), dict)
            and all(isinstance(p, str) and (isinstance(st, list) and len(st) == 2
                                            and all(isinstance(x, int) for x in st))
                    for p, st in entry["outputs"].items()))


def _valid_file(memo) -> bool:
    return (isinstance(memo, list) and len(memo) == 3 and isinstance(memo[0], int)
            and isinstance(memo[1], int) and isinstance(memo[2], str))


class State:
    """Memoised file hashes (by size and modification time) and what each product produced.

    ``warning`` says what was set aside on load (None when the state was fine or absent).
    """

    def __init__(self, path: Path, *, lock: bool = True):
        self.path = path
        self.files: dict = {}
        self.products: dict = {}
        self.warning: str | None = None
        self._seen: dict[str, str] = {}
        self._recorded: dict = {}   # what this object recorded (laid over the disk on save)
        if lock:
            with self._locked():
                self._load(path)
        else:
            self._load(path)

    def _load(self, path: Path) -> None:
        if not os.path.lexists(path):
            self._replay()
            return
        problem = None
        try:
            data = json.loads(_read_own(path, MAX_STATE_BYTES))
        except (OSError, ValueError, RecursionError) as exc:
            problem = f"unreadable ({type(exc).__name__})"
        else:
            if not isinstance(data, dict) or data.get("format") != STATE_FORMAT:
                problem = "of another shape or format"
            else:
                files, products = data.get("files"), data.get("products")
                if not isinstance(files, dict) or not isinstance(products, dict) or \
                        not all(_valid_file(v) for v in files.values()) or \
                        not all(_valid_product(v) for v in products.values()):
                    problem = "of another shape"
                else:
                    self.files, self.products = files, products
                    self._replay()
        if problem:
            try:
                os.unlink(self.journal)   # it belonged to the state set aside
            except OSError:
                pass
            aside = path.with_name(path.name + ".bad")
            try:
                os.replace(path, aside)
                self.warning = (f"the state {path} was {problem}: set aside as {aside.name}; "
                                "everything is rebuilt")
            except OSError:
                self.warning = f"the state {path} was {problem}: ignored; everything is rebuilt"

    @property
    def journal(self) -> Path:
        """Where finished products are appended during a run (compacted by :meth:`save`)."""
        return self.path.with_name(self.path.name + ".journal")

    def _replay(self) -> None:
        """Apply the journal a run left (killed before it compacted); a torn line ends it."""
        try:
            lines = _read_own(self.journal, MAX_STATE_BYTES).splitlines()
        except (OSError, ValueError):   # none, a link or a special file: nothing to replay
            return
        for line in lines:
            try:
                item = json.loads(line)
                name, entry = item["product"], item["entry"]
            except (ValueError, KeyError, TypeError, RecursionError):
                break
            if not isinstance(name, str) or not (entry is None or _valid_product(entry)):
                break
            if entry is None:
                self.products.pop(name, None)
            else:
                self.products[name] = entry

    @contextlib.contextmanager
    def _locked(self):
        """An exclusive lock on the state (``... .bakery-state.json.lock`` beside it) while
        the journal is appended to or the state rewritten: two runs of one recipe at once
        never lose each other's records. A lock that is a symbolic link or not a regular
        file is refused (:class:`OutputError`), never followed. Where locks are unavailable
        (a read-only folder), runs go unlocked."""
        import errno
        import stat

        from bakery.errors import OutputError

        try:
            import fcntl
        except ImportError:   # pragma: no cover - not POSIX
            yield
            return
        path = self.path.with_name(self.path.name + ".lock")
        refused = OutputError(f"the state lock {path} is a symbolic link or special file: "
                              "bakery does not follow it", hint="remove it; bakery makes its "
                              "own lock file there")
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK
                         | os.O_CLOEXEC, 0o644)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise refused from None
            yield
            return
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            os.close(fd)
            raise refused
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)   # releases the lock

    def record(self, name: str, entry: dict | None) -> None:
        """Note that product ``name`` finished (``entry``) or failed (None): kept in memory and
        appended to the journal at once, so a killed run still leaves what finished; the cost
        does not grow with the recipe."""
        if entry is None:
            self.products.pop(name, None)
        else:
            self.products[name] = entry
        self._recorded[name] = entry
        line = json.dumps({"product": name, "entry": entry}, sort_keys=True) + "\n"
        import stat

        try:
            with self._locked():
                fd = os.open(self.journal, os.O_WRONLY | os.O_APPEND | os.O_CREAT
                             | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, 0o644)
                try:   # a link or special file is never written through
                    if stat.S_ISREG(os.fstat(fd).st_mode):
                        os.write(fd, line.encode("utf-8"))
                finally:
                    os.close(fd)
        except OSError:
            pass   # the state is saved whole at the end of the run anyway

    def file_hash(self, path: Path) -> str:
        """The SHA-256 of a file's bytes, memoised by its size and modification time (and for
        the life of this object: an input shared by many products is looked at once)."""
        key = str(path)
        if key in self._seen:
            return self._seen[key]
        st = path.stat()
        memo = self.files.get(key)
        if memo and memo[0] == st.st_size and memo[1] == st.st_mtime_ns:
            self._seen[key] = memo[2]
            return memo[2]
        h = hashlib.sha256()
        with open(path, "rb") as f:
            for chunk in iter(lambda: f.read(1 << 20), b""):
                h.update(chunk)
        digest = h.hexdigest()
        self.files[key] = [st.st_size, st.st_mtime_ns, digest]
        self._seen[key] = digest
        return digest

    def save(self) -> None:
        """Write the whole state atomically and drop the journal it now contains.

        Under the lock, what is on disk now (another run of the recipe may have saved or
        journalled meanwhile) is read again and this run's own records are laid over it, so
        concurrent runs keep each other's products."""
        from bakery.io.files import write_text

        with self._locked():
            disk = State(self.path, lock=False) if (self._recorded or self.files) else None
            if disk is not None and disk.warning is None:
                files = {**disk.files, **self.files}
                products = dict(disk.products)
                for name, entry in self._recorded.items():
                    if entry is None:
                        products.pop(name, None)
                    else:
                        products[name] = entry
                self.files, self.products = files, products
            if os.path.islink(self.path):   # bakery's own file: a link is replaced, not
                os.unlink(self.path)          # written through
            write_text(self.path, json.dumps({"format": STATE_FORMAT, "files": self.files,
                                              "products": self.products},
                                             indent=1, sort_keys=True) + "\n")
            try:
                os.unlink(self.journal)
            except OSError:
                pass
        self._recorded = {}


def file_stamp(path: str) -> list | None:
    """``[size, mtime_ns]`` of a file, or None when it is missing."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]
