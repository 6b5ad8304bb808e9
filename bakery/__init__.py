"""bakery: offline texture baking for the command line.

Every op is declared once, in :mod:`bakery.registry`. Array work is in :mod:`bakery.ops`,
reading and writing files in :mod:`bakery.io`, and one function per op, from files to
files, in :mod:`bakery.bakes`; the command line (:mod:`bakery.cli`), recipes
(:mod:`bakery.recipe`) and the benchmarks (:mod:`bakery.bench`) are built on those.
docs/development.md ("Layout of the code") maps the packages and modules.
"""

__version__ = "0.1.0"
