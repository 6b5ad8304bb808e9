"""What the last runs of a recipe left: memoised file hashes and each product's key and outputs.

Stored as JSON in ``.bakery-state.json`` beside the recipe and written
atomically. A damaged or foreign state only costs a rebuild.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

STATE_NAME = ".bakery-state.json"
STATE_FORMAT = 1


class State:
    """Memoised file hashes (by size and modification time) and what each product produced."""

    def __init__(self, path: Path):
        self.path = path
        self.files: dict = {}
        self.products: dict = {}
        if path.exists():
            try:
                data = json.loads(path.read_text())
                if isinstance(data, dict) and data.get("format") == STATE_FORMAT:
                    files, products = data.get("files", {}), data.get("products", {})
                    if isinstance(files, dict) and isinstance(products, dict):
                        self.files = files
                        self.products = {k: v for k, v in products.items()
                                         if isinstance(v, dict)}
            except (OSError, ValueError, RecursionError):
                pass  # a damaged state only costs a rebuild

    def file_hash(self, path: Path) -> str:
        """The SHA-256 of a file's bytes, memoised by its size and modification time."""
        st = path.stat()
        key = str(path)
        memo = self.files.get(key)
        if isinstance(memo, list) and len(memo) == 3 and memo[0] == st.st_size and \
                memo[1] == st.st_mtime_ns:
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

        write_text_atomic(self.path, json.dumps({"format": STATE_FORMAT, "files": self.files,
                                                 "products": self.products},
                                                indent=1, sort_keys=True) + "\n")


def file_stamp(path: str) -> list | None:
    """``[size, mtime_ns]`` of a file, or None when it is missing."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return [st.st_size, st.st_mtime_ns]
