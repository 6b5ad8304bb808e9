"""Writes that cannot lie (the identity of files is :mod:`bakery.io.paths`).

Every file bakery writes goes through :class:`AtomicFile`:

1. the data is written to a temporary file in the target's folder, named
   ``.{name}.{random}.partial{ext}`` (a short ``.bk{random}.partial{ext}``
   when the target's name is near the file-name limit);
2. the writer's status is checked, the file is flushed and ``fsync``-ed, and
   then checked: where bakery holds the encoded bytes (``expected``: PNG, JPEG,
   KTX2, DDS, meshes, reports...) the file is read back and compared with them
   byte for byte (its size first); a ``verify`` callback checks what a library
   wrote itself (:mod:`bakery.io.encoders`);
3. only then is it renamed over the target (skipped when the target already
   holds the same bytes, so Make and Ninja can stop there), and the folder
   is ``fsync``-ed.

Any failure raises :class:`~bakery.errors.OutputError` (exit 6), removes the
temporary file and leaves an older target intact.

Special targets: a symbolic link is followed (the file it points to is
replaced, atomically, next to itself). FIFOs, character devices and ``-``
(standard output) take text streams (reports, depfiles) directly, written
in one go; an image or mesh is refused there. Folders and other special
files are refused.
"""

from __future__ import annotations

import importlib.util
import os
import re
import secrets
import stat
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from bakery.errors import OutputError, raise_if_interrupted

#: Marker in the names of bakery's temporary files (``bakery clean`` and runs remove leftovers).
TEMP_MARK = ".partial"
#: Longest file name most file systems take (bytes).
NAME_MAX = 255
STDOUT = "-"


def temp_name(target: Path) -> str:
    """The temporary file name for ``target`` (same folder, same extension)."""
    token = secrets.token_hex(4)
    name = f".{target.name}.{token}{TEMP_MARK}{target.suffix}"
    if len(os.fsencode(name)) > NAME_MAX:
        name = f".bk{token}{TEMP_MARK}{target.suffix[:16]}"
    return name


_TEMP_PATTERN = re.compile(r"^\.(?:.+\.[A-Za-z0-9_]{8}|bk[0-9a-f]{8})\.partial(?:\.[^./]*)?$")


def is_temp_name(name: str) -> bool:
    """Whether ``name`` follows bakery's temporary-file naming pattern (this release's and the
    earlier ``mkstemp`` one)."""
    return _TEMP_PATTERN.match(name) is not None


def leftover_temps(folder: str | os.PathLike, outputs=None, older_than: float | None = None
                   ) -> list[Path]:
    """bakery's temporary files in ``folder``: of the output names ``outputs`` (any when None,
    short names included), modified before ``older_than`` (seconds since the epoch) if given."""
    folder = Path(folder)
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return []
    found = []
    for entry in entries:
        if not is_temp_name(entry.name) or not entry.is_file(follow_symlinks=False):
            continue
        if outputs is not None and not any(entry.name.startswith(f".{o}.") for o in outputs) \
                and not entry.name.startswith(".bk"):
            continue
        if older_than is not None:
            try:
                if entry.stat(follow_symlinks=False).st_mtime >= older_than:
                    continue
            except OSError:
                continue
        found.append(Path(entry.path))
    return sorted(found)


