"""Recipe runs that stay sane: the state store, confinement, leftovers, messages, scale."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
from support import slow_batch

from bakery.errors import RecipeError
from bakery.io import images
from bakery.recipe import load_recipe
from bakery.recipe.run import run
from bakery.recipe.state import State, state_path

RECIPE = "version: 1\ninputs: {h: h.png}\nproducts:\n  n: {op: normal, height: h, output: out/n.png}\n"


@pytest.fixture
def folder(tmp_path, monkeypatch):
    images.write_image(tmp_path / "h.png", np.random.default_rng(2).random((8, 8, 1),
                                                                           dtype=np.float32))
    (tmp_path / "r.yaml").write_text(RECIPE)
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("content", ["null", "[]", "42",
                                     ('{"format": 2, "files": {}, '
                                      '"products": {"n": "text"}}'), "[" * 5000 + "]" * 5000,
                                     "{not json", '{"format": 2, "files": [], "products": {}}',
                                     '{"format": 2, "files": {"a": "b"}, "products": {}}'])
def test_a_state_of_any_shape_is_set_aside_and_the_run_goes_on(folder, run_cli, content):
    path = state_path(folder / "r.yaml")
    path.write_text(content)
    res = run_cli("bake", "r.yaml")
    assert res.code == 0, res.err
    assert "set aside" in res.err and "warning" in res.err
    assert path.with_name(path.name + ".bad").read_text() == content
    assert json.loads(path.read_text())["products"]["n"]["outputs"]
    res = run_cli("plan", "r.yaml")
    assert res.code == 0 and "up to date" in res.out and "warning" not in res.err


def test_two_recipes_in_one_folder_keep_their_own_state(folder, run_cli):
    (folder / "s.yaml").write_text(RECIPE.replace("out/n.png", "out/m.png").replace(
        "{op: normal,", "{op: normal, scale: 2,"))
    for recipe in ("r.yaml", "s.yaml"):
        assert run_cli("bake", recipe).code == 0
    for _ in range(2):
        for recipe in ("r.yaml", "s.yaml"):
            res = run_cli("plan", recipe)
            assert "up to date" in res.out, res.out
    assert state_path(folder / "r.yaml") != state_path(folder / "s.yaml")


def test_a_products_output_onto_anothers_cube_face_is_refused(folder):
    images.write_image(folder / "e.exr", np.ones((4, 8, 3), np.float32))
    (folder / "c.yaml").write_text(
        "version: 1\ninputs: {h: h.png, e: e.exr}\nproducts:\n"
        "  c: {op: cubemap, latlong: e, size: 2, output: out/sky.png}\n"
        "  n: {op: normal, height: h, output: out/sky_pz.png}\n")
    with pytest.raises(RecipeError, match="'c' writes too"):
        load_recipe(folder / "c.yaml")


@pytest.mark.parametrize("output", ["../elsewhere.png", "/tmp/bakery-outside.png",
                                    "out/../../x.png"])
def test_outputs_stay_in_the_recipe_folder_unless_allowed(folder, run_cli, output):
    (folder / "o.yaml").write_text(RECIPE.replace("out/n.png", output))
    res = run_cli("bake", "o.yaml")
    assert res.code == 3 and "outside the recipe's folder" in res.err and "'n'" in res.err
    assert "o.yaml:4:" in res.err
    allowed = str(Path(os.path.realpath(folder / output)).parent)
    res = run_cli("plan", "o.yaml", "--allow-outside", allowed)
    assert res.code == 0, res.err


def test_a_set_value_cannot_lead_outside(folder, run_cli):
    (folder / "v.yaml").write_text(RECIPE.replace("out/n.png", "'${dir}/n.png'").replace(
        "version: 1\n", "version: 1\nvars: {dir: out}\n"))
    assert run_cli("plan", "v.yaml").code == 0
    res = run_cli("plan", "v.yaml", "--set", "dir=../..")
    assert res.code == 3 and "outside" in res.err


def test_the_recipe_key_allows_a_folder(folder, run_cli):
    (folder.parent / "shared-out").mkdir(exist_ok=True)
    (folder / "k.yaml").write_text(RECIPE.replace("out/n.png", "../shared-out/n.png").replace(
        "version: 1\n", "version: 1\nallow_outside: [../shared-out]\n"))
    assert run_cli("bake", "k.yaml").code == 0
    assert (folder.parent / "shared-out" / "n.png").exists()


def test_leftovers_of_a_killed_run_are_removed_by_the_next(folder, run_cli):
    (folder / "out").mkdir()
    leftover = folder / "out" / ".n.png.a1b2c3d4.partial.png"
    leftover.write_bytes(b"x" * 1000)
    os.utime(leftover, (time.time() - 60, time.time() - 60))
    user = folder / "out" / "keep.partial.png"
    user.write_bytes(b"mine")
    assert run_cli("bake", "r.yaml").code == 0
    assert not leftover.exists() and user.exists()


def test_bakery_clean_removes_leftovers_and_optionally_the_state(folder, run_cli):
    assert run_cli("bake", "r.yaml").code == 0
    leftover = folder / "out" / ".bk0123abcd.partial.png"
    leftover.write_bytes(b"x")
    res = run_cli("clean", "r.yaml", "--state")
    assert res.code == 0 and not leftover.exists() and not state_path(folder / "r.yaml").exists()
    assert (folder / "out" / "n.png").exists()


def test_quiet_bake_still_prints_its_errors(folder, run_cli):
    (folder / "h.png").write_bytes(b"\x89PNG\r\n\x1a\ngarbage")
    res = run_cli("bake", "r.yaml", "-q")
    assert res.code == 4
    assert "failed" in res.err and "h.png" in res.err


def test_a_native_library_message_is_folded_into_one_error(folder, run_cli):
    data = (folder / "h.png").read_bytes()
    (folder / "t.png").write_bytes(data[: len(data) // 2])
    res = run_cli("normal", "t.png", "-o", "n.png")
    assert res.code == 4
    lines = res.err.strip().splitlines()
    assert lines[0].startswith("bakery: input error:") and "t.png" in lines[0]
    assert len(lines) <= 2


def test_report_and_depfile_cannot_overwrite_the_recipe_or_outputs(folder, run_cli):
    for args in (["--report", "r.yaml"], ["--depfile", "h.png"], ["--report", "out/n.png"],
                 ["--report", "x.json", "--depfile", "x.json"]):
        res = run_cli("bake", "r.yaml", *args)
        assert res.code == 2, (args, res.err)
    assert (folder / "r.yaml").read_text() == RECIPE


def test_face_names_axes_and_compression_are_checked_at_load(folder, run_cli):
    images.write_image(folder / "e.exr", np.ones((4, 8, 3), np.float32))
    cases = {
        "  c: {op: cubemap, latlong: e, size: 2, face_names: 'a,a', output: out/c.exr}\n":
            "face names",
        "  c: {op: cubemap, latlong: e, size: 2, compression: lzw, output: out/c.exr}\n":
            "unknown compression",
        "  c: {op: cubemap, latlong: e, size: 2, compression: 1, output: out/c.exr}\n":
            "zlib level",
    }
    for line, message in cases.items():
        (folder / "f.yaml").write_text("version: 1\ninputs: {e: e.exr}\nproducts:\n" + line)
        res = run_cli("plan", "f.yaml")
        assert res.code == 3 and message in res.err and "f.yaml:4:" in res.err, res.err
    (folder / "f.yaml").write_text("version: 1\ninputs: {e: e.exr}\nproducts:\n  c: {op: cubemap,"
                                   " latlong: e, size: 2, compression: 1, output: out/c.png}\n")
    assert run_cli("bake", "f.yaml").code == 0   # a zlib level, as the CLI takes it


def test_state_reads_what_it_wrote(folder):
    rec = load_recipe(folder / "r.yaml")
    run(rec)
    state = State(state_path(rec.path))
    assert state.warning is None and set(state.products) == {"n"}


def test_finished_products_survive_a_kill_through_the_journal(folder):
    path = state_path(folder / "r.yaml")
    state = State(path)
    entry = {"op": "normal/1", "bakery": "x", "params": "p", "inputs": "i", "key": "k",
             "outputs": {str(folder / "out" / "n.png"): [1, 2]}}
    state.record("n", entry)                   # a run killed here never reached save()
    with open(state.journal, "a") as f:
        f.write('{"product": "m", "entr')       # a torn last line
    again = State(path)
    assert again.warning is None and again.products == {"n": entry}
    again.save()
    assert not again.journal.exists() and State(path).products == {"n": entry}


def test_a_killed_run_leaves_what_finished_and_the_next_run_skips_it(folder, run_cli):
    import signal
    import subprocess
    import sys

    slow_batch(folder, 4, "b", "k.yaml")
    proc = subprocess.Popen([sys.executable, "-m", "bakery", "bake", "k.yaml"], cwd=folder,
                            stderr=subprocess.PIPE, text=True)
    journal = State(state_path(folder / "k.yaml")).journal
    deadline = time.time() + 60                # kill once a product is journalled as finished
    while time.time() < deadline and not (journal.exists() and b'"n[b0]"' in journal.read_bytes()):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    if not journal.exists():
        pytest.skip("the run finished (and compacted its journal) before it was killed")
    # finished: journalled (an output renamed into place but not yet journalled is rebuilt)
    finished = set(State(state_path(folder / "k.yaml")).products)
    assert "n[b0]" in finished, "nothing finished before the kill"
    res = run_cli("plan", "k.yaml")
    status = {line.split("  ")[-2].strip(): line for line in res.out.splitlines()}
    for name in finished:
        assert "up to date" in status[name], res.out


_CONCURRENT = """
import sys
from bakery.recipe import load_recipe
from bakery.recipe.run import run
r = run(load_recipe(sys.argv[1]), sys.argv[2:])
sys.exit(r.exit_code)
"""


def test_two_concurrent_runs_keep_each_others_records(tmp_path):
    import subprocess
    import sys

    import numpy as np

    from bakery.io import images
    from bakery.recipe import load_recipe
    from bakery.recipe.run import Status, run

    rng = np.random.default_rng(0)
    inputs, products = ["inputs:"], ["products:"]
    for i in range(40):
        images.write_image(tmp_path / f"h{i}.png", rng.random((96, 96, 1), dtype=np.float32),
                           depth="uint16")
        inputs.append(f"  h{i}: h{i}.png")
        products.append(f"  p{i}: {{op: normal, height: h{i}, output: out/p{i}.png}}")
    lines = ["version: 1", *inputs, *products]
    recipe = tmp_path / "r.yaml"
    recipe.write_text("\n".join(lines) + "\n")
    names = [f"p{i}" for i in range(40)]
    a = subprocess.Popen([sys.executable, "-c", _CONCURRENT, str(recipe), *names[:20]])
    b = subprocess.Popen([sys.executable, "-c", _CONCURRENT, str(recipe), *names[20:]])
    assert a.wait(120) == 0 and b.wait(120) == 0
    again = run(load_recipe(recipe))
    assert {o.status for o in again.outcomes} == {Status.UP_TO_DATE}, \
        [o.name for o in again.outcomes if o.status is not Status.UP_TO_DATE]


@pytest.mark.parametrize("dangling", [True, False])
def test_a_state_lock_that_is_a_link_is_refused_never_followed(folder, run_cli, dangling):
    elsewhere = folder / "elsewhere"
    elsewhere.mkdir()
    if not dangling:
        (elsewhere / "newlock").write_text("someone's file")
    lock = state_path(folder / "r.yaml").with_name(".r.yaml.bakery-state.json.lock")
    lock.symlink_to(elsewhere / "newlock")
    res = run_cli("bake", "r.yaml")
    assert res.code == 6 and lock.name in res.err and "symbolic link" in res.err, res.err
    assert [p.name for p in elsewhere.iterdir()] == ([] if dangling else ["newlock"])
    if not dangling:
        assert (elsewhere / "newlock").read_text() == "someone's file"
    lock.unlink()
    assert run_cli("bake", "r.yaml").code == 0 and lock.is_file() and not lock.is_symlink()


@pytest.mark.parametrize("which", ["state", "journal"])
@pytest.mark.parametrize("kind", ["link", "fifo"])
def test_a_state_or_journal_that_is_a_link_or_fifo_is_never_followed(folder, run_cli, which,
                                                                     kind):
    # bakery's own files beside the recipe: a link is not written through (a journal link
    # to ../outside created that file), a FIFO does not hang the run
    elsewhere = folder / "elsewhere"
    elsewhere.mkdir()
    state = state_path(folder / "r.yaml")
    path = state if which == "state" else state.with_name(state.name + ".journal")
    if kind == "link":
        path.symlink_to(elsewhere / "target")
    else:
        os.mkfifo(path)
    res = run_cli("bake", "r.yaml")
    assert res.code == 0, res.err
    assert list(elsewhere.iterdir()) == []
    assert state.is_file() and not state.is_symlink()
    assert "up to date" in run_cli("plan", "r.yaml").out
