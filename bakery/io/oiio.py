"""OpenImageIO as the image readers and writers of :mod:`bakery.io` use it.

The library is imported on first use (:func:`load_oiio`), so ``bakery --help``, ``bakery plan``
and the modules that import this one stay fast. Its error messages are read through
:func:`error_text`, which puts them on one line and never raises on a message holding the
bytes of a damaged file.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager


def load_oiio():
    """The ``OpenImageIO`` module, imported on the first call (a signal that arrives while it
    loads is answered once it has: :func:`bakery.errors.signals_deferred`)."""
    import sys

    if "OpenImageIO" not in sys.modules:
        from bakery.errors import signals_deferred

        with signals_deferred():
            import OpenImageIO  # noqa: F401  (imported lazily: `bakery --help` stays fast)
    import OpenImageIO as oiio

    return oiio


def error_text(source) -> str:
    """``source.geterror()`` on one line; a message that is not UTF-8 (from a damaged file's
    bytes) is replaced by a note instead of raising. Reading the message clears it."""
    try:
        text = source.geterror() or ""
    except UnicodeDecodeError:
        return "the library's message holds bytes of the damaged file"
    return " ".join(text.split())


def last_error(obj) -> str:
    """The last OpenImageIO error of ``obj`` (an ``ImageInput`` or ``ImageOutput``), or
    failing that the library's global one (libpng's own messages land there), on one line;
    ``unknown reason`` when neither holds one."""
    return error_text(obj) or error_text(load_oiio()) or "unknown reason"


@contextmanager
def oiio_name(path) -> Iterator[str]:
    """A name OpenImageIO can open ``path`` (an existing file) by: ``path`` itself, or, for
    a name that is not UTF-8 (the library takes UTF-8 strings only), the
    ``/proc/self/fd/N`` name of a descriptor held open on it for the block (OpenImageIO
    opens the file through it; the format comes from the file's contents)."""
    name = os.fspath(path)
    try:
        name.encode("utf-8")
    except UnicodeEncodeError:
        fd = os.open(os.fsencode(name), os.O_PATH)
        try:
            yield f"/proc/self/fd/{fd}"
        finally:
            os.close(fd)
        return
    yield name