def same_bytes(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether two files hold identical bytes (False when either is missing)."""
    try:
        if os.path.getsize(a) != os.path.getsize(b):
            return False
    except OSError:
        return False
    with open(a, "rb") as fa, open(b, "rb") as fb:
        while True:
            ca, cb = fa.read(1 << 20), fb.read(1 << 20)
            if ca != cb:
                return False
            if not ca:
                return True


#: Bytes-like pieces that make a file, in order (no joined copy of the whole file is made).
Chunks = Sequence[bytes | bytearray | memoryview]
#: Bytes read back at a time when a file is compared with what was meant.
COMPARE_BLOCK = 1 << 22


def chunks_size(chunks: Chunks) -> int:
    """Total length in bytes of ``chunks``."""
    return sum(memoryview(c).nbytes for c in chunks)


def first_difference(path: str | os.PathLike, chunks: Chunks) -> int | None:
    """The offset of the first byte where the file ``path`` differs from ``chunks`` joined
    (its length when the file is longer, the file's length when it is shorter), or None
    when it holds exactly those bytes. Read a block at a time, each compared with
    ``memcmp``; raises ``OSError`` when the file cannot be read."""
    offset = 0
    with open(path, "rb", buffering=0) as f:
        for chunk in chunks:
            view = memoryview(chunk).cast("B")
            pos = 0
            while pos < len(view):
                want = view[pos:pos + COMPARE_BLOCK]
                got = _read_exactly(f, len(want))
                if got != want:     # a bytearray compares with any buffer by memcmp
                    return offset + pos + _common_prefix(got, want)
                pos += len(want)
            offset += len(view)
        if f.read(1):
            return offset
    return None


def _common_prefix(a: bytearray, b: memoryview) -> int:
    """How many leading bytes ``a`` and ``b`` share (bisected with ``memcmp``)."""
    lo, hi = 0, min(len(a), len(b))
    view = memoryview(a)
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if view[lo:mid].tobytes() == b[lo:mid].tobytes():
            lo = mid
        else:
            hi = mid - 1
    return lo


def _read_exactly(f, n: int) -> bytearray:
    """Up to ``n`` bytes of the raw file ``f`` (fewer only at its end)."""
    buf = bytearray(n)
    view = memoryview(buf)
    got = 0
    while got < n:
        k = f.readinto(view[got:])
        if not k:
            del view
            del buf[got:]
            break
        got += k
    return buf


def same_as_chunks(path: str | os.PathLike, chunks: Chunks) -> bool:
    """Whether the file ``path`` holds exactly ``chunks`` joined (False when missing)."""
    try:
        if os.path.getsize(path) != chunks_size(chunks):
            return False
        return first_difference(path, chunks) is None
    except OSError:
        return False


def check_read_back(tmp: str | os.PathLike, chunks: Chunks, asked: str | os.PathLike) -> None:
    """Refuse (:class:`OutputError`) the just-written, ``fsync``-ed file ``tmp`` unless it
    reads back as exactly ``chunks``: its size first (a short write, a full disk), then
    every byte (``asked``: the target named in the message)."""
    want = chunks_size(chunks)
    size = os.path.getsize(tmp)
    if size != want:
        raise OutputError(f"cannot write {asked}: only {size} of {want} bytes reached the disk"
                          if size < want else
                          f"cannot write {asked}: the file reads back as {size} bytes, "
                          f"{want} were written",
                          hint="is the disk full? The older file (if any) is intact")
    where = first_difference(tmp, chunks)
    if where is not None:
        raise OutputError(f"cannot write {asked}: the file reads back different from the "
                          f"bytes written (first at byte {where} of {want})",
                          hint="the disk or file system is failing, or another program "
                               "wrote to the file; the older file (if any) is intact")


def _fsync_path(path: str | os.PathLike, directory: bool = False) -> None:
    fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def resolve_target(path: str | os.PathLike) -> Path:
    """The regular file a write to ``path`` replaces: links followed, special files refused."""
    path = Path(path)
    real = Path(os.path.realpath(path))
    try:
        st = os.stat(real)
    except (FileNotFoundError, NotADirectoryError):
        return real   # the folder part is checked when the temporary file is made
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror}") from exc
    if stat.S_ISDIR(st.st_mode):
        raise OutputError(f"cannot write {path}: it is a folder",
                          hint="give a file name, not a folder")
    if not stat.S_ISREG(st.st_mode):
        raise OutputError(f"cannot write {path}: it is a special file (FIFO, device or socket)",
                          hint="bakery writes images and meshes to regular files only")
    return real


def is_stream(path: str | os.PathLike) -> bool:
    """Whether ``path`` is ``-``, a FIFO or a character device (written as a stream)."""
    if str(path) == STDOUT:
        return True
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return stat.S_ISFIFO(mode) or stat.S_ISCHR(mode)


class AtomicFile:
    """``with AtomicFile(target, verify=check) as tmp:`` write ``tmp``; see the module docs.

    ``expected`` (the bytes-like pieces the file must hold, in order): after the file is
    complete and ``fsync``-ed it is read back and compared with them
    (:func:`check_read_back`). ``verify(tmp)`` runs after that, before the file replaces
    the target; it raises :class:`OutputError` when the file is not what was meant.
    ``changed`` says afterwards whether the target's bytes changed.
    """

    def __init__(self, target: str | os.PathLike,
                 verify: Callable[[str], None] | None = None, *,
                 expected: Chunks | None = None):
        self.asked = Path(target)
        self.target = resolve_target(target)
        self.verify = verify
        self.expected = expected
        self.tmp: str | None = None
        self.changed = False

    def __enter__(self) -> str:
        folder = self.target.parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
            self.tmp = str(folder / temp_name(self.target))
            self._fd: int | None = os.open(self.tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL,
                                           0o600)
            if not _lock(self._fd, exclusive=True):   # no locks here: an open file would
                os.close(self._fd)                     # only stand in the rename's way
                self._fd = None
        except OSError as exc:
            raise OutputError(f"cannot write into folder {folder}: {exc.strerror}",
                              hint="choose an output path in a folder you can write") from exc
        return self.tmp

    def __exit__(self, exc_type, exc, tb) -> None:
        assert self.tmp is not None
        try:
            self._finish(exc_type)
        finally:
            if self._fd is not None:
                os.close(self._fd)   # releases the lock, after the rename or the removal

    def _finish(self, exc_type) -> None:
        if exc_type is not None:
            remove_quietly(self.tmp)
            return
        try:
            _fsync_path(self.tmp)
            if self.expected is not None:
                check_read_back(self.tmp, self.expected, self.asked)
            if self.verify is not None:
                self.verify(self.tmp)
            raise_if_interrupted()   # nothing is committed once a signal has arrived
            if same_bytes(self.tmp, self.target) if self.expected is None else \
                    same_as_chunks(self.target, self.expected):
                os.unlink(self.tmp)
                return
            umask = os.umask(0)
            os.umask(umask)
            os.chmod(self.tmp, 0o666 & ~umask)
            os.replace(self.tmp, self.target)
            self.changed = True
            _fsync_path(self.target.parent, directory=True)
        except OSError as err:
            remove_quietly(self.tmp)
            raise OutputError(f"cannot write {self.asked}: {err.strerror}",
                              hint=_hint(err)) from err
        except BaseException:
            remove_quietly(self.tmp)
            raise


def _lock(fd: int, *, exclusive: bool) -> bool:
    """An advisory ``flock`` on ``fd`` without waiting; whether it was taken (False where
    locks do not exist)."""
    try:
        import fcntl
    except ImportError:   # pragma: no cover - not POSIX
        return False
    try:
        fcntl.flock(fd, (fcntl.LOCK_EX if exclusive else fcntl.LOCK_SH) | fcntl.LOCK_NB)
        return True
    except OSError:
        return False


def temp_in_use(path: str | os.PathLike) -> bool:
    """Whether a live process is writing the temporary file ``path``: its
    :class:`AtomicFile` holds a lock on it until the file is renamed or removed (a killed
    writer's lock goes with it). A file that cannot be opened counts as in use."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return os.path.lexists(path)
    if importlib.util.find_spec("fcntl") is None:   # pragma: no cover - not POSIX: no locks,
        os.close(fd)                                  # the age alone decides
        return False
    try:
        return not _lock(fd, exclusive=False)
    finally:
        os.close(fd)


def _hint(err: OSError) -> str | None:
    import errno

    if err.errno in (errno.ENOSPC, errno.EDQUOT):
        return "the disk is full: free some space; the older file (if any) is intact"
    if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "choose an output path in a folder you can write"
    return None


def remove_quietly(path: str | os.PathLike) -> None:
    try:
        os.unlink(path)
    except OSError:
        pass


def write_chunks(tmp: str, asked: str | os.PathLike, chunks: Chunks) -> None:
    """Write ``chunks`` in order into the file ``tmp`` (an :class:`AtomicFile`'s), every
    write's status checked (:class:`OutputError` naming ``asked``)."""
    try:
        with open(tmp, "wb") as f:
            f.writelines(chunks)
            f.flush()
    except OSError as exc:
        raise OutputError(f"cannot write {asked}: {exc.strerror}", hint=_hint(exc)) from exc


def write_bytes_atomic(path: str | os.PathLike, data: bytes | Chunks) -> bool:
    """Write ``data`` (bytes, or the bytes-like pieces of the file in order) to ``path``
    atomically: written, ``fsync``-ed, read back and compared byte for byte
    (:func:`check_read_back`) before it replaces anything; returns whether it changed."""
    chunks = [data] if isinstance(data, (bytes, bytearray, memoryview)) else list(data)
    writer = AtomicFile(path, expected=chunks)
    with writer as tmp:
        write_chunks(tmp, path, chunks)
    return writer.changed


def write_text(path: str | os.PathLike, text: str) -> bool:
    """Write UTF-8 ``text``: to standard output for ``-``, straight into a FIFO or character
    device, else atomically (:func:`write_bytes_atomic`)."""
    data = text.encode("utf-8")
    if str(path) == STDOUT:
        sys.stdout.write(text)
        sys.stdout.flush()
        return True
    if is_stream(path):
        try:
            with open(path, "wb") as f:
                f.write(data)
        except OSError as exc:
            raise OutputError(f"cannot write {path}: {exc.strerror}") from exc
        return True
    return write_bytes_atomic(path, data)


def check_path_text(path: str, what: str) -> None:
    """Refuse a path the file system cannot take: NUL bytes, too long names or paths."""
    if len(path) <= 63 and "\0" not in path:   # cannot break either limit (4 bytes a char)
        return
    from bakery.errors import UsageError

    if "\0" in path:
        raise UsageError(f"{what} path {path!r} contains a NUL character")
    raw = os.fsencode(path)
    if len(raw) >= 4096:
        raise UsageError(f"{what} path is {len(raw)} bytes long: longer than the system allows",
                         hint="use a path shorter than 4096 bytes")
    long = next((p for p in raw.split(b"/") if len(p) > NAME_MAX), None)
    if long is not None:
        raise UsageError(f"{what} path has a name of {len(long)} bytes: {os.fsdecode(long)[:40]}...",
                         hint=f"file and folder names take at most {NAME_MAX} bytes")
