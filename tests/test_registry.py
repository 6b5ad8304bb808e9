"""The op registry: every surface derived from one declaration, and rules checked before work."""

from __future__ import annotations

import dataclasses
import inspect
import shutil
import subprocess
import sys
from pathlib import Path

import click
import numpy as np
import pytest

from bakery.cli import cli
from bakery.io import images
from bakery.recipe.schema import json_schema
from bakery.registry import OPS, MipFamily, commands, get_op
from bakery.registry.docs import (
    OTHER_COMMANDS,
    differences,
    exit_codes,
    op_page,
    pages,
    recipe_example,
)
from bakery.registry.docs import main as docs_main
from bakery.registry.spec import Example

ROOT = Path(__file__).resolve().parents[1]
COMMON_OPTIONS = {"output", "report_path", "quiet", "verbose", "max_samples"}   # + global


@pytest.mark.parametrize("command", sorted(commands()))
def test_cli_options_are_the_declarations(command):
    ops = commands()[command]
    cmd = cli.commands[command]
    by_name = {p.name: p for p in cmd.params}
    declared = {s.name for o in ops for s in o.slots} | {p.name for o in ops for p in o.params}
    declared |= {old for o in ops for item in o.params + o.slots for old in item.aliases}
    modes = {ops[0].mode[0]} if len(ops) > 1 else set()
    assert set(by_name) - {"help"} == declared | COMMON_OPTIONS | modes
    for op in ops:
        for p in op.params:
            opt = by_name[p.name]
            assert opt.opts[0] == p.flag or opt.opts[0].startswith(p.flag + "/") or \
                p.flag in opt.opts
            if op.choice_outputs(p):   # transfer --map NAME[=FILE], repeated
                assert opt.multiple
            elif p.choices:
                assert tuple(opt.type.choices) == p.choices
            elif p.type is bool:
                assert opt.is_flag and opt.default == p.default
            else:
                assert opt.type.name == {float: "float", int: "integer", str: "text"}[p.type]
            assert opt.required == p.required
        for s in op.slots:
            assert isinstance(by_name[s.name], click.Argument) == s.positional


@pytest.mark.parametrize("name", sorted(OPS))
def test_recipe_schema_is_the_declaration(name):
    op = get_op(name)
    variant = next(v for v in json_schema()["properties"]["products"]["additionalProperties"]
                   ["oneOf"] if v["properties"]["op"] == {"const": name})
    props = variant["properties"]
    assert set(props) == {"op", "output", "expect", "for_each"} | \
        {s.name for s in op.slots} | set(op.param_names) | set(op.renamed)
    assert all(props[old].get("deprecated") for old in op.renamed)
    for p in op.params:
        schema = props[p.name]
        inner = schema["anyOf"][0] if "anyOf" in schema else schema
        if p.choices:
            assert [c for c in inner["enum"] if c is not None] == list(p.choices)
        if p.min is not None:
            assert inner["minimum"] == p.min and inner["maximum"] == p.max
    either = {alt["anyOf"][0]["required"][0] for alt in variant.get("allOf", ())}
    assert set(variant["required"]) | either == {"op", "output"} | \
        {s.name for s in op.slots if s.required} | {p.name for p in op.params if p.required}


@pytest.mark.parametrize("name", sorted(OPS))
def test_bake_functions_take_the_parameters_object_and_the_declared_inputs(name):
    op = get_op(name)
    sig = inspect.signature(op.function())
    first, *rest = sig.parameters.values()
    assert first.name == "params" and first.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD
    assert all(p.kind is inspect.Parameter.KEYWORD_ONLY for p in rest)
    assert all(p.default is inspect.Parameter.empty for p in rest), \
        "defaults live in the registry only"
    assert {p.name for p in rest} == {"output"} | {s.name for s in op.slots}


def _params_read(module_names) -> set[str]:
    """Every ``params.NAME`` read in the source of ``module_names``."""
    import ast
    import importlib

    read = set()
    for module in module_names:
        source = inspect.getsource(importlib.import_module(module))
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and \
                    node.value.id == "params":
                read.add(node.attr)
    return read


def test_every_declared_parameter_is_read_and_every_read_is_declared():
    """A parameter added to a declaration and not used, or read under a name the declaration
    does not have, is drift: the bakes and the ops they hand the object to read each one as
    ``params.NAME``."""
    import pkgutil

    import bakery.bakes
    import bakery.ops
    from bakery.registry.spec import choice_output

    modules = [f"bakery.bakes.{m.name}" for m in pkgutil.iter_modules(bakery.bakes.__path__)]
    modules += [f"bakery.ops.{m.name}" for m in pkgutil.iter_modules(bakery.ops.__path__)
                if not m.ispkg]
    read = _params_read(modules)
    for op in OPS.values():
        # the files of further choices (transfer's NAME_output) are read with their choice
        read_with = {choice_output(c) for p in op.params if p.name in read and
                     op.choice_outputs(p) for c in p.choices}
        missing = set(op.param_names) - read - read_with
        assert not missing, f"op '{op.name}' declares {sorted(missing)}, which nothing reads"
    declared = {p.name for op in OPS.values() for p in op.params}
    assert read <= declared | {"values"}, f"read, not declared: {sorted(read - declared)}"


