"""The op registry: every operation declared once (:mod:`bakery.registry.ops`).

From each :class:`~bakery.registry.spec.OpSpec` come the CLI command's
options (:mod:`bakery.cli`), recipe validation (:mod:`bakery.recipe.validate`) and
``bakery schema`` (:mod:`bakery.recipe.schema`), the runner's dispatch (a lookup), the plan's
output files, the depfile, the duplicate-output check, and the command pages of the
manual (:mod:`bakery.registry.docs`, kept equal by a test).

Importing the registry is light (no numpy, no OpenImageIO): the bake
functions are imported only when an op runs.
"""

from bakery.registry.ops import OLD_OP_NAMES, OPS, commands
from bakery.registry.spec import (
    KINDS,
    REQUIRED,
    MipFamily,
    OpParams,
    OpSpec,
    Param,
    ParamError,
    Rule,
    Slot,
)

__all__ = ["KINDS", "OLD_OP_NAMES", "OPS", "REQUIRED", "MipFamily", "OpParams", "OpSpec",
           "Param", "ParamError", "Rule", "Slot", "commands", "get_op"]


def get_op(name: str) -> OpSpec:
    """The declaration of op ``name`` (or of its older name; KeyError when there is none)."""
    return OPS[OLD_OP_NAMES.get(name, name)]
