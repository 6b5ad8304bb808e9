"""``${name}`` variables: the recipe's ``vars:`` and ``--set NAME=VALUE``, substituted into
every string of the recipe, within an expansion budget shared with ``for_each`` templates."""

from __future__ import annotations

import re

from bakery.recipe.load import MAX_RECIPE_BYTES
from bakery.recipe.problems import recipe_error
from bakery.values import did_you_mean

#: A variable in a string: ``${name}``.
VARIABLE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)\}")
#: The most characters ``${variable}`` substitution and ``for_each`` templates may add to a
#: recipe, all strings together (a recipe file is at most this many bytes itself).
MAX_EXPANSION = MAX_RECIPE_BYTES
#: How deep variables may name variables (``a: ${b}``, ``b: ${c}``, ...).
MAX_VARIABLE_DEPTH = 64


class Budget:
    """The characters substitution and templates have made so far, against
    :data:`MAX_EXPANSION`: refused before a string beyond it is built."""

    def __init__(self):
        self.made = 0

    def take(self, size: int, doc, keys, what: str, product: str | None = None) -> None:
        self.made += size
        if self.made > MAX_EXPANSION:
            raise recipe_error(doc, keys, f"{what} expand the recipe beyond {MAX_EXPANSION:,} "
                               "characters", product=product,
                               hint="variables and templates that double themselves grow "
                                    "exponentially; write the value out instead")


def _used_variables(value, found: set) -> set:
    """The names of every ``${name}`` in the strings of ``value`` (nested ones included)."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, str):
            if "${" in v:
                found.update(VARIABLE.findall(v))
        elif isinstance(v, dict):
            stack.extend(v.values())
        elif isinstance(v, list):
            stack.extend(v)
    return found


def check_overrides(doc, variables: dict, overrides: dict) -> None:
    """Refuse a ``--set NAME`` the recipe neither defines under ``vars:`` nor uses as
    ``${NAME}`` (a typo would be ignored otherwise): usage error, with the nearest name."""
    from bakery.errors import UsageError

    unknown = [k for k in overrides if k not in variables]
    if not unknown:
        return
    used = _used_variables(doc.data, set())
    for name in unknown:
        if name not in used:
            names = sorted(set(variables) | used)
            raise UsageError(f"--set {name}: the recipe {doc.path} has no variable '{name}'",
                             hint=did_you_mean(name, names) or
                             (f"its variables: {', '.join(names[:20])}" if names else
                              "it has no variables: define them under vars:"))


def resolve_variables(variables: dict, doc, budget: Budget) -> dict:
    """``variables`` with the ``${name}`` in their own values replaced, deepest first, within
    :data:`MAX_EXPANSION` and :data:`MAX_VARIABLE_DEPTH`; a variable that names itself
    (directly or not) is refused, naming the cycle."""
    done: dict = {}

    def resolve(name: str, chain: list):
        if name in done:
            return done[name]
        keys = ("vars", name)
        if name in chain:
            cycle = " -> ".join(chain[chain.index(name):] + [name])
            raise recipe_error(doc, keys, f"variables refer to themselves: {cycle}",
                               hint="a variable cannot name itself, directly or not")
        if len(chain) >= MAX_VARIABLE_DEPTH:
            raise recipe_error(doc, keys, "variables name variables more than "
                               f"{MAX_VARIABLE_DEPTH} deep", hint="write the value out instead")
        lookup = _lookup(variables, doc, lambda n: resolve(n, chain + [name]))
        done[name] = _expand(variables[name], lookup, doc, keys, budget)
        return done[name]

    for name in variables:
        resolve(name, [])
    return done


def _lookup(variables, doc, get=None):
    """``find(name, keys)``: the value of variable ``name`` (through ``get`` when given), or
    the unknown-variable error at ``keys``."""
    def find(name, keys):
        if name not in variables:
            raise recipe_error(doc, keys, f"unknown variable '${{{name}}}'",
                               hint=did_you_mean(name, variables) or "define it under vars:")
        return get(name) if get else variables[name]
    return find


def _expand(value, lookup, doc, keys, budget: Budget):
    """``value`` with every ``${name}`` in its strings replaced by ``lookup(name, keys)``: a
    whole string ``${name}`` by the value itself (any type), else by its text."""
    if isinstance(value, str):
        if "${" not in value:
            return value
        whole = VARIABLE.fullmatch(value)
        if whole:
            return lookup(whole.group(1), keys)
        pieces = []
        end = size = 0
        for m in VARIABLE.finditer(value):
            text = lookup(m.group(1), keys)
            text = text if isinstance(text, str) else str(text)
            pieces += [value[end:m.start()], text]
            size += m.start() - end + len(text)
            end = m.end()
        pieces.append(value[end:])
        budget.take(size + len(value) - end, doc, keys, "variables")
        return "".join(pieces)
    if isinstance(value, dict):
        return {k: _expand(v, lookup, doc, keys + (k,), budget) for k, v in value.items()}
    if isinstance(value, list):
        return [_expand(v, lookup, doc, keys + (i,), budget) for i, v in enumerate(value)]
    return value


def substitute(value, variables, doc, keys, budget: Budget | None = None):
    """``value`` with the (resolved) ``variables`` substituted; see :func:`_expand`."""
    return _expand(value, _lookup(variables, doc), doc, keys, budget or Budget())
