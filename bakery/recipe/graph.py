"""Products as a graph: references, cycles, and the plan backwards from the targets."""

from __future__ import annotations

from bakery.errors import RecipeError
from bakery.recipe.model import Recipe
from bakery.values import did_you_mean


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


def expand_targets(recipe: Recipe, targets: list[str] | None) -> list[str] | None:
    """Targets as product names: a batch's name (a ``for_each`` product) stands for every
    product it expanded into; an unknown name is refused with the nearest one."""
    if not targets:
        return targets
    out: list[str] = []
    for t in targets:
        if t in recipe.products:
            out.append(t)
        elif t in recipe.batches:
            out.extend(recipe.batches[t].products)
        else:
            names = list(recipe.products) + list(recipe.batches)
            hint = did_you_mean(t, names) or f"the recipe has {', '.join(names[:20])}" + \
                (" ..." if len(names) > 20 else "")
            raise RecipeError(f"{recipe.path}: no product or batch named '{t}'", hint=hint)
    return out


def needed(recipe: Recipe, targets: list[str] | None) -> list[str]:
    """The targets (all products when none; a batch's name for all of its products) and
    everything they need, dependencies first."""
    targets = expand_targets(recipe, targets)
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
