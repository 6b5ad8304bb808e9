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
manifest is written only after every blob it names. Every blob is hashed again as it is
read: a corrupt entry (a bad hash, a truncated or missing blob, a manifest of another shape)
is never served; it is removed and the product is baked and stored again.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

from bakery.errors import UsageError

CACHE_FORMAT = 1
#: Libraries whose versions are part of every cache key (their bytes reach the outputs).
KEY_LIBRARIES = ("numpy", "scipy", "scikit-image", "OpenImageIO", "xatlas", "trimesh", "numba",
                 "etcpak", "zstandard", "fpng", "isal", "Pillow", "embreex")
#: A blob younger than this is never removed by ``gc`` (a writer may be about to name it).
GC_GRACE_S = 3600.0
#: The largest manifest read (bytes); a larger one is corrupt.
MAX_MANIFEST_BYTES = 16 << 20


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
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass
class Hit:
    """A manifest found in the cache: ``files`` (relative path, sha256, size) and ``report``."""

    key: str
    files: list
    report: dict


def _valid_manifest(data, key: str) -> bool:
    return (isinstance(data, dict) and data.get("format") == CACHE_FORMAT
            and data.get("key") == key and isinstance(data.get("report"), dict)
            and isinstance(data.get("files"), list) and data["files"]
            and all(isinstance(f, dict) and isinstance(f.get("path"), str) and f["path"]
                    and not os.path.isabs(f["path"]) and ".." not in Path(f["path"]).parts
                    and isinstance(f.get("sha256"), str) and len(f["sha256"]) == 64
                    and all(c in "0123456789abcdef" for c in f["sha256"])
                    and isinstance(f.get("size"), int) for f in data["files"]))


