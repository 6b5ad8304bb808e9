"""Files written atomically: a temporary file in the target folder, then a rename, skipped
when the target already holds the same bytes."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from bakery.errors import OutputError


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


def replace_if_changed(tmp: str, target: Path) -> bool:
    """Rename ``tmp`` over ``target`` unless ``target`` already holds the same bytes.

    An unchanged output keeps its old file and time stamp, so Make and Ninja
    (restat) can stop a rebuild there. Returns whether the target changed.
    """
    if same_bytes(tmp, target):
        os.unlink(tmp)
        return False
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)
    os.replace(tmp, target)
    return True


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` through a temporary file in the same folder."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".partial", dir=path.parent)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror}",
                          hint="choose a path in a folder you can write") from exc
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        replace_if_changed(tmp, path)
    except OSError as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise OutputError(f"cannot write {path}: {exc.strerror}") from exc
