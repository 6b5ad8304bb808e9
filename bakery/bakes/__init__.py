"""One function per op, from files to files, shared by the CLI and recipes.

Each reads its inputs through :mod:`bakery.io`, calls pure ops from
:mod:`bakery.ops`, writes through :mod:`bakery.io` and returns a
:class:`bakery.report.Report`. The ops and their parameters are declared in
:mod:`bakery.registry.ops`, which names the module and function that run each
one (``run="bakery.bakes.MODULE:function"``). Besides those, ``describe`` serves
``bakery info`` and ``common`` holds the one reader of each kind of input.
"""
