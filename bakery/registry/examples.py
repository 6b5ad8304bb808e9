"""Worked examples of the commands that are not ops (``bake``, ``plan``, ``test``, ...).

The ops' own examples are in their declarations (:mod:`bakery.registry.ops`). Each is run
from the project's root on the files shipped under ``recipes/``, writing under ``out/``;
like the ops', they end the command's ``--help``, fill its docs page and run in the suite
(``tests/test_examples.py``).
"""

from __future__ import annotations

from bakery.registry.spec import Example

COMMAND_EXAMPLES: dict[str, tuple[Example, ...]] = {
    "bake": (
        Example("bakery bake recipes/examples/normals.yaml --report out/normals-run.json",
                "Bakes the normal-map examples recipe (only what is out of date) and writes "
                "the run's report as JSON."),
        Example("bakery bake recipes/examples/normals.yaml --force --cache out/cache -q",
                "Bakes every product of the same recipe again through a shared cache folder, "
                "storing each for other machines and checkouts."),
    ),
    "plan": (
        Example("bakery plan recipes/demo.yaml",
                "Says what a bake of the demo recipe would run and why, baking nothing."),
    ),
    "clean": (
        Example("bakery clean recipes/demo.yaml",
                "Removes the temporary files killed runs left beside the demo's outputs."),
    ),
    "test": (
        Example("bakery test recipes/examples/normals.yaml --html out/normals-test",
                "Bakes the recipe's products that have goldens into a scratch folder, "
                "compares them, and writes a page of thumbnails and figures."),
    ),
    "schema": (
        Example("bakery schema", "Prints the JSON Schema of recipes, for editors."),
    ),
    "info": (
        Example("bakery info recipes/demo/sky.exr --json",
                "Prints the panorama's size, channels, sample type and colour space as JSON."),
    ),
    "cache": (
        Example("bakery cache info out/cache",
                "Shows what the cache folder filled by bake's second example holds."),
        Example("bakery cache gc out/cache --max-size 100M",
                "Shrinks that cache to at most 100 MB, least recently used entries first."),
    ),
    "worker": (
        Example("bakery worker status",
                "Shows whether a resident worker serves this install: its process, the "
                "commands it has served, the kernels it holds and its memory."),
    ),
}
