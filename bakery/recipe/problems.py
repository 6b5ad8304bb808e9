"""Recipe errors at their place: a message at the recipe's file:line:column (and product),
and the problems of one validation collected to be reported together."""

from __future__ import annotations

from bakery.errors import RecipeError, RecipeErrors
from bakery.recipe.load import Document

#: The most problems one validation reports before it stops counting.
MAX_PROBLEMS = 20


def recipe_error(doc: Document, keys, message: str, hint: str | None = None,
                 product: str | None = None, at_key: bool = False) -> RecipeError:
    """A :class:`RecipeError` at the value under ``keys`` in ``doc`` (at the key itself with
    ``at_key``), naming ``product`` when given."""
    where = doc.where_key(*keys) if at_key else doc.where(*keys)
    label = f"product '{product}': " if product else ""
    return RecipeError(f"{where}: {label}{message}", hint=hint)


class Problems:
    """The recipe errors of one validation, reported together (up to :data:`MAX_PROBLEMS`)."""

    def __init__(self):
        self.errors: list = []

    def add(self, exc: RecipeError) -> None:
        self.errors.extend(exc.errors if isinstance(exc, RecipeErrors) else [exc])
        if len(self.errors) >= MAX_PROBLEMS:
            raise RecipeErrors(self.errors[:MAX_PROBLEMS], truncated=True) from None

    def check(self) -> None:
        if len(self.errors) == 1:
            raise self.errors[0]
        if self.errors:
            raise RecipeErrors(self.errors)
