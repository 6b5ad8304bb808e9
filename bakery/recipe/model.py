"""The validated recipe: its inputs, its products (one operation each) and its batches.

Built by :func:`bakery.recipe.validate.validate` from a loaded
:class:`~bakery.recipe.load.Document`; paths are resolved against the recipe's folder.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

from bakery.recipe.load import Document
from bakery.registry import OpSpec

#: The recipe format's version (``version: 1``).
SCHEMA_VERSION = 1


@dataclass
class Ref:
    """What an input slot names: a recipe input, another product, or a (batch) path."""

    kind: str     # "input", "product" or "path"
    name: str     # input/product name, or the resolved path for "path"


@dataclass
class Product:
    name: str
    op: OpSpec
    params: dict
    inputs: dict            # slot -> Ref
    output: Path
    extra_outputs: dict     # param -> Path (the op's ``writes`` parameters)
    expect: list = field(default_factory=list)
    where: str = ""
    batch: str | None = None   # the for_each product it was expanded from

    @functools.cached_property
    def all_outputs(self) -> list:
        """Every file the product writes: paths, and :class:`MipFamily` where the count of mip
        files depends on the input (from the op's declaration). Cached: call
        :meth:`moved` after changing ``output`` or ``extra_outputs``."""
        return self.op.output_files(self.output, self.resolved_params)

    def moved(self) -> None:
        """Forget the cached output list (the outputs were moved, as ``bakery test`` does)."""
        self.__dict__.pop("all_outputs", None)

    @property
    def resolved_params(self) -> dict:
        """The parameters with output-path parameters resolved against the recipe folder."""
        if not self.extra_outputs:
            return self.params
        return {**self.params, **{k: str(v) for k, v in self.extra_outputs.items()}}


@dataclass
class Recipe:
    path: Path
    root: Path
    inputs: dict            # name -> (Path, where)
    products: dict          # name -> Product
    document: Document
    batches: dict = field(default_factory=dict)   # for_each name -> Batch

    def glob_folders(self, names) -> list[Path]:
        """The folders whose listings decide the batches of the products ``names``."""
        wanted = {self.products[n].batch for n in names} - {None}
        return sorted({f for b in wanted for f in self.batches[b].folders})


@dataclass
class Batch:
    """A ``for_each`` product as written: the products it expanded into (in item order) and,
    for a glob, the folders whose listing decides its items (a depfile names them, so Make
    reruns when a file is added or removed there)."""

    name: str
    products: list
    folders: list
