"""Imported first by the command line (:mod:`bakery.cli`, ``python -m bakery``): a Ctrl-C or
SIGTERM while the program starts (its imports take a few tenths of a second) exits 130 or
143 with one line, never a traceback, as it does once the CLI runs.

The handlers are installed only when bakery is the program (the ``bakery`` console script or
``python -m bakery``), never when another program imports :mod:`bakery.cli`;
:func:`bakery.cli.main` replaces them with its own
(:func:`bakery.errors.install_signal_handlers`).
"""

from __future__ import annotations

import os
import sys

try:   # the C module: ``signal`` builds its enums first, and a Ctrl-C can land in that
    import _signal as signal
except ImportError:   # another interpreter than CPython
    import signal


def _interrupted(signum, _frame) -> None:
    sys.stderr.write("bakery: " + ("interrupted" if signum == signal.SIGINT else "terminated")
                     + " while starting\n")
    raise SystemExit(128 + signum)


def _bakery_is_the_program() -> bool:
    main_file = getattr(sys.modules.get("__main__"), "__file__", None) or ""
    name = os.path.basename(main_file)
    return (name.split(".")[0] in ("bakery", "bakery-script")
            or (name == "__main__.py"
                and os.path.basename(os.path.dirname(os.path.abspath(main_file))) == "bakery"))


if _bakery_is_the_program():
    try:
        # a SIGINT ignored from the start (a background job, nohup) stays ignored, as the
        # interpreter does it
        if signal.getsignal(signal.SIGINT) != signal.SIG_IGN:
            signal.signal(signal.SIGINT, _interrupted)
        signal.signal(signal.SIGTERM, _interrupted)
    except ValueError:   # not the main thread: the embedding program decides
        pass
