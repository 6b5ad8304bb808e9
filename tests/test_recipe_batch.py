"""Batch recipes that hold: templates everywhere, colliding items, batches as targets, every
validation error at once, depfiles that cover glob folders (checked with make)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from test_recipe import write_recipe as recipe

from bakery.errors import RecipeError, RecipeErrors
from bakery.io import images
from bakery.recipe import load_recipe
from bakery.recipe.batches import glob_folders
from bakery.recipe.problems import MAX_PROBLEMS

BAKERY = str(Path(sys.executable).parent / "bakery")


def heights(folder: Path, names) -> None:
    rng = np.random.default_rng(len(names))
    for n in names:
        path = folder / n
        path.parent.mkdir(parents=True, exist_ok=True)
        images.write_image(path, rng.random((16, 16, 1), dtype=np.float32), depth="uint16")


BATCH = """\
    version: 1
    products:
      tiles:
        op: normal
        for_each: {glob: "h/*.png"}
        height: "{item}"
        output: "out/{stem}_n.png"
        expect: {golden: "goldens/{stem}_n.png", max_deg: 0.5}
    """


def test_templates_fill_expect_so_update_goldens_writes_one_golden_per_item(tmp_path, run_cli):
    heights(tmp_path, [f"h/t{i}.png" for i in range(4)])
    path = recipe(tmp_path, BATCH)
    rec = load_recipe(path)
    goldens = [rec.products[f"tiles[t{i}]"].expect[0]["golden"] for i in range(4)]
    assert [g.name for g in goldens] == [f"t{i}_n.png" for i in range(4)]
    res = run_cli("test", path, "--update-goldens")
    assert res.code == 0, res.out + res.err
    assert sorted(p.name for p in (tmp_path / "goldens").iterdir()) == \
        [f"t{i}_n.png" for i in range(4)]
    res = run_cli("test", path)
    assert res.code == 0 and "4 passed, 0 failed" in res.out, res.out
    # each golden is its own item's: swapping two makes exactly those two fail
    g = tmp_path / "goldens"
    os.replace(g / "t0_n.png", g / "swap.png")
    os.replace(g / "t1_n.png", g / "t0_n.png")
    os.replace(g / "swap.png", g / "t1_n.png")
    res = run_cli("test", path)
    assert res.code == 7 and "2 passed, 2 failed" in res.out, res.out


def test_items_with_one_stem_from_two_folders_are_refused_naming_both(tmp_path, run_cli):
    heights(tmp_path, ["a/h.png", "b/h.png"])
    path = recipe(tmp_path, """\
        version: 1
        products:
          tiles:
            op: normal
            for_each: {glob: "*/h.png"}
            height: "{item}"
            output: "out/{stem}_n.png"
        """)
    res = run_cli("bake", path)
    assert res.code == 3
    assert "a/h.png" in res.err and "b/h.png" in res.err and "tiles[h]" in res.err
    assert "r.yaml:5:" in res.err and "{parent}" in res.err   # where, and what to do
    assert not (tmp_path / "out").exists()


def test_the_as_template_disambiguates_items(tmp_path, run_cli):
    heights(tmp_path, ["a/h.png", "b/h.png"])
    path = recipe(tmp_path, """\
        version: 1
        products:
          tiles:
            op: normal
            for_each: {glob: "*/h.png", as: "{parent}_{stem}"}
            height: "{item}"
            output: "out/{parent}/{stem}_n.png"
        """)
    res = run_cli("bake", path)
    assert res.code == 0, res.err
    assert "tiles[a_h]" in res.err and "tiles[b_h]" in res.err
    assert (tmp_path / "out" / "a" / "h_n.png").exists()
    assert (tmp_path / "out" / "b" / "h_n.png").exists()


def test_an_item_may_not_take_a_plain_products_name(tmp_path):
    heights(tmp_path, ["h/x.png"])
    path = recipe(tmp_path, """\
        version: 1
        products:
          "tiles[x]": {op: normal, height: h/x.png, output: out/plain.png}
          tiles: {op: normal, for_each: [h/x.png], height: "{item}", output: "out/{stem}.png"}
        """)
    with pytest.raises(RecipeError, match=r"both make product 'tiles\[x\]'"):
        load_recipe(path)


def test_a_batch_is_a_target(tmp_path, run_cli):
    heights(tmp_path, ["h/a.png", "h/b.png", "solo.png"])
    path = recipe(tmp_path, """\
        version: 1
        inputs: {solo: solo.png}
        products:
          tiles: {op: normal, for_each: {glob: "h/*.png"}, height: "{item}",
                  output: "out/{stem}.png"}
          single: {op: normal, height: solo, output: out/single.png}
        """)
    res = run_cli("plan", path, "tiles")
    assert "tiles[a]" in res.out and "tiles[b]" in res.out
    assert "left out" in res.out and "single" in res.out
    res = run_cli("bake", path, "tiles")
    assert res.code == 0, res.err
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["a.png", "b.png"]
    res = run_cli("bake", path, "tils")
    assert res.code == 3 and "no product or batch named 'tils'" in res.err
    assert "did you mean 'tiles'" in res.err


def test_every_validation_error_is_reported_in_one_run(tmp_path, run_cli):
    path = recipe(tmp_path, """\
        version: 1
        inputs: {h: h.png}
        products:
          a: {op: normal, height: h, scael: 1, output: out/a.png}
          b: {op: normall, height: h, output: out/b.png}
          c: {op: normal, height: nowhere, output: out/c.png}
          d: {op: normal, height: h, border: wrapp, output: out/d.png}
          e: {op: normal, height: h, output: out/g.png}
          f: {op: normal, height: h, output: ../outside.png}
          g: {op: normal, height: h, output: out/g.png}
        """)
    res = run_cli("bake", path)
    assert res.code == 3
    assert "problems in the recipe" in res.err
    for line, text in [(4, "unknown key 'scael'"), (5, "unknown op 'normall'"),
                       (6, "'nowhere' is neither an input nor a product"), (7, "border"),
                       (10, "which product 'e' writes too"), (9, "outside the recipe's folder")]:
        assert f"r.yaml:{line}:" in res.err and text in res.err, (line, text, res.err)
    assert res.err.count("hint:") >= 5


def test_the_count_of_reported_errors_is_bounded(tmp_path):
    body = "\n".join(f"  p{i}: {{op: normal, height: h, scael: 1, output: out/{i}.png}}"
                     for i in range(MAX_PROBLEMS + 30))
    path = tmp_path / "r.yaml"
    path.write_text("version: 1\ninputs: {h: h.png}\nproducts:\n" + body + "\n")
    with pytest.raises(RecipeErrors) as info:
        load_recipe(path)
    assert len(info.value.errors) == MAX_PROBLEMS
    assert "stopped counting" in str(info.value)


def test_glob_folders_name_every_listing_the_pattern_reads(tmp_path):
    for d in ["a/x", "a/y", "b/x", "c"]:
        (tmp_path / d).mkdir(parents=True)
    assert glob_folders(tmp_path, "a/x/*.png") == [tmp_path / "a" / "x"]
    assert glob_folders(tmp_path, "*/x/*.png") == [tmp_path, tmp_path / "a" / "x",
                                                   tmp_path / "b" / "x"]
    assert glob_folders(tmp_path, "a/*/*.png") == [tmp_path / "a", tmp_path / "a" / "x",
                                                   tmp_path / "a" / "y"]
    assert glob_folders(tmp_path, "*.png") == [tmp_path]


def test_depfile_lists_glob_folders(tmp_path, run_cli):
    heights(tmp_path, ["h/t0.png"])
    path = recipe(tmp_path, BATCH.replace("        expect: {golden: \"goldens/{stem}_n.png\", "
                                          "max_deg: 0.5}\n", ""))
    res = run_cli("bake", path, "--depfile", tmp_path / "out.d", "-q")
    assert res.code == 0, res.err
    deps = (tmp_path / "out.d").read_text().split(":", 1)[1].split()
    assert str((tmp_path / "h").resolve()) in deps


@pytest.mark.skipif(shutil.which("make") is None, reason="GNU make is not installed")
def test_make_reruns_when_a_file_is_added_to_or_removed_from_a_globbed_folder(tmp_path):
    heights(tmp_path, ["h/t0.png", "h/t1.png"])
    recipe(tmp_path, BATCH.replace("        expect: {golden: \"goldens/{stem}_n.png\", "
                                   "max_deg: 0.5}\n", ""), "batch.yaml")
    (tmp_path / "Makefile").write_text(textwrap.dedent("""\
        BAKERY ?= bakery
        out/batch.stamp:
        \t$(BAKERY) bake batch.yaml --depfile out/batch.d --depfile-target out/batch.stamp -q
        \t@touch $@
        -include out/batch.d
        """))
    env = dict(os.environ, BAKERY=BAKERY)

    def make(*args):
        return subprocess.run(["make", "-C", str(tmp_path), *args], capture_output=True,
                              text=True, env=env, check=False)

    def age_stamp() -> None:   # as if the last build were a while ago (coarse time stamps)
        stamp = tmp_path / "out" / "batch.stamp"
        st = os.stat(stamp)
        os.utime(stamp, ns=(st.st_atime_ns, st.st_mtime_ns - 10_000_000_000))

    assert make().returncode == 0
    assert make("-q").returncode == 0                  # up to date
    age_stamp()
    heights(tmp_path, ["h/t2.png"])
    assert make("-q").returncode == 1                  # a new file in the globbed folder
    assert make().returncode == 0
    assert (tmp_path / "out" / "t2_n.png").exists()
    assert make("-q").returncode == 0
    age_stamp()
    (tmp_path / "h" / "t0.png").unlink()
    assert make("-q").returncode == 1                  # a file removed


def test_every_missing_input_is_reported_in_one_run(tmp_path, run_cli):
    path = recipe(tmp_path, """\
        version: 1
        inputs: {a: a.png, b: sub/b.png}
        products:
          na: {op: normal, height: a, output: out/a.png}
          nb: {op: normal, height: b, output: out/b.png}
          tiles: {op: normal, for_each: [x.png, y.png], height: "{item}",
                  output: "out/{stem}.png"}
        """)
    res = run_cli("bake", path)
    assert res.code == 4 and "4 input files are missing" in res.err, res.err
    for name in ["a.png", "sub/b.png", "x.png", "y.png"]:
        assert name in res.err
    assert "r.yaml:2:" in res.err   # where the input is named
