"""YAML recipes: load (positions kept) -> schema (validated) -> graph (plan) -> run."""

from __future__ import annotations

from pathlib import Path


def load_recipe(path: str | Path, overrides: dict | None = None):
    """Parse and validate a recipe file (references resolved, cycles refused)."""
    from bakery.recipe.graph import check_cycles
    from bakery.recipe.load import load_file
    from bakery.recipe.schema import validate

    recipe = validate(load_file(path), overrides)
    check_cycles(recipe)
    return recipe
