"""``for_each`` templates: ``{item}``, ``{stem}``, ``{name}``, ``{parent}``, ``{dir}`` and
``{index}`` filled into a batch product's strings, checked once each and counted against the
recipe's expansion budget."""

from __future__ import annotations

import re

from bakery.recipe.problems import recipe_error
from bakery.recipe.variables import Budget
from bakery.values import closest

#: Fields a ``for_each`` template may use.
TEMPLATE_FIELDS = ("item", "stem", "name", "parent", "dir", "index")

#: Widest field a template may format (``{index:>N}``), and the most precision it may ask.
MAX_TEMPLATE_WIDTH = 4096


class Templates:
    """Fills ``for_each`` templates: each distinct string is checked once (only the
    :data:`TEMPLATE_FIELDS`, no attribute or index lookups, no nested fields, widths and
    precisions at most :data:`MAX_TEMPLATE_WIDTH`) and every filled string counts against
    the recipe's expansion budget."""

    def __init__(self, budget: Budget):
        self.budget = budget
        self.checked: set = set()

    def check(self, text: str) -> None:
        if text in self.checked:
            return
        import string

        for _, field_name, spec, _ in string.Formatter().parse(text):
            if field_name is None:
                continue
            if field_name not in TEMPLATE_FIELDS:
                close = closest(field_name, TEMPLATE_FIELDS)
                raise ValueError(f"unknown field '{{{field_name}}}' in '{text}'" +
                                 (f" (did you mean '{{{close}}}'?)" if close else ""))
            if "{" in spec:
                raise ValueError(f"a format spec cannot hold a field: '{text}'")
            if any(len(n) > 4 or int(n) > MAX_TEMPLATE_WIDTH for n in re.findall(r"\d+", spec)):
                raise ValueError(f"a field is at most {MAX_TEMPLATE_WIDTH} wide or precise, "
                                 f"not '{{{field_name}:{spec}}}'")
        self.checked.add(text)

    def fill(self, value, fields: dict, doc, keys, product: str):
        """``value`` with every string in it (nested mappings and lists included, so
        ``expect:`` too) formatted from the template ``fields``."""
        if isinstance(value, str):
            if "{" not in value and "}" not in value:
                return value
            try:
                self.check(value)
                text = value.format_map(fields)
            except (KeyError, ValueError, IndexError, AttributeError) as exc:
                raise recipe_error(doc, keys, f"bad template: {exc}", product=product,
                                   hint="templates may use " +
                                   ", ".join(f"{{{f}}}" for f in TEMPLATE_FIELDS)) from None
            self.budget.take(len(text), doc, keys, "for_each templates", product)
            return text
        if isinstance(value, dict):
            return {k: self.fill(v, fields, doc, keys + (k,), product) for k, v in value.items()}
        if isinstance(value, list):
            return [self.fill(v, fields, doc, keys + (i,), product) for i, v in enumerate(value)]
        return value
