"""YAML recipes: load (positions kept) -> schema (validated) -> graph (plan) -> run."""

from __future__ import annotations

from pathlib import Path


def load_recipe(path: str | Path, overrides: dict | None = None,
                allow_outside: list | None = None):
    """Parse and validate a recipe file (references resolved, cycles refused); outputs outside
    the recipe's folder need ``allow_outside`` (folders) or the recipe's own key."""
    import gc

    from bakery.recipe.graph import check_cycles
    from bakery.recipe.load import load_file
    from bakery.recipe.validate import validate

    # parsing and validating build hundreds of thousands of small objects and no cycles:
    # the cyclic collector's passes over them would cost a third of the time
    enabled = gc.isenabled()
    gc.disable()
    try:
        recipe = validate(load_file(path), overrides, allow_outside)
        check_cycles(recipe)
    finally:
        if enabled:
            gc.enable()
    return recipe
