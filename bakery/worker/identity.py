"""Where the worker's socket lives, and what makes a worker the right one for a command.

Standard library only: the client imports this module on every command, before anything
heavy.
"""

from __future__ import annotations

import os
import stat
import sys
import zlib

import bakery

#: Environment variables whose values are read when modules are imported (numba's threads,
#: cache and threading layer, the BLAS thread pools, OpenImageIO's, the interpreter's own):
#: a worker started with other values would not run a command as its own process would.
IMPORT_TIME_PREFIXES = ("NUMBA_", "OMP_", "OPENBLAS_", "MKL_", "OPENIMAGEIO_", "OIIO_",
                        "PYTHON", "LD_")


#: The most bytes of a Unix socket's path (``sun_path`` holds 108, its last one a NUL).
SOCKET_PATH_MAX = 107


class FolderNotPrivate(Exception):
    """The worker's folder cannot be used: another user could open it, it is not a folder
    (a symbolic link, a file), or its path leaves no room for the socket's name."""

    hint = "remove that folder, or set BAKERY_WORKER_DIR to a folder of your own"


def folder() -> str:
    """The worker's folder: ``BAKERY_WORKER_DIR``, else ``$XDG_RUNTIME_DIR/bakery``, else
    ``/tmp/bakery-<uid>`` (a short path: a socket's path holds at most 107 bytes)."""
    chosen = os.environ.get("BAKERY_WORKER_DIR", "").strip()
    if chosen:
        return os.path.abspath(chosen)
    runtime = os.environ.get("XDG_RUNTIME_DIR", "").strip()
    if runtime and os.path.isdir(runtime):
        return os.path.join(runtime, "bakery")
    return f"/tmp/bakery-{os.getuid()}"


def private_folder(path: str, create: bool = True) -> str:
    """``path``, created with mode 0700 when missing; raise :class:`FolderNotPrivate` when it
    is a symbolic link, not a folder, not the user's own, open to group or others, or too
    long a path for a socket in it (:data:`SOCKET_PATH_MAX`)."""
    room = len(os.fsencode(socket_path(path)))
    if room > SOCKET_PATH_MAX:
        error = FolderNotPrivate(f"{path} is too long a path for the worker's socket ({room} "
                                 f"bytes with its name, at most {SOCKET_PATH_MAX})")
        error.hint = "set BAKERY_WORKER_DIR to a shorter folder of your own"
        raise error
    if create:
        try:
            os.mkdir(path, 0o700)
        except FileExistsError:
            pass
    info = os.lstat(path)
    if stat.S_ISLNK(info.st_mode):
        raise FolderNotPrivate(f"{path} is a symbolic link, not a folder")
    if not stat.S_ISDIR(info.st_mode):
        raise FolderNotPrivate(f"{path} is not a folder")
    if info.st_uid != os.getuid():
        raise FolderNotPrivate(f"{path} belongs to user id {info.st_uid}, not to you")
    if info.st_mode & 0o077:
        raise FolderNotPrivate(f"{path} has mode {stat.S_IMODE(info.st_mode):o}: others "
                               "can open it (it must be 700)")
    return path


def install_key() -> str:
    """Sixteen hex digits naming this install (interpreter and package folder): one socket per
    install, so two virtual environments keep two workers."""
    where = f"{sys.executable}\0{os.path.dirname(os.path.abspath(bakery.__file__))}".encode()
    return f"{zlib.crc32(where):08x}{zlib.adler32(where):08x}"


def socket_path(base: str | None = None) -> str:
    """The worker socket of this install in ``base`` (default :func:`folder`)."""
    return os.path.join(base or folder(), f"worker-{install_key()}.sock")


def _installed_code() -> str:
    """The installed bakery package as text to compare: every file's path, size and
    modification time (an edit, a reinstall or a checkout changes it), and the site-packages
    folders on ``sys.path`` with theirs (installing or removing a package changes it)."""
    root = os.path.dirname(os.path.abspath(bakery.__file__))
    lines = []
    for folder_path, folders, files in os.walk(root):
        folders[:] = sorted(f for f in folders if f != "__pycache__")
        for name in sorted(files):
            path = os.path.join(folder_path, name)
            try:
                info = os.stat(path)
            except OSError:
                continue
            lines.append(f"{path} {info.st_size} {info.st_mtime_ns}")
    for entry in sys.path:
        if not entry.endswith(("site-packages", "dist-packages")):
            continue   # the script's or working folder: no installed code
        try:
            lines.append(f"{entry} {os.stat(entry).st_mtime_ns}")
        except OSError:
            lines.append(f"{entry} -")
    return "\n".join(lines)


def identity() -> dict:
    """What a worker must share with a command to run it as its own process would: bakery's
    version, the installed code, the interpreter and the import-time environment."""
    env = sorted((k, v) for k, v in os.environ.items() if k.startswith(IMPORT_TIME_PREFIXES))
    return {"version": bakery.__version__,
            "code": _installed_code(),
            "python": f"{sys.executable} {sys.version}",
            "import_env": "\n".join(f"{k}={v}" for k, v in env)}
