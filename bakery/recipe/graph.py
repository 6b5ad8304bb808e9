"""Products as a graph: references, cycles, and the plan backwards from the targets."""

from __future__ import annotations

from bakery.errors import RecipeError
from bakery.recipe.schema import Recipe, _did_you_mean


def dependencies(recipe: Recipe, name: str) -> list[str]:
    """Products that product ``name`` reads, in slot order."""
    return [ref.name for ref in recipe.products[name].inputs.values() if ref.kind == "product"]


def check_cycles(recipe: Recipe) -> None:
    """Refuse a recipe whose products depend on themselves, naming the cycle."""
    state: dict[str, int] = {}   # 0 visiting, 1 done
    stack: list[str] = []

    def visit(name: str) -> None:
        state[name] = 0
        stack.append(name)
        for dep in dependencies(recipe, name):
            if state.get(dep) == 0:
                cycle = stack[stack.index(dep):] + [dep]
                raise RecipeError(f"{recipe.products[dep].where}: products form a cycle: "
                                  + " -> ".join(cycle),
                                  hint="a product cannot depend on itself, directly or not")
            if dep not in state:
                visit(dep)
        stack.pop()
        state[name] = 1

    for name in recipe.products:
        if name not in state:
            visit(name)


def needed(recipe: Recipe, targets: list[str] | None) -> list[str]:
    """The targets (all products when none) and everything they need, dependencies first."""
    for t in targets or []:
        if t not in recipe.products:
            hint = _did_you_mean(t, recipe.products) or \
                f"the recipe has {', '.join(recipe.products)}"
            raise RecipeError(f"{recipe.path}: no product named '{t}'", hint=hint)
    order: list[str] = []
    seen: set[str] = set()

    def visit(name: str) -> None:
        if name in seen:
            return
        seen.add(name)
        for dep in dependencies(recipe, name):
            visit(dep)
        order.append(name)

    for name in (targets or list(recipe.products)):
        visit(name)
    return order