def test_command_pages_are_generated_from_the_declarations():
    assert differences(ROOT) == [], "run: python -m bakery.registry.docs --write"
    assert set(pages()) == {f"{c}.md" for c in [*commands(), *OTHER_COMMANDS]} | {"index.md"}
    listed = [c for c in cli.commands if not cli.commands[c].hidden]
    assert sorted(listed) == sorted([*commands(), *OTHER_COMMANDS]), "a command has no page"


def _project_copy(tmp_path: Path) -> Path:
    shutil.copytree(ROOT / "docs" / "commands", tmp_path / "docs" / "commands")
    shutil.copy(ROOT / "mkdocs.yml", tmp_path / "mkdocs.yml")
    return tmp_path


def test_command_page_drift_is_caught(tmp_path, capsys):
    root = _project_copy(tmp_path)
    page = root / "docs" / "commands" / "cubemap.md"
    text = page.read_text(encoding="utf-8")
    row = "| `--size N` | `size` | integer | required | 1 to 16384 texels |"
    assert row in text
    page.write_text(text.replace(row, row.replace("16384", "8192")), encoding="utf-8")
    (root / "docs" / "commands" / "brdf.md").unlink()
    (root / "docs" / "commands" / "gone.md").write_text("# bakery gone\n", encoding="utf-8")
    site = root / "mkdocs.yml"
    site.write_text(site.read_text().replace("    - bakery latlong: commands/latlong.md\n", ""))
    assert differences(root) == ["docs/commands/cubemap.md", "docs/commands/brdf.md",
                                 "docs/commands/gone.md", "mkdocs.yml"]
    assert docs_main(["--check", str(root)]) == 1
    assert "cubemap.md: differs from the declarations" in capsys.readouterr().err
    assert docs_main(["--write", str(root)]) == 0
    assert differences(root) == [] and page.read_text(encoding="utf-8") == text
    assert not (root / "docs" / "commands" / "gone.md").exists()
    assert docs_main(["--check", str(root)]) == 0


def test_a_pages_examples_come_from_the_declaration(monkeypatch):
    op = OPS["brdf"]
    example = Example("bakery brdf -o out/brdf.png --size 32", "a 32 x 32 split-sum table")
    monkeypatch.setitem(OPS, "brdf", dataclasses.replace(op, examples=(example,)))
    page = op_page("brdf")
    assert page.endswith("## Examples\n\nA 32 x 32 split-sum table.\n\n```sh\n"
                         "bakery brdf -o out/brdf.png --size 32\n```\n")


@pytest.mark.parametrize("op", sorted(OPS))
def test_a_pages_recipe_form_is_a_valid_recipe(tmp_path, op):
    """The recipe form on each page loads and validates as a recipe."""
    from bakery.recipe import load_recipe

    text = recipe_example(OPS[op])
    assert f"op: {op}" in text and f"    op: {op}\n" in op_page(OPS[op].command or op)
    recipe = tmp_path / "r.yaml"
    recipe.write_text(text, encoding="utf-8")
    loaded = load_recipe(recipe)
    assert list(loaded.products) == [op]


def test_every_exit_code_of_the_errors_table_has_its_class():
    from bakery import errors

    rows = exit_codes()
    assert [int(code) for code, _, _ in rows] == [0, 1, 2, 3, 4, 5, 6, 7, 130, 143]
    classes = {c for c in vars(errors).values()
               if isinstance(c, type) and issubclass(c, errors.BakeryError)}
    assert {c.exit_code for c in classes} <= {int(code) for code, _, _ in rows}
    index = pages()["index.md"]
    for code, cls, _ in rows:
        assert f"| {code} | {f'`{cls}`' if cls else ''} |" in index


def test_cube_outputs_are_known_before_running():
    op = get_op("cubemap")
    params = op.validate({"size": 8, "mips": True, "layout": "faces"}, {"latlong"},
                         Path("sky.png"))
    files = op.output_files(Path("out/sky.png"), params)
    assert len(files) == 6 * 4   # 8, 4, 2, 1
    assert files[0] == Path("out/sky_px.png") and files[-1] == Path("out/sky_nz_mip3.png")
    parts = op.validate({"size": 8, "mips": True, "layout": "exr-parts"}, {"latlong"},
                        Path("sky.exr"))
    assert op.output_files(Path("sky.exr"), parts) == [Path("sky.exr")]


def test_normal_mips_are_a_family():
    op = get_op("normal")
    params = op.validate({"mips": True}, {"height"}, Path("n.png"))
    out, fam = op.output_files(Path("d/n.png"), params)
    assert out == Path("d/n.png") and isinstance(fam, MipFamily)
    assert fam.matches(Path("d/n_mip3.png")) and not fam.matches(Path("d/n_mip0.png"))
    assert not fam.matches(Path("d/n_mipx.png")) and not fam.matches(Path("e/n_mip1.png"))


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _height(tmp_path: Path) -> None:
    images.write_image(tmp_path / "h.png", np.zeros((8, 8, 1), np.float32))


