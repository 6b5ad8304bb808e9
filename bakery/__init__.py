"""bakery: offline texture baking for the command line.

The package is split as: ``bakery.ops`` (pure functions on numpy arrays),
``bakery.io`` (the only code that touches files), ``bakery.bakes`` (one
function per bake, from files to files, shared by the CLI and recipes) and
``bakery.cli`` (parses, calls one bake, reports, exits).
"""

__version__ = "0.1.0"