class DirectoryCache:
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
            if path.stat().st_size > MAX_MANIFEST_BYTES:
                raise ValueError("too large")
            data = json.loads(path.read_bytes())
        except FileNotFoundError:
            return None
        except (OSError, ValueError, RecursionError):
            data = None
        if not _valid_manifest(data, key):
            self._drop(path)
            return None
        try:
            os.utime(path)   # last use, for gc's least-recently-used order
        except OSError:
            pass
        return Hit(key, data["files"], data["report"])

    def restore(self, hit: Hit, root: Path) -> bool:
        """Write the entry's files under ``root`` (each atomically; a file that already holds
        the bytes is left alone). Every blob is hashed as it is copied: on a mismatch the
        entry is removed and False returned (the product must be baked)."""
        from bakery.io.files import AtomicFile

        for f in hit.files:
            blob = self._blob(f["sha256"])
            target = root / f["path"]

            def verify(tmp: str, f=f) -> None:
                if os.path.getsize(tmp) != f["size"] or file_sha256(tmp) != f["sha256"]:
                    raise _Corrupt()

            try:
                with open(blob, "rb") as src, AtomicFile(target, verify=verify) as tmp, \
                        open(tmp, "wb") as dst:
                    dst.writelines(iter(lambda src=src: src.read(1 << 20), b""))
            except (_Corrupt, FileNotFoundError):
                self._drop(self._manifest(hit.key))
                self._drop(blob)
                return False
        return True

    # ------------------------------------------------------------------ writing

    def store(self, key: str, files: list[Path], root: Path, report: dict) -> None:
        """Store the files a product wrote (paths under ``root``) and its report as the entry
        of ``key``: blobs first, the manifest last, each atomically."""
        from bakery.io.files import write_bytes_atomic

        entries = []
        for path in files:
            sha = file_sha256(path)
            blob = self._blob(sha)
            if not (blob.exists() and blob.stat().st_size == path.stat().st_size):
                self._copy_in(path, blob)
            entries.append({"path": Path(os.path.relpath(path, root)).as_posix(),
                            "sha256": sha, "size": path.stat().st_size})
        manifest = {"format": CACHE_FORMAT, "key": key, "files": entries, "report": report,
                    "stored": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
        write_bytes_atomic(self._manifest(key), (json.dumps(manifest, indent=1, sort_keys=True)
                                                 + "\n").encode())

    def _copy_in(self, path: Path, blob: Path) -> None:
        from bakery.io.files import AtomicFile

        with open(path, "rb") as src, AtomicFile(blob) as tmp, open(tmp, "wb") as dst:
            dst.writelines(iter(lambda: src.read(1 << 20), b""))

    def _drop(self, path: Path) -> None:
        from bakery.io.files import remove_quietly

        if path.exists():
            self.corrupt += 1
        remove_quietly(path)

    # ------------------------------------------------------------------ upkeep

    def _manifests(self) -> list[Path]:
        return sorted((self.root / "ac").glob("*/*.json"))

    def _blobs(self) -> list[Path]:
        return sorted(p for p in (self.root / "cas").glob("*/*") if len(p.name) == 64)

    def info(self) -> dict:
        """Entries, blobs and bytes held; the oldest and newest use."""
        manifests = self._manifests()
        blobs = self._blobs()
        used = [p.stat().st_mtime for p in manifests]
        size = sum(p.stat().st_size for p in blobs) + sum(p.stat().st_size for p in manifests)
        return {"location": str(self.root), "entries": len(manifests), "blobs": len(blobs),
                "bytes": size,
                "oldest_use": _iso(min(used)) if used else None,
                "newest_use": _iso(max(used)) if used else None,
                "libraries": library_versions()}

    def gc(self, max_bytes: int, *, now: float | None = None) -> dict:
        """Remove the least recently used entries until the cache holds at most ``max_bytes``,
        then every blob no entry names (a blob no entry ever named is kept while younger than
        :data:`GC_GRACE_S`: a concurrent writer may be about to name it; a writer that names
        a blob removed meanwhile leaves an entry that fails its check and is rebaked)."""
        now = time.time() if now is None else now
        manifests = sorted(self._manifests(), key=lambda p: p.stat().st_mtime)
        named: dict = {}
        sizes: dict = {}
        for m in manifests:
            try:
                data = json.loads(m.read_bytes())
                files = data["files"] if _valid_manifest(data, m.stem) else None
            except (OSError, ValueError, KeyError, RecursionError):
                files = None
            if files is None:
                self._drop(m)
                continue
            named[m] = {f["sha256"] for f in files}
            sizes[m] = m.stat().st_size
        blob_size = {p.name: p.stat().st_size for p in self._blobs()}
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
            os.unlink(m)
            total -= sizes.pop(m)
            for sha in named.pop(m):
                refs[sha] -= 1
                if not refs[sha]:
                    total -= blob_size.get(sha, 0)
                    released.add(sha)
            removed_entries += 1
        live = set().union(*named.values()) if named else set()
        removed_blobs = freed = 0
        for p in self._blobs():
            if p.name in live:
                continue
            st = p.stat()
            if p.name not in released and now - st.st_mtime < GC_GRACE_S:
                continue
            os.unlink(p)
            removed_blobs += 1
            freed += st.st_size
        return {"removed_entries": removed_entries, "removed_blobs": removed_blobs,
                "freed_blob_bytes": freed, **self.info()}


class _Corrupt(Exception):
    pass


def _iso(t: float) -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(t))


def parse_size(text: str) -> int:
    """``500M``, ``10G``, ``1.5T``, ``4096`` -> bytes (binary units)."""
    units = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
    t = text.strip().upper().removesuffix("IB").removesuffix("B")
    unit = t[-1:] if t[-1:] in units else ""
    try:
        value = float(t[:-1] if unit else t)
    except ValueError:
        raise UsageError(f"--max-size takes a size such as 500M or 10G, not '{text}'") from None
    if value < 0:
        raise UsageError(f"--max-size must not be negative, not '{text}'")
    return int(value * units[unit])