def test_recipe_cross_parameter_rule_fails_at_validation(tmp_path):
    _height(tmp_path)
    recipe = _write(tmp_path / "r.yaml", "version: 1\ninputs: {h: h.png}\nproducts:\n"
                    "  n:\n    op: normal\n    height: h\n    kernel: spectral\n"
                    "    border: clamp\n    output: n.png\n")
    res = subprocess.run([sys.executable, "-m", "bakery", "bake", str(recipe)],
                         capture_output=True, text=True, check=False)
    assert res.returncode == 3, res.stderr
    assert f"{recipe}:7:13" in res.stderr and "spectral" in res.stderr
    assert "product 'n'" in res.stderr and not (tmp_path / "n.png").exists()


def test_cli_option_of_another_mode_is_refused(tmp_path, run_cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _height(tmp_path)
    res = run_cli("normal", "h.png", "-o", "n.png", "--size", "64")
    assert res.code == 2 and "--space object" in res.err and "--size" in res.err
    assert not (tmp_path / "n.png").exists()
    res = run_cli("normal", "h.png", "-o", "n.png", "--space", "object", "--mesh", "m.obj",
                  "--xy")
    assert res.code == 2 and "--xy applies to --space tangent" in res.err


@pytest.mark.parametrize("args,message", [
    (["--kernel", "spectral"], "tiling"),
    (["--compression", "zip"], "zlib level"),
    (["--depth", "half"], "cannot store depth"),
])
def test_cli_rules_refuse_before_any_work(tmp_path, run_cli, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    _height(tmp_path)
    res = run_cli("normal", "h.png", "-o", "n.png", *args)
    assert res.code == 2 and message in res.err, res.err


def test_cubemap_samples_rule(tmp_path, run_cli, monkeypatch):
    monkeypatch.chdir(tmp_path)
    images.write_image(tmp_path / "e.exr", np.ones((4, 8, 3), np.float32))
    res = run_cli("cubemap", "e.exr", "-o", "c.exr", "--size", "2", "--filter", "bilinear",
                  "--samples", "3")
    assert res.code == 2 and "--samples" in res.err and "supersample" in res.err


@pytest.mark.parametrize("second", ["out/../out/x.png", "./out/x.png"])
def test_recipe_two_spellings_of_one_output_clash(tmp_path, second):
    from bakery.errors import RecipeError
    from bakery.recipe import load_recipe

    _height(tmp_path)
    recipe = _write(tmp_path / "r.yaml", "version: 1\ninputs: {h: h.png}\nproducts:\n"
                    "  a: {op: normal, height: h, output: out/x.png}\n"
                    f"  b: {{op: normal, height: h, scale: 2, output: {second}}}\n")
    with pytest.raises(RecipeError, match="writes .* which product 'a' writes too"):
        load_recipe(recipe)


def test_recipe_mip_family_clashes_with_another_output(tmp_path):
    from bakery.errors import RecipeError
    from bakery.recipe import load_recipe

    _height(tmp_path)
    recipe = _write(tmp_path / "r.yaml", "version: 1\ninputs: {h: h.png}\nproducts:\n"
                    "  a: {op: normal, height: h, mips: true, output: n.png}\n"
                    "  b: {op: normal, height: h, output: n_mip2.png}\n")
    with pytest.raises(RecipeError, match="'a' writes too"):
        load_recipe(recipe)


@pytest.mark.parametrize("output,what", [("h.png", "input 'h'"), ("r.yaml", "the recipe"),
                                         ("sub/../h.png", "input 'h'")])
def test_recipe_output_onto_what_it_reads_is_refused(tmp_path, output, what):
    from bakery.errors import RecipeError
    from bakery.recipe import load_recipe

    _height(tmp_path)
    (tmp_path / "sub").mkdir()
    recipe = _write(tmp_path / "r.yaml", "version: 1\ninputs: {h: h.png}\nproducts:\n"
                    f"  a: {{op: normal, height: h, output: {output}}}\n")
    before = (tmp_path / "h.png").read_bytes()
    with pytest.raises(RecipeError, match=f"would overwrite .*{what}"):
        load_recipe(recipe)
    assert (tmp_path / "h.png").read_bytes() == before


def test_parameters_of_one_name_agree_within_a_command():
    for ops in commands().values():
        seen = {}
        for op in ops:
            for p in op.params:
                assert seen.setdefault(p.name, p) == p


def test_parameter_errors_name_the_parameter_once():
    from bakery.registry import Param, ParamError

    size = Param("size", int, 8, min=1, max=16384)
    for value, detail in [(-3, "-3 is out of range [1, 16384]"),
                          ("1:30", "must be int, not str ('1:30')")]:
        with pytest.raises(ParamError) as info:
            size.check(value)
        assert info.value.detail == detail and info.value.message == f"size: {detail}"
    with pytest.raises(ParamError) as info:
        Param("invert", bool, False).check("yes")
    assert "write true or false" in info.value.hint
