"""A shared cache of baked products: content-addressed, safe to share between machines.

A cache is a folder (local, or on a network share that several machines and CI mount), or
an HTTP server speaking Bazel's remote-cache protocol (:class:`HttpCache`); both are laid
out as Bazel's disk cache is:

* ``cas/ab/abcdef...`` holds file contents by their SHA-256 (the blob's name *is* its hash);
* ``ac/12/1234...json`` holds one manifest per product key: the files the product wrote
  (paths relative to the recipe's folder, each with its SHA-256 and size) and the product's
  report.

The key (:func:`cache_key`) is the product's content key (op and its version, normalised
parameters, output paths relative to the recipe, the content hashes of its inputs, bakery's
version) together with the versions of the libraries whose bytes end up in outputs
(OpenImageIO's encoders, the block encoders, numpy, ...): a machine with another encoder
never serves or takes another's bytes.

Writes are atomic (temporary file, then rename) and safe under concurrent writers: blobs
are immutable and named by content, two writers of one manifest write the same bytes, and a
manifest is written only after every blob it names.

A cache is written by other machines, so nothing read from it is trusted. A restore writes
exactly the files the product declares it writes (known from its declaration before it
runs: its outputs, mip levels, faces and extra outputs), each once, inside the recipe's
folder (no symbolic link is followed out of it), and nothing else; a manifest naming any
other set of files is refused. Blobs and manifests are read as regular files only (a
symbolic link, FIFO or device in the cache is corrupt), never past the size the manifest
declares, and every blob is hashed as it is streamed into a temporary file beside its
target, renamed into place only when every file of the entry checked out. A corrupt entry
(a bad hash or size, a truncated, missing or special blob, a manifest of another shape or
naming other files, a report other than a bake stores: :func:`report_from_manifest`, checked
before any file is restored) is never served; it is removed and the product is baked and stored
again. Over HTTP every read has a timeout and every request a deadline; a server that
misbehaves turns the cache off for the run (one warning) and products are baked.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import hashlib
import json
import math
import os
import stat
import time
from dataclasses import dataclass
from pathlib import Path

from bakery.errors import OutputError, UsageError
from bakery.io.files import is_temp_name
from bakery.report import Report

CACHE_FORMAT = 1
#: Libraries whose versions are part of every cache key (their bytes reach the outputs).
KEY_LIBRARIES = ("numpy", "scipy", "scikit-image", "OpenImageIO", "xatlas", "trimesh", "numba",
                 "etcpak", "zstandard", "fpng", "isal", "Pillow", "embreex")
#: A blob younger than this is never removed by ``gc`` (a writer may be about to name it).
GC_GRACE_S = 3600.0
#: The largest manifest read (bytes); a larger one is corrupt.
MAX_MANIFEST_BYTES = 16 << 20
#: The largest file an entry may hold (bytes); a manifest declaring a larger one is corrupt.
MAX_BLOB_BYTES = 64 << 30
#: Bytes read or written at a time.
CHUNK = 1 << 20


@functools.lru_cache(maxsize=1)
def library_versions() -> dict:
    """Installed versions of :data:`KEY_LIBRARIES` (``"absent"`` for one not installed)."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in KEY_LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


