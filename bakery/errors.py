"""One exception hierarchy for bakery; each class owns its process exit code.

Exit codes (documented in docs/commands/index.md, stable across releases):

==== ================ ====================================================
code class            meaning
==== ================ ====================================================
0    -                success
1    BakeryError      internal error (a bug: please report it with --verbose)
2    UsageError       bad command line: unknown option, bad value
3    RecipeError      bad recipe: syntax, schema, references
4    InputError       an input file is missing, unreadable or invalid
5    BakeError        an operation refused its inputs or parameters
6    OutputError      an output could not be written
7    ExpectationError ``bakery test``: an output differs from its golden
130  Interrupted      SIGINT (Ctrl-C): stopped, temporary files removed
143  Interrupted      SIGTERM: stopped, temporary files removed
==== ================ ====================================================

Every message says what was wrong, where (file, option or product) and what
to do about it.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from contextlib import contextmanager

#: How a message names a parameter or input of an op (:func:`named`), spelt by the front end
#: that received it (``--cage-offset`` on the command line, ``cage_offset`` in a recipe):
#: the name between two private-use characters no file name or value holds.
NAME_TOKEN = re.compile("\ue000(\\w+)\ue001")


def named(name: str) -> str:
    """The parameter (or input) ``name`` in a message, for the front end to spell."""
    return f"\ue000{name}\ue001"


def spell(text: str | None, spelling: Callable[[str], str] = str) -> str | None:
    """``text`` with every :func:`named` parameter replaced by ``spelling(name)``."""
    return None if text is None else NAME_TOKEN.sub(lambda m: spelling(m.group(1)), text)


class BakeryError(Exception):
    """Base class. ``exit_code`` is the process status the CLI exits with.

    The message and hint name an op's parameters with :func:`named`: shown as the recipe key
    (``max_front``) unless the front end spells them (:meth:`spell_names`: the command
    line's ``--max-front``)."""

    exit_code = 1
    kind = "internal error"

    def __init__(self, message: str, *, hint: str | None = None, where: str | None = None):
        super().__init__(spell(message))
        self._texts = (message, hint)
        self.message = spell(message)
        self.hint = spell(hint)
        self.where = where

    def spell_names(self, spelling: Callable[[str], str]) -> None:
        """Name the parameters in the message and hint as ``spelling(name)``."""
        self.message, self.hint = (spell(text, spelling) for text in self._texts)

    def __str__(self) -> str:
        text = f"{self.where}: {self.message}" if self.where else self.message
        if self.hint:
            text += f"\n  hint: {self.hint}"
        return text


class UsageError(BakeryError):
    """The command line or a parameter value is wrong."""

    exit_code = 2
    kind = "usage error"


class RecipeError(BakeryError):
    """A recipe cannot be parsed or validated."""

    exit_code = 3
    kind = "recipe error"


class RecipeErrors(RecipeError):
    """Several problems found in one recipe, reported together (``errors``, in file order)."""

    def __init__(self, errors: list, truncated: bool = False):
        self.errors = list(errors)
        more = " (stopped counting there)" if truncated else ""
        lines = [f"{len(self.errors)} problems in the recipe{more}:"]
        for e in self.errors:
            lines.append("  " + str(e).replace("\n", "\n  "))
        super().__init__("\n".join(lines))


class InputError(BakeryError):
    """An input file is missing, unreadable, truncated or of the wrong kind."""

    exit_code = 4
    kind = "input error"


class BakeError(BakeryError):
    """An operation cannot produce a sensible result from its inputs."""

    exit_code = 5
    kind = "bake error"


class OutputError(BakeryError):
    """An output cannot be written (folder, format, value range)."""

    exit_code = 6
    kind = "output error"


class ExpectationError(BakeryError):
    """An output differs from its golden beyond the recipe's tolerances."""

    exit_code = 7
    kind = "expectation failed"


class Interrupted(BaseException):
    """SIGINT or SIGTERM arrived: the run stops, temporary files go, finished work stays.

    ``exit_code`` is 128 + the signal number: 130 for SIGINT, 143 for SIGTERM.
    """

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum
        self.exit_code = 128 + signum


#: the signal that arrived during the command that installed the handlers (None: none).
#: Sticky for that command: code that swallows the exception a handler raises (third-party
#: imports wrapped in ``except BaseException``) cannot make it commit a file or exit 0.
_signalled: int | None = None
_armed = False
#: Open :func:`signals_deferred` blocks, and the signal that arrived inside them.
_deferring = 0
_pending: int | None = None


def install_signal_handlers() -> None:
    """Turn SIGTERM (and SIGINT) into :class:`Interrupted`, so cleanup code runs; until
    :func:`command_finished` the signal is also recorded for :func:`raise_if_interrupted`."""
    import signal

    global _signalled, _armed
    _signalled, _armed = None, True

    def handler(signum, _frame):
        global _signalled, _pending
        if _armed:
            _signalled = signum
        if _deferring:
            _pending = signum
            return
        raise Interrupted(signum)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


@contextmanager
def signals_deferred():
    """A block in which SIGINT and SIGTERM are recorded but raise :class:`Interrupted` only
    when it ends: for the import of a native library that aborts the whole process when a
    Python exception arrives in the middle of its set-up (nanobind's enum set-up in
    OpenImageIO: a Ctrl-C there would be a crash, SIGABRT, instead of exit 130)."""
    global _deferring, _pending
    _deferring += 1
    try:
        yield
    finally:
        _deferring -= 1
        if not _deferring and _pending is not None:
            signum, _pending = _pending, None
            raise Interrupted(signum)


def command_finished() -> None:
    """The command that installed the handlers is over (its signal, if any, answered): the
    record is cleared, so a caller that runs several commands in one process starts clean."""
    global _signalled, _armed
    _signalled, _armed = None, False


def signal_received() -> int | None:
    """The signal that arrived since the handlers were installed (None: none)."""
    return _signalled


def raise_if_interrupted() -> None:
    """Raise :class:`Interrupted` again when a signal arrived, even if the first one was
    swallowed: called before a file is committed and before a command reports success."""
    if _signalled is not None:
        raise Interrupted(_signalled)


class DeprecatedName(FutureWarning):
    """An older name of an op, parameter or option was used: it still works, for one release
    (the docs list each older name and its name now)."""


def deprecated(message: str) -> None:
    """Warn that an older name was used (shown once per message; the CLI prints
    ``bakery: warning: ...``)."""
    import warnings

    warnings.warn(message, DeprecatedName, stacklevel=3)
