"""bakery: offline texture baking for the command line.

The package is split as: ``bakery.registry`` (every op declared once),
``bakery.ops`` (pure functions on numpy arrays), ``bakery.io`` (reading and
writing image and mesh files, atomic writes), ``bakery.bakes`` (one function
per op, from files to files, shared by the CLI and recipes),
``bakery.recipe`` (YAML recipes) and ``bakery.cli`` (parses, calls one
function, reports, exits).
"""

__version__ = "0.1.0"