class HttpCache:
    """A cache behind an HTTP server speaking the simple protocol of Bazel's remote caches:
    ``GET``/``PUT``/``HEAD`` of ``/ac/<key>`` (here: the manifest, JSON) and
    ``/cas/<sha256>`` (file contents). Servers: bazel-remote (with
    ``--disable_http_ac_validation``, since bakery's manifests are not Bazel's
    ``ActionResult`` messages), nginx with WebDAV ``PUT``, any object store behind such a
    proxy. ``https://user:password@host/prefix`` sends basic authentication.

    A cache that cannot be reached is never a failed build: the first network error turns
    the cache off for the rest of the run (``problem`` says why) and products are baked.
    Every blob is hashed as it is read; a bad one is never served (the product is baked and
    stored again, replacing it).
    """

    def __init__(self, url: str, timeout: float = 30.0):
        import base64
        from urllib.parse import urlsplit, urlunsplit

        parts = urlsplit(url)
        if not parts.hostname:
            raise UsageError(f"--cache {url}: not a URL with a host",
                             hint="for example http://cache.example:8080/bakery")
        self.headers = {}
        if parts.username is not None:
            token = f"{parts.username}:{parts.password or ''}".encode()
            self.headers["Authorization"] = "Basic " + base64.b64encode(token).decode()
        netloc = parts.hostname + (f":{parts.port}" if parts.port else "")
        self.base = urlunsplit((parts.scheme, netloc, parts.path.rstrip("/"), "", ""))
        self.timeout = timeout
        self.problem: str | None = None
        self.corrupt = 0
        self.bad: set = set()   # blobs found corrupt in this run

    def __str__(self) -> str:
        return self.base

    def _request(self, method: str, path: str, data=None, length: int | None = None):
        """The response of one request (caller closes it), None for 404; a network error or
        another status turns the cache off and raises OSError."""
        import urllib.error
        import urllib.request

        if self.problem:
            raise OSError(self.problem)
        headers = dict(self.headers)
        if length is not None:
            headers["Content-Length"] = str(length)
            headers["Content-Type"] = "application/octet-stream"
        req = urllib.request.Request(f"{self.base}/{path}", data=data, method=method,
                                     headers=headers)
        try:
            return urllib.request.urlopen(req, timeout=self.timeout)
        except urllib.error.HTTPError as exc:
            exc.close()
            if exc.code == 404:
                return None
            self.problem = f"{method} {self.base}/{path}: HTTP {exc.code} {exc.reason}"
        except (urllib.error.URLError, OSError, ValueError) as exc:
            reason = getattr(exc, "reason", exc)
            self.problem = f"{self.base} cannot be reached: {reason}"
        raise OSError(self.problem)

    def lookup(self, key: str) -> Hit | None:
        resp = self._request("GET", f"ac/{key}")
        if resp is None:
            return None
        with resp:
            body = resp.read(MAX_MANIFEST_BYTES + 1)
        try:
            data = json.loads(body) if len(body) <= MAX_MANIFEST_BYTES else None
        except (ValueError, RecursionError):
            data = None
        if not _valid_manifest(data, key):
            self.corrupt += 1
            return None
        return Hit(key, data["files"], data["report"])

    def restore(self, hit: Hit, root: Path) -> bool:
        from bakery.io.files import AtomicFile

        for f in hit.files:
            def verify(tmp: str, f=f) -> None:
                if os.path.getsize(tmp) != f["size"] or file_sha256(tmp) != f["sha256"]:
                    raise _Corrupt()

            resp = self._request("GET", f"cas/{f['sha256']}")
            if resp is None:
                self.corrupt += 1
                return False
            try:
                with resp, AtomicFile(root / f["path"], verify=verify) as tmp, \
                        open(tmp, "wb") as dst:
                    dst.writelines(iter(lambda resp=resp: resp.read(1 << 20), b""))
            except _Corrupt:
                self.corrupt += 1
                self.bad.add(f["sha256"])   # the next store sends it again, replacing it
                return False
        return True

    def store(self, key: str, files: list[Path], root: Path, report: dict) -> None:
        entries = []
        for path in files:
            sha = file_sha256(path)
            size = path.stat().st_size
            head = None if sha in self.bad else self._request("HEAD", f"cas/{sha}")
            if head is not None:
                head.close()
            else:
                with open(path, "rb") as body:
                    self._request("PUT", f"cas/{sha}", body, size).close()
            entries.append({"path": Path(os.path.relpath(path, root)).as_posix(),
                            "sha256": sha, "size": size})
        manifest = (json.dumps({"format": CACHE_FORMAT, "key": key, "files": entries,
                                "report": report}, indent=1, sort_keys=True) + "\n").encode()
        self._request("PUT", f"ac/{key}", manifest, len(manifest)).close()

    def info(self) -> dict:
        raise UsageError(f"bakery cache info works on cache folders; {self.base} is looked "
                         "after by its server", hint="use the server's own tools")

    gc = info


def open_cache(location: str | os.PathLike):
    """The cache at ``location``: a folder (:class:`DirectoryCache`) or an ``http(s)://``
    URL (:class:`HttpCache`)."""
    text = os.fspath(location)
    if text.startswith(("http://", "https://")):
        return HttpCache(text)
    return DirectoryCache(text)
