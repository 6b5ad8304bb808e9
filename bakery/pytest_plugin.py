"""pytest plugin (entry point ``pytest11``): recipes with ``expect:`` entries as test items.

pytest collects ``*.yaml`` files that parse as bakery recipes (``version`` and
``products`` at the top) and have at least one ``expect:``; each expected
product becomes an item ``recipe.yaml::product``. The recipe is baked once per
file into a scratch folder and each item compares its outputs with their
goldens (:mod:`bakery.regress`). Other YAML files are left alone.
"""

from __future__ import annotations

import pytest


def pytest_collect_file(parent, file_path):
    from bakery.recipe.check import looks_like_recipe

    if file_path.suffix == ".yaml" and looks_like_recipe(file_path, with_expect=True):
        return RecipeFile.from_parent(parent, path=file_path)
    return None


class RecipeFile(pytest.File):
    def collect(self):
        from bakery.recipe import load_recipe

        recipe = load_recipe(self.path)
        self._checks = None
        for name, product in recipe.products.items():
            if product.expect:
                yield RecipeItem.from_parent(self, name=name)

    def checks(self):
        if self._checks is None:
            from bakery.recipe.check import check_recipe

            found, _ = check_recipe(self.path)
            self._checks = found
        return self._checks


class RecipeItem(pytest.Item):
    def runtest(self):
        checks = [c for c in self.parent.checks() if c.product == self.name]
        failed = [c for c in checks if not c.ok]
        if failed:
            raise RecipeExpectationFailure(failed)

    def repr_failure(self, excinfo):
        if isinstance(excinfo.value, RecipeExpectationFailure):
            return "\n".join(f"{c.product}: {c.message}" + (f"\n  difference image: {c.diff}"
                                                            if c.diff else "")
                             for c in excinfo.value.checks)
        return super().repr_failure(excinfo)

    def reportinfo(self):
        return self.path, 0, f"recipe product {self.name}"


class RecipeExpectationFailure(Exception):
    def __init__(self, checks):
        super().__init__(checks)
        self.checks = checks
