"""File identity, and the rule for writes: no write onto a file that is read, no two writes
onto one file, whatever the spelling.

``out/../out/x.png``, a symbolic link and a hard link to a file are that one file: an
existing file is known by ``(device, inode)``, a missing one by its canonical path. A
:class:`~bakery.registry.spec.MipFamily` (``{stem}_mip{N}{ext}``, whose count is known only
once the input is read) claims every file named like one of its levels.

The command line (:meth:`~bakery.registry.spec.OpSpec.check_paths`), ``bakery bake``'s own
files (``--report``, ``--depfile``) and recipe validation all check through :class:`Claims`;
each words the refusal for its own reader (an option, a recipe line).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from bakery.values import mip_base


class Resolver:
    """Canonical paths and identities, each folder resolved once (a recipe of 100,000
    products writes into a few folders). The folders' real paths are kept for the resolver's
    life: make one for each check, as the file system may change between checks."""

    def __init__(self):
        self._folders: dict = {}

    def canonical(self, path: str | os.PathLike) -> str:
        """The real path of ``path`` (:func:`os.path.realpath`): the folder part through the
        cache, a name that is itself a symbolic link resolved in full."""
        text = os.fspath(path)
        folder, name = os.path.split(text)
        real = self._folders.get(folder)
        if real is None:
            real = self._folders[folder] = os.path.realpath(folder or ".")
        full = os.path.join(real, name)
        if name in ("", ".", "..") or os.path.islink(full):
            return os.path.realpath(text)
        return full

    def identity(self, path: str | os.PathLike, real: str | None = None) -> tuple:
        """One key per file, whatever its spelling: ``("inode", device, inode)`` for an
        existing file (hard links and symbolic links included), else ``("path", real path)``.
        ``real`` is the canonical path when the caller has it already (one stat per file)."""
        if real is None:
            try:
                real = self.canonical(path)
            except ValueError:   # a NUL byte: no file has that name
                return ("path", str(path))
        try:
            st = os.stat(real)
            return ("inode", st.st_dev, st.st_ino)
        except (OSError, ValueError):
            return ("path", real)


def identity(path: str | os.PathLike) -> tuple:
    """:meth:`Resolver.identity` of one path, nothing cached."""
    return Resolver().identity(path)


def mip_key(path) -> str | None:
    """The level-0 file a file named like a mip level belongs to (``{stem}_mip{N}{ext}``)."""
    base = mip_base(path)
    return str(base) if base is not None else None


@dataclass(frozen=True)
class Clash:
    """Why a write is refused. ``other`` is the owner that claimed the file first and
    ``path`` the file as it claimed it (canonical); ``read``: ``other`` reads the file, else
    writes it; ``mip``: the clash is through a mip family's level names (the write is a
    family one of whose levels is ``path``, or ``path`` is a level of ``other``'s family)."""

    other: object
    path: str
    read: bool
    mip: bool = False


class Claims:
    """The files one run reads and writes, each with its owner (a label, a product name: any
    value the caller words its refusal with). Reads are claimed first; each write is checked
    as it is claimed and a :class:`Clash` returned instead of claiming it. Writes of one
    owner may land on one file (a product naming its output twice); give every write its
    own owner where that is refused. Linear in the files: files and mip families are
    indexed, never compared pairwise."""

    def __init__(self, resolver: Resolver | None = None):
        self.resolver = resolver or Resolver()
        self._reads: dict = {}       # identity -> (canonical path, owner)
        self._read_mips: dict = {}   # level-0 file of a read named like a mip level -> same
        self._writes: dict = {}      # identity -> (canonical path, owner)
        self._write_mips: dict = {}  # level-0 file of a write named like a mip level -> owner
        self._families: dict = {}    # canonical level-0 file of a mip family -> owner

    def read(self, path, owner) -> None:
        """Claim ``path`` as read by ``owner`` (the first owner of a file keeps it)."""
        real = self.resolver.canonical(path)
        key = self.resolver.identity(path, real)
        if key not in self._reads:
            self._reads[key] = (real, owner)
            mip = mip_key(real)
            if mip is not None:
                self._read_mips[mip] = (real, owner)

    def write(self, path, owner) -> Clash | None:
        """Claim ``path`` as written by ``owner``, or the :class:`Clash` refusing it: a file
        read, or written by another owner (as a file or as a level of a mip family)."""
        real = self.resolver.canonical(path)
        key = self.resolver.identity(path, real)
        if key in self._reads:
            held, other = self._reads[key]
            return Clash(other, held, read=True)
        mip = mip_key(real)
        if key in self._writes:
            held, other = self._writes[key]
            if other != owner:
                return Clash(other, held, read=False)
        elif mip is not None and mip in self._families and self._families[mip] != owner:
            return Clash(self._families[mip], real, read=False, mip=True)
        self._writes[key] = (real, owner)
        if mip is not None:
            self._write_mips.setdefault(mip, owner)
        return None

    def write_family(self, family, owner) -> Clash | None:
        """Claim the mip levels of ``family`` (a :class:`~bakery.registry.spec.MipFamily`) for
        ``owner``, or the :class:`Clash` refusing it: another owner's family of that base or
        file named like one of its levels, or a file read that is named like one. The levels
        already on disk (``family.present()``) are files the family replaces: claim them
        with :meth:`write` too."""
        base = self.resolver.canonical(family.base)
        other = self._families[base] if base in self._families else self._write_mips.get(base)
        if other is not None and other != owner:
            return Clash(other, base, read=False, mip=True)
        self._families[base] = owner
        if base in self._read_mips:
            held, other = self._read_mips[base]
            return Clash(other, held, read=True, mip=True)
        return None

    def written(self) -> list[tuple[str, object]]:
        """``(canonical path, owner)`` of every write claimed: files, then the level-0 files
        of mip families."""
        return list(self._writes.values()) + list(self._families.items())