def cache_key(content_key: str) -> str:
    """The cache key of a product whose content key is ``content_key``."""
    text = json.dumps({"format": CACHE_FORMAT, "key": content_key,
                       "libraries": library_versions()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def file_sha256(path: str | os.PathLike) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class Hit:
    """A manifest found in the cache: ``files`` (relative path, sha256, size) and ``report``
    (a :class:`~bakery.report.Report` rebuilt by :func:`report_from_manifest`)."""

    key: str
    files: list
    report: Report


#: A report read from a cache: the most items one of its lists or tables holds, the most
#: characters one of its texts (a name, a setting, a warning) holds.
MAX_REPORT_ITEMS = 1000
MAX_REPORT_TEXT = 16384
#: The longest stage or bake a cached report may say it took (seconds; a year).
MAX_REPORT_SECONDS = 366 * 86400.0


def _text(value) -> bool:
    return isinstance(value, str) and len(value) <= MAX_REPORT_TEXT


def _number(value) -> bool:
    """A float that is not NaN (a figure may be infinite: the PSNR of a level stored
    losslessly is +inf) or an int of 64 bits; never a bool."""
    return ((type(value) is float and not math.isnan(value))
            or (type(value) is int and -(1 << 63) <= value < 1 << 63))


def _seconds(value) -> bool:
    """A duration: a number of seconds from 0 to :data:`MAX_REPORT_SECONDS`."""
    return _number(value) and 0 <= value <= MAX_REPORT_SECONDS


def _scalar(value) -> bool:
    return value is None or type(value) is bool or _number(value) or _text(value)


def _setting(value) -> bool:
    """A setting: a scalar or a list of them (``axes``, per-level values)."""
    return _scalar(value) or (isinstance(value, list) and len(value) <= MAX_REPORT_ITEMS
                              and all(_scalar(v) for v in value))


def _table(value, check) -> bool:
    """A dict of at most :data:`MAX_REPORT_ITEMS` text keys whose values pass ``check``."""
    return (isinstance(value, dict) and len(value) <= MAX_REPORT_ITEMS
            and all(_text(k) and check(v) for k, v in value.items()))


def _nested(check, depth: int):
    """A check of a value that passes ``check`` or is a table (:func:`_table`) of such
    values, nested at most ``depth`` levels."""
    if depth == 0:
        return check
    inner = _nested(check, depth - 1)
    return lambda value: check(value) or _table(value, inner)


def _texts(value) -> bool:
    return isinstance(value, list) and len(value) <= MAX_REPORT_ITEMS and all(map(_text, value))


def _level(value) -> bool:
    """One mip level's row: its ``level`` (a count from 0), ``size`` (``WxH``) and figures."""
    return (_table(value, _scalar) and type(value.get("level")) is int
            and value["level"] >= 0 and _text(value.get("size")))


#: What each field of a :class:`~bakery.report.Report` holds, as ``Report.to_dict`` writes it.
_REPORT_FIELDS = {
    "command": _text,
    "inputs": _texts,
    "outputs": _texts,
    # a setting may be a table of them (the id map's colours), a tile's table of those (a
    # UDIM bake's); a figure a tile's table of figures
    "settings": lambda v: _table(v, _nested(_setting, 2)),
    "figures": lambda v: _table(v, _nested(_number, 1)),
    "counts": lambda v: _table(v, _number),
    "timings": lambda v: _table(v, _seconds),
    "warnings": _texts,
    "levels": lambda v: (isinstance(v, list) and len(v) <= MAX_REPORT_ITEMS
                         and all(map(_level, v))),
    "wall_seconds": lambda v: v is None or _seconds(v),
}


def report_from_manifest(data) -> Report | None:
    """The :class:`~bakery.report.Report` a manifest's ``report`` holds, or None when it is of
    another shape: not a dict, without ``command``, a field Report does not have, or a field
    holding other than what a bake stores there (texts, tables of text to numbers, numbers
    never NaN, seconds from 0 to :data:`MAX_REPORT_SECONDS`, settings in tables two levels
    deep and figures one (a UDIM tile's), ...; at most :data:`MAX_REPORT_ITEMS` items
    and :data:`MAX_REPORT_TEXT` characters each). Every report served from a cache is made
    here, so whatever renders or sums it later holds what a bake would."""
    if not (isinstance(data, dict) and "command" in data
            and all(k in _REPORT_FIELDS and _REPORT_FIELDS[k](v) for k, v in data.items())):
        return None
    return Report(**copy.deepcopy(data))   # sharing nothing with ``data``


def _manifest_report(data, key: str) -> Report | None:
    """The report of the manifest ``data`` of ``key`` (:func:`report_from_manifest`) when
    the manifest has the shape of one, else None."""
    if not (isinstance(data, dict) and data.get("format") == CACHE_FORMAT
            and data.get("key") == key and isinstance(data.get("files"), list) and data["files"]
            and all(isinstance(f, dict) and isinstance(f.get("path"), str) and f["path"]
                    and not os.path.isabs(f["path"]) and ".." not in Path(f["path"]).parts
                    and isinstance(f.get("sha256"), str) and len(f["sha256"]) == 64
                    and all(c in "0123456789abcdef" for c in f["sha256"])
                    and type(f.get("size")) is int and 0 <= f["size"] <= MAX_BLOB_BYTES
                    for f in data["files"])):
        return None
    return report_from_manifest(data.get("report"))


# ------------------------------------------------------------------ what a product writes

def _relative(path, root: Path) -> str | None:
    """``path`` relative to ``root`` (POSIX spelling), None when it is not under it."""
    rel = os.path.relpath(os.path.abspath(path), os.path.abspath(root))
    if rel == os.curdir or rel == os.pardir or rel.startswith(os.pardir + os.sep):
        return None
    return Path(rel).as_posix()


def inside(path: Path, root: Path) -> bool:
    """Whether ``path``, its symbolic links followed, is a file inside the folder ``root``."""
    real, top = os.path.realpath(path), os.path.realpath(root)
    return real != top and os.path.commonpath([real, top]) == top


@dataclass
class Declared:
    """The files a product writes, relative to the recipe's folder: ``files`` (known paths)
    and ``mips`` (level-0 files whose levels ``_mip1`` ... down to 1x1 follow)."""

    files: list
    mips: list


def declared_files(outputs, root: Path) -> Declared | None:
    """What a product whose declaration lists ``outputs`` (paths and
    :class:`~bakery.registry.MipFamily`, as ``Product.all_outputs``) writes, relative to
    ``root``; None when one is outside ``root`` (such a product is not cached)."""
    from bakery.registry import MipFamily

    files, mips = [], []
    for item in outputs:
        family = isinstance(item, MipFamily)
        rel = _relative(item.base if family else item, root)
        if rel is None:
            return None
        (mips if family else files).append(rel)
    return Declared(files, mips)


def _mip_name(base: str, level: int) -> str:
    from bakery.values import mip_path

    return mip_path(Path(base), level).as_posix()


def mip_levels(width: int, height: int) -> int:
    """Mip levels below a ``width`` x ``height`` level 0, halving (rounding up) to 1x1."""
    return (max(width, height) - 1).bit_length()


def entry_levels(paths: list, declared: Declared) -> dict | None:
    """The mip levels below each of ``declared.mips`` when ``paths`` (relative, as in a
    manifest) are exactly the declared files, each once, and levels ``_mip1`` ... ``_mipK``
    of each mip base; None for any other list."""
    if len(set(paths)) != len(paths) or not set(declared.files) <= set(paths):
        return None
    rest = set(paths) - set(declared.files)
    levels = {}
    for base in declared.mips:
        k = 0
        while _mip_name(base, k + 1) in rest:
            k += 1
            rest.discard(_mip_name(base, k))
        levels[base] = k
    return None if rest else levels


# ------------------------------------------------------------------ reading safely

class _Corrupt(Exception):
    """An entry, or one of its blobs, is not what its manifest says."""


def _open_regular(path: Path) -> tuple[int, os.stat_result]:
    """A descriptor on ``path`` when it is a regular file (never following a symbolic link
    nor blocking on a FIFO), with its status; _Corrupt for anything else, FileNotFoundError
    when it is missing."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | \
        getattr(os, "O_CLOEXEC", 0)
    if not stat.S_ISREG(os.lstat(path).st_mode):   # a device is never even opened
        raise _Corrupt(f"{path}: not a regular file")
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise
    except OSError as exc:   # ELOOP (a link), a device that will not open, ...
        raise _Corrupt(f"{path}: {exc.strerror}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise _Corrupt(f"{path}: not a regular file")
    return fd, st


def _read_regular(path: Path, limit: int) -> bytes:
    """The bytes of the regular file ``path`` (_Corrupt when it is not one, or holds more
    than ``limit`` bytes)."""
    fd, st = _open_regular(path)
    with open(fd, "rb") as f:
        if st.st_size > limit:
            raise _Corrupt(f"{path}: larger than {limit} bytes")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise _Corrupt(f"{path}: larger than {limit} bytes")
    return data


def _copy_checked(read, dst, f: dict) -> None:
    """Stream ``read(n)`` (returns at most n bytes, b"" at the end) into the file ``dst``,
    never reading more than the declared ``f["size"]`` plus one byte; _Corrupt unless the
    bytes are exactly ``f["size"]`` long and hash to ``f["sha256"]``."""
    h = hashlib.sha256()
    left = f["size"] + 1
    while left > 0:
        chunk = read(min(CHUNK, left))
        if not chunk:
            break
        left -= len(chunk)
        if left <= 0:
            raise _Corrupt(f"blob {f['sha256']}: longer than {f['size']} bytes")
        h.update(chunk)
        try:
            dst.write(chunk)
        except OSError as exc:
            raise OutputError(f"cannot write {dst.name}: {exc.strerror}",
                              hint="is the disk full?") from exc
    if left != 1 or h.hexdigest() != f["sha256"]:
        raise _Corrupt(f"blob {f['sha256']}: other bytes than the manifest says")


def _write_into(path: Path, data=None, src=None) -> None:
    """Write ``data`` (or the bytes of the file ``src``) as the cache file ``path``: a
    temporary file in its folder renamed over it (a link or special file at ``path`` is
    replaced, never followed)."""
    from bakery.io.files import remove_quietly, temp_name

    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / temp_name(path)
    try:
        with open(tmp, "xb") as out:
            if src is None:
                out.write(data)
            else:
                with open(src, "rb") as f:
                    out.writelines(iter(lambda: f.read(CHUNK), b""))
            out.flush()
            os.fsync(out.fileno())
        os.replace(tmp, path)
    except BaseException:
        remove_quietly(tmp)
        raise


class _Restoring:
    """What both caches share: a restore stages every file of an entry (each checked as it
    streams) before any is renamed into place."""

    corrupt: int

    def _fetch_blob(self, f: dict, dst) -> None:   # pragma: no cover - abstract
        raise NotImplementedError

    def _refuse(self, hit: Hit, f: dict | None) -> None:   # pragma: no cover - abstract
        raise NotImplementedError

    def restore(self, hit: Hit, root: Path, outputs) -> bool:
        """Write the entry's files under ``root`` when they are exactly what the product
        declares (``outputs``, as ``Product.all_outputs``); each is hashed as it streams into
        a temporary file beside its target, and all are renamed into place once every one
        checked out (a file that already holds the bytes is left alone). On any mismatch
        the entry is refused (removed where the cache allows) and False returned: the
        product must be baked."""
        from bakery.io import images
        from bakery.io.files import AtomicFile

        declared = declared_files(outputs, root)
        levels = None if declared is None else entry_levels([f["path"] for f in hit.files],
                                                             declared)
        if levels is None or not all(inside(root / f["path"], root) for f in hit.files):
            self._refuse(hit, None)
            return False
        current = None
        try:
            with contextlib.ExitStack() as stack:
                staged = {}
                for current in hit.files:
                    tmp = stack.enter_context(AtomicFile(root / current["path"]))
                    with open(tmp, "wb") as dst:
                        self._fetch_blob(current, dst)
                    staged[current["path"]] = tmp
                current = None
                for base, k in levels.items():
                    if base not in staged:
                        raise _Corrupt(f"{base}: mip levels without their level 0")
                    try:
                        info = images.read_info(staged[base])
                    except Exception:   # noqa: BLE001 - whatever the bytes, not a level 0
                        raise _Corrupt(f"{base}: not an image") from None
                    if k != mip_levels(info.width, info.height):
                        raise _Corrupt(f"{base}: {k} mip levels, not "
                                       f"{mip_levels(info.width, info.height)}")
        except (_Corrupt, FileNotFoundError):
            self._refuse(hit, current)
            return False
        return True


# ------------------------------------------------------------------ a folder

class DirectoryCache(_Restoring):
    """The cache in folder ``root`` (made on first store); see the module docstring."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)
        if self.root.exists() and not self.root.is_dir():
            raise UsageError(f"--cache {root} is not a folder",
                             hint="give a folder (it is made if missing)")
        self.corrupt = 0   # entries found corrupt (and removed) by this object

    def __str__(self) -> str:
        return str(self.root)

    def _manifest(self, key: str) -> Path:
        return self.root / "ac" / key[:2] / f"{key}.json"

    def _blob(self, sha: str) -> Path:
        return self.root / "cas" / sha[:2] / sha

    # ------------------------------------------------------------------ reading

    def lookup(self, key: str) -> Hit | None:
        """The entry of ``key``, or None (missing, or of another shape: then removed)."""
        path = self._manifest(key)
        try:
            data = json.loads(_read_regular(path, MAX_MANIFEST_BYTES))
        except FileNotFoundError:
            return None
        except (_Corrupt, OSError, ValueError, RecursionError):
            data = None
        report = _manifest_report(data, key)
        if report is None:
            self._drop(path)
            return None
        try:
            os.utime(path, follow_symlinks=False)   # last use, for gc's least-recently-used order
        except (OSError, NotImplementedError):
            pass
        return Hit(key, data["files"], report)

    def _fetch_blob(self, f: dict, dst) -> None:
        fd, st = _open_regular(self._blob(f["sha256"]))
        with open(fd, "rb") as src:
            if st.st_size != f["size"]:
                raise _Corrupt(f"blob {f['sha256']}: {st.st_size} bytes, not {f['size']}")
            _copy_checked(src.read, dst, f)

    def _refuse(self, hit: Hit, f: dict | None) -> None:
        self._drop(self._manifest(hit.key))
        if f is not None:
            self._drop(self._blob(f["sha256"]))

    # ------------------------------------------------------------------ writing

    def store(self, key: str, files: list[Path], root: Path, report: dict) -> None:
        """Store the files a product wrote (paths under ``root``) and its report as the entry
        of ``key``: blobs first, the manifest last, each atomically."""
        entries = []
        for path in files:
            sha = file_sha256(path)
            size = path.stat().st_size
            blob = self._blob(sha)
            try:
                st = os.lstat(blob)
                whole = stat.S_ISREG(st.st_mode) and st.st_size == size
            except FileNotFoundError:
                whole = False
            if not whole:
                _write_into(blob, src=path)
            entries.append({"path": Path(os.path.relpath(path, root)).as_posix(),
                            "sha256": sha, "size": size})
        manifest = {"format": CACHE_FORMAT, "key": key, "files": entries, "report": report,
                    "stored": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        _write_into(self._manifest(key), (json.dumps(manifest, indent=1, sort_keys=True)
                                          + "\n").encode())

    def _drop(self, path: Path) -> None:
        from bakery.io.files import remove_quietly

        if os.path.lexists(path):
            self.corrupt += 1
        remove_quietly(path)

    # ------------------------------------------------------------------ upkeep

    def _present(self) -> None:
        if not self.root.is_dir():
            raise UsageError(f"{self.root}: no such cache folder",
                             hint="check the path (bakery bake --cache DIR makes the folder "
                                  "when it first stores a product)")

    def _entries(self, folder: str, suffix: str) -> tuple[list, list]:
        """(path, lstat) of the regular files named ``*suffix`` one folder down in ``folder``
        (least recently modified first), and the other things there (links, FIFOs, ...).
        A subfolder that is a symbolic link is not entered."""
        regular, other = [], []
        try:
            subfolders = [e for e in os.scandir(self.root / folder)
                          if e.is_dir(follow_symlinks=False)]
        except FileNotFoundError:
            return [], []
        except OSError as exc:
            raise OutputError(f"cannot read {self.root / folder}: {exc.strerror}") from exc
        for sub in subfolders:
            try:
                found = list(os.scandir(sub.path))
            except FileNotFoundError:   # removed meanwhile
                continue
            except OSError as exc:
                raise OutputError(f"cannot read {sub.path}: {exc.strerror}") from exc
            for e in found:
                if not e.name.endswith(suffix) or is_temp_name(e.name):
                    continue
                try:
                    st = e.stat(follow_symlinks=False)
                except FileNotFoundError:   # removed meanwhile (another gc)
                    continue
                if stat.S_ISREG(st.st_mode):
                    regular.append((Path(e.path), st))
                elif not stat.S_ISDIR(st.st_mode):
                    other.append(Path(e.path))
        regular.sort(key=lambda e: (e[1].st_mtime, str(e[0])))
        return regular, other

    def _manifests(self) -> tuple[list, list]:
        return self._entries("ac", ".json")

    def _blobs(self) -> tuple[list, list]:
        regular, other = self._entries("cas", "")
        return ([e for e in regular if len(e[0].name) == 64],
                [p for p in other if len(p.name) == 64])

    def info(self) -> dict:
        """Entries, blobs and bytes held; the oldest and newest use."""
        self._present()
        manifests, _ = self._manifests()
        blobs, _ = self._blobs()
        used = [st.st_mtime for _, st in manifests]
        size = sum(st.st_size for _, st in blobs) + sum(st.st_size for _, st in manifests)
        return {"location": str(self.root), "entries": len(manifests), "blobs": len(blobs),
                "bytes": size,
                "oldest_use": _iso(min(used)) if used else None,
                "newest_use": _iso(max(used)) if used else None,
                "libraries": library_versions()}

    def _remove(self, path: Path) -> bool:
        """Remove ``path`` from the cache (False when it was gone already)."""
        try:
            os.unlink(path)
        except FileNotFoundError:
            return False
        except OSError as exc:
            raise OutputError(f"cannot remove {path} from the cache {self.root}: "
                              f"{exc.strerror}",
                              hint="gc needs write access to the whole cache folder") from exc
        return True

    def gc(self, max_bytes: int, *, now: float | None = None) -> dict:
        """Remove the least recently used entries until the cache holds at most ``max_bytes``,
        then every blob no entry names (a blob no entry ever named is kept while younger than
        :data:`GC_GRACE_S`: a concurrent writer may be about to name it; a writer that names
        a blob removed meanwhile leaves an entry that fails its check and is rebaked).
        Symbolic links, FIFOs and other special files where manifests and blobs go are not
        the cache's: they are removed."""
        self._present()
        now = time.time() if now is None else now
        manifests, strays = self._manifests()
        named: dict = {}
        sizes: dict = {}
        for m, st in manifests:   # least recently used first
            try:
                data = json.loads(_read_regular(m, MAX_MANIFEST_BYTES))
                files = data["files"] if _manifest_report(data, m.stem) else None
            except FileNotFoundError:
                continue
            except (_Corrupt, OSError, ValueError, KeyError, RecursionError):
                files = None
            if files is None:
                self._remove(m)
                self.corrupt += 1
                continue
            named[m] = {f["sha256"] for f in files}
            sizes[m] = st.st_size
        blobs, blob_strays = self._blobs()
        for p in strays + blob_strays:
            self._remove(p)
        blob_size = {p.name: st.st_size for p, st in blobs}
        refs: dict = {}
        for shas in named.values():
            for sha in shas:
                refs[sha] = refs.get(sha, 0) + 1
        total = sum(sizes.values()) + sum(blob_size.get(sha, 0) for sha in refs)
        removed_entries = 0
        released: set = set()   # blobs of removed entries: complete, removed whatever their age
        for m in list(named):   # least recently used first
            if total <= max_bytes:
                break
            self._remove(m)
            total -= sizes.pop(m)
            for sha in named.pop(m):
                refs[sha] -= 1
                if not refs[sha]:
                    total -= blob_size.get(sha, 0)
                    released.add(sha)
            removed_entries += 1
        live = set().union(*named.values()) if named else set()
        removed_blobs = freed = 0
        for p, st in blobs:
            if p.name in live:
                continue
            if p.name not in released and now - st.st_mtime < GC_GRACE_S:
                continue
            if self._remove(p):
                removed_blobs += 1
                freed += st.st_size
        return {"removed_entries": removed_entries, "removed_blobs": removed_blobs,
                "freed_blob_bytes": freed, **self.info()}


def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t))


def parse_size(text: str) -> int:
    """``500M``, ``10G``, ``1.5T``, ``4096`` -> bytes (binary units)."""
    units = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    t = text.strip().upper().removesuffix("IB").removesuffix("B")
    unit = t[-1:] if t[-1:] in units else ""
    try:
        value = float(t[:-1] if unit else t) * units[unit]
    except ValueError:
        raise UsageError(f"--max-size takes a size such as 500M or 10G, not '{text}'") from None
    if not math.isfinite(value):
        raise UsageError(f"--max-size takes a finite size such as 500M or 10G, not '{text}'")
    if value < 0:
        raise UsageError(f"--max-size must not be negative, not '{text}'")
    return int(value)


# ------------------------------------------------------------------ HTTP

#: HTTP: seconds one connect, send or read may wait.
HTTP_TIMEOUT_S = 30.0
#: HTTP: every request ends within this many seconds plus its size at :data:`HTTP_MIN_RATE`.
HTTP_DEADLINE_S = 120.0
#: HTTP: the slowest transfer waited for (bytes per second, beyond the deadline's base).
HTTP_MIN_RATE = 1 << 20


class _Unusable(OSError):
    """The HTTP cache misbehaved; it is off for the rest of the run (``problem`` says why)."""


class _Deadline:
    """Shuts a connection's socket when ``seconds`` pass: a read blocked on a server that
    trickles bytes ends there (each read's own timeout cannot catch a trickle)."""

    def __init__(self, seconds: float):
        import threading

        self.seconds = seconds
        self.sock = None
        self.passed = False
        self._timer = threading.Timer(seconds, self._fire)
        self._timer.daemon = True
        self._timer.start()

    def _fire(self) -> None:
        import socket

        self.passed = True
        if self.sock is not None:
            try:
                self.sock.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass

    def cancel(self) -> None:
        self._timer.cancel()


def _network_errors() -> tuple:
    import http.client

    # OSError: refused, reset, timeouts, TLS; HTTPException: a bad status line, too many or
    # too long header lines, a truncated body; ValueError/OverflowError: numbers in headers
    return (OSError, http.client.HTTPException, ValueError, OverflowError, UnicodeError)


class HttpCache(_Restoring):
    """A cache behind an HTTP server speaking the simple protocol of Bazel's remote caches:
    ``GET``/``PUT``/``HEAD`` of ``/ac/<key>`` (here: the manifest, JSON) and
    ``/cas/<sha256>`` (file contents). Servers: bazel-remote (with
    ``--disable_http_ac_validation``, since bakery's manifests are not Bazel's
    ``ActionResult`` messages), nginx with WebDAV ``PUT``, any object store behind such a
    proxy. ``https://user:password@host/prefix`` sends basic authentication.

    A cache that cannot be reached or misbehaves is never a failed build: the first network
    error, unexpected status, malformed answer, read waiting more than ``timeout`` seconds
    or request lasting past its deadline (``deadline`` seconds plus its size at
    :data:`HTTP_MIN_RATE`) turns the cache off for the rest of the run (``problem`` says
    why) and products are baked. Every blob is hashed as it is read and never read past
    its declared size; a bad one is never served (the product is baked and stored again,
    replacing it).
    """

    def __init__(self, url: str, timeout: float = HTTP_TIMEOUT_S,
                 deadline: float = HTTP_DEADLINE_S):
        import base64
        from urllib.parse import unquote, urlsplit, urlunsplit

        try:
            parts = urlsplit(url)
            port = parts.port
            host = parts.hostname
        except ValueError as exc:
            raise UsageError(f"--cache {url}: not a valid URL ({exc})",
                             hint="for example http://cache.example:8080/bakery") from None
        if not host:
            raise UsageError(f"--cache {url}: not a URL with a host",
                             hint="for example http://cache.example:8080/bakery")
        self.headers = {}
        if parts.username is not None:
            token = f"{unquote(parts.username)}:{unquote(parts.password or '')}".encode()
            self.headers["Authorization"] = "Basic " + base64.b64encode(token).decode()
        self.scheme, self.host, self.port = parts.scheme, host, port
        self.prefix = parts.path.rstrip("/")
        shown = f"[{host}]" if ":" in host else host
        netloc = shown + (f":{port}" if port else "")
        self.base = urlunsplit((parts.scheme, netloc, self.prefix, "", ""))
        self.timeout = timeout
        self.deadline = deadline
        self.problem: str | None = None
        self.corrupt = 0
        self.bad: set = set()   # blobs found corrupt in this run

    def __str__(self) -> str:
        return self.base

    @contextlib.contextmanager
    def _exchange(self, method: str, path: str, body=None, length: int | None = None,
                  size: int = 0):
        """One request and its response (``status``, ``length``: the declared body length
        or None, ``read(n)``), under a read timeout and a deadline for ``size`` bytes. Any
        network or protocol error turns the cache off and raises _Unusable."""
        import http.client

        if self.problem:
            raise _Unusable(self.problem)
        seconds = self.deadline + size / HTTP_MIN_RATE
        deadline = _Deadline(seconds)
        kind = http.client.HTTPSConnection if self.scheme == "https" else \
            http.client.HTTPConnection
        conn = None
        target = f"{self.prefix}/{path}"
        try:
            proxy = self._proxy()
            if proxy is None:
                conn = kind(self.host, self.port, timeout=self.timeout)
            elif self.scheme == "https":   # a tunnel through the proxy
                conn = kind(proxy[0], proxy[1], timeout=self.timeout)
                conn.set_tunnel(self.host, self.port)
            else:                          # the proxy is asked for the whole URL
                conn = http.client.HTTPConnection(proxy[0], proxy[1], timeout=self.timeout)
                target = f"{self.base}/{path}"
            conn.connect()
            deadline.sock = conn.sock
            if deadline.passed:
                raise TimeoutError("connecting took too long")
            headers = dict(self.headers)
            if length is not None:
                headers["Content-Length"] = str(length)
                headers["Content-Type"] = "application/octet-stream"
            conn.request(method, target, body=body, headers=headers)
            resp = conn.getresponse()
            yield _Answer(resp)
            if deadline.passed:   # what was read may be cut short
                raise TimeoutError("past the deadline")
        except _Unusable:
            raise
        except _Corrupt:
            if not deadline.passed:   # a body cut short by the deadline is the server's fault
                raise
            self.problem = f"{method} {self.base}/{path}: no complete answer within " \
                f"{seconds:.0f} s"
            raise _Unusable(self.problem) from None
        except _network_errors() as exc:
            if deadline.passed:
                why = f"no complete answer within {seconds:.0f} s"
            elif isinstance(exc, TimeoutError):
                why = f"no data for {self.timeout:g} s"
            else:
                why = f"{type(exc).__name__}: {' '.join(str(exc).split())[:200]}"
            self.problem = f"{method} {self.base}/{path}: {why}"
            raise _Unusable(self.problem) from None
        finally:
            deadline.cancel()
            if conn is not None:
                conn.close()

    def _proxy(self) -> tuple | None:
        """(host, port) of the proxy the environment names for this URL (``http_proxy``,
        ``https_proxy``, ``no_proxy``, as urllib reads them), or None."""
        from urllib.parse import urlsplit
        from urllib.request import getproxies, proxy_bypass

        url = getproxies().get(self.scheme)
        if not url or proxy_bypass(self.host):
            return None
        parts = urlsplit(url if "//" in url else "//" + url)
        if not parts.hostname:
            raise ValueError(f"the {self.scheme}_proxy {url} names no host")
        return parts.hostname, parts.port or (443 if parts.scheme == "https" else 80)

    def _unexpected(self, method: str, path: str, status: int) -> _Unusable:
        self.problem = f"{method} {self.base}/{path}: HTTP {status}"
        return _Unusable(self.problem)

    def lookup(self, key: str) -> Hit | None:
        with self._exchange("GET", f"ac/{key}") as ans:
            if ans.status == 404:
                return None
            if ans.status != 200:
                raise self._unexpected("GET", f"ac/{key}", ans.status)
            body = b"" if (ans.length or 0) > MAX_MANIFEST_BYTES else \
                ans.read_at_most(MAX_MANIFEST_BYTES + 1)
        try:
            data = json.loads(body) if 0 < len(body) <= MAX_MANIFEST_BYTES else None
        except (ValueError, RecursionError):
            data = None
        report = _manifest_report(data, key)
        if report is None:
            self.corrupt += 1
            return None
        return Hit(key, data["files"], report)

    def _fetch_blob(self, f: dict, dst) -> None:
        path = f"cas/{f['sha256']}"
        with self._exchange("GET", path, size=f["size"]) as ans:
            if ans.status == 404:
                raise _Corrupt(f"{path}: missing")
            if ans.status != 200:
                raise self._unexpected("GET", path, ans.status)
            if ans.length is not None and ans.length != f["size"]:
                raise _Corrupt(f"{path}: {ans.length} bytes, not {f['size']}")
            _copy_checked(ans.read, dst, f)

    def _refuse(self, hit: Hit, f: dict | None) -> None:
        self.corrupt += 1   # the product is baked and its entry sent again, replacing it
        if f is not None:
            self.bad.add(f["sha256"])   # the next store sends it again, replacing it

    def _done(self, method: str, path: str, ans) -> None:
        if ans.status not in (200, 201, 204):
            raise self._unexpected(method, path, ans.status)

    def store(self, key: str, files: list[Path], root: Path, report: dict) -> None:
        entries = []
        for path in files:
            sha = file_sha256(path)
            size = path.stat().st_size
            present = False
            if sha not in self.bad:
                with self._exchange("HEAD", f"cas/{sha}") as ans:
                    if ans.status not in (200, 404):
                        raise self._unexpected("HEAD", f"cas/{sha}", ans.status)
                    present = ans.status == 200
            if not present:
                with open(path, "rb") as body, \
                        self._exchange("PUT", f"cas/{sha}", body, size, size=size) as ans:
                    self._done("PUT", f"cas/{sha}", ans)
            entries.append({"path": Path(os.path.relpath(path, root)).as_posix(),
                            "sha256": sha, "size": size})
        manifest = (json.dumps({"format": CACHE_FORMAT, "key": key, "files": entries,
                                "report": report}, indent=1, sort_keys=True) + "\n").encode()
        with self._exchange("PUT", f"ac/{key}", manifest, len(manifest),
                            size=len(manifest)) as ans:
            self._done("PUT", f"ac/{key}", ans)

    def info(self) -> dict:
        raise UsageError(f"bakery cache info and gc work on cache folders; {self.base} is "
                         "looked after by its server", hint="use the server's own tools")

    def gc(self, max_bytes: int, *, now: float | None = None) -> dict:
        return self.info()


class _Answer:
    """A response as the cache reads it: ``status``, ``length`` (its Content-Length, None
    when absent) and ``read(n)``. A Content-Length that is not a count is a protocol error
    (ValueError)."""

    def __init__(self, resp):
        self.status = resp.status
        text = resp.getheader("Content-Length")
        if text is not None and not (text.strip().isascii() and text.strip().isdigit()
                                     and len(text.strip()) < 20):
            raise ValueError(f"Content-Length {text[:40]!r} is not a count of bytes")
        self.length = None if text is None else int(text)
        self._resp = resp

    def read(self, n: int) -> bytes:
        return self._resp.read(n)

    def read_at_most(self, n: int) -> bytes:
        parts, left = [], n
        while left > 0:
            chunk = self._resp.read(min(CHUNK, left))
            if not chunk:
                break
            parts.append(chunk)
            left -= len(chunk)
        return b"".join(parts)


def open_cache(location: str | os.PathLike):
    """The cache at ``location``: a folder (:class:`DirectoryCache`) or an ``http(s)://``
    URL (:class:`HttpCache`)."""
    text = os.fspath(location)
    scheme, sep, _ = text.partition("://")
    if sep and scheme.replace("+", "").replace("-", "").replace(".", "").isalnum():
        if scheme.lower() in ("http", "https"):
            return HttpCache(text)
        raise UsageError(f"cache {text}: bakery reads a cache from a folder or an http(s):// "
                         f"URL, not {scheme}://",
                         hint="mount it as a folder, or serve it over HTTP")
    return DirectoryCache(text)
