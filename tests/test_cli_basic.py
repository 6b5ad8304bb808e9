"""CLI basics: version, info, exit codes, laziness of heavy imports."""

from __future__ import annotations

import json

import numpy as np
import pytest
from support import assets_or_skip, run_subprocess

from bakery.io import images

HEAVY = ("trimesh", "xatlas", "numba")


def test_version(run_cli):
    res = run_cli("--version")
    assert res.code == 0 and "0.1.0" in res.out


def test_help_does_not_import_heavy_packages():
    code = ("import sys; from bakery.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            f"print([m for m in {HEAVY!r} + ('OpenImageIO',) if m in sys.modules])")
    res = run_subprocess("-c", code)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "[]"


@pytest.mark.parametrize("args", [["--help"], ["bench", "--help"], ["bench", "mesh", "--help"]])
def test_bench_help_imports_no_benchmark_and_no_numpy(args):
    code = ("import sys; from bakery.cli import main\n"
            f"try:\n    main({args!r})\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m == 'numpy' or m.startswith('bakery.bench.')"
            " and m != 'bakery.bench.commands'))")
    res = run_subprocess("-c", code)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert lines[-1] == "[]" and any("bench" in line for line in lines), res.stdout


def test_info_does_not_import_mesh_packages(tmp_path):
    images.write_image(tmp_path / "a.png", np.zeros((4, 4, 3), np.float32))
    code = ("import sys; from bakery.cli import main\n"
            f"try:\n    main(['info', {str(tmp_path / 'a.png')!r}])\nexcept SystemExit:\n    pass\n"
            f"print([m for m in {HEAVY!r} if m in sys.modules])")
    res = run_subprocess("-c", code)
    assert res.stdout.strip().splitlines()[-1] == "[]", res.stdout + res.stderr


def test_no_module_is_named_like_a_standard_library_module():
    """A module named ``inspect.py`` is what ``import inspect`` finds when its folder is on
    sys.path (a script run from it, some tools). Module files only: the package ``bakery.io``
    is not checked."""
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "bakery"
    clashes = [str(p.relative_to(root.parent)) for p in sorted(root.rglob("*.py"))
               if p.stem in sys.stdlib_module_names]
    assert clashes == []


def test_info_reports_stats_and_non_finite(tmp_path, run_cli):
    pixels = np.zeros((4, 5, 3), np.float32)
    pixels[..., 0] = np.arange(20).reshape(4, 5)
    pixels[0, 0, 1] = np.nan
    pixels[1, 1, 2] = np.inf
    pixels[2, 2, 1] = np.nan
    import OpenImageIO as oiio

    path = str(tmp_path / "n.exr")
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(5, 4, 3, "float"))
    out.write_image(pixels)
    out.close()
    res = run_cli("info", path, "--json")
    assert res.code == 0, res.err
    desc = json.loads(res.out)
    assert (desc["width"], desc["height"], desc["channels"]) == (5, 4, 3)
    assert desc["depth"] == "float"
    assert desc["nan_texels"] == 2 and desc["inf_texels"] == 1
    r = desc["channel_stats"][0]
    assert (r["min"], r["max"], r["mean"]) == (0.0, 19.0, 9.5)
    res = run_cli("info", path)
    assert "2 NaN, 1 Inf" in res.out


@pytest.mark.parametrize("name", ["a.png", "a.exr", "a.tif", "a.hdr", "a.jpg"])
def test_info_on_formats(tmp_path, run_cli, name):
    images.write_image(tmp_path / name, np.full((3, 3, 3), 0.5, np.float32))
    res = run_cli("info", tmp_path / name)
    assert res.code == 0, res.err
    assert "3 x 3" in res.out


def test_info_on_real_jpeg(run_cli):
    res = run_cli("info", assets_or_skip("env", "field.jpg"), "--json")
    assert res.code == 0 and json.loads(res.out)["width"] == 1024


@pytest.mark.parametrize("setup,message", [
    ("missing", "no such file"),
    ("zero", "empty file"),
    ("text", "cannot read"),
])
def test_info_bad_inputs_exit_4(tmp_path, run_cli, setup, message):
    path = tmp_path / "x.png"
    if setup == "zero":
        path.write_bytes(b"")
    elif setup == "text":
        path.write_text("hello")
    res = run_cli("info", path)
    assert res.code == 4
    assert message in res.err and "x.png" in res.err and "hint:" in res.err


def test_usage_error_exit_2(run_cli):
    assert run_cli("info").code == 2
    assert run_cli("no-such-command").code == 2


def test_verbose_shows_traceback(tmp_path, run_cli):
    res = run_cli("--verbose", "info", tmp_path / "missing.png")
    assert res.code == 4 and "Traceback" in res.err


@pytest.mark.parametrize("args", [
    ("--verbose", "info", "{missing}"), ("info", "{missing}", "--verbose"),
    ("info", "{missing}", "-v"), ("info", "-v", "{missing}")])
def test_global_options_work_after_the_command_too(tmp_path, run_cli, args):
    res = run_cli(*[a.format(missing=tmp_path / "missing.png") for a in args])
    assert res.code == 4 and "Traceback" in res.err, res.err


def test_quiet_and_max_samples_work_before_and_after_the_command(tmp_path, run_cli):
    images.write_image(tmp_path / "h.png", np.zeros((8, 8, 1), np.float32))
    for args in (("-q", "normal", tmp_path / "h.png", "-o", tmp_path / "n.png"),
                 ("normal", tmp_path / "h.png", "-o", tmp_path / "n.png", "-q")):
        res = run_cli(*args)
        assert res.code == 0 and res.err == "", res.err
    for args in (("--max-samples", "10", "info", tmp_path / "h.png"),
                 ("info", tmp_path / "h.png", "--max-samples", "10")):
        res = run_cli(*args)
        assert res.code == 4 and "budget of 10 samples" in res.err, res.err
    assert run_cli("info", tmp_path / "h.png").code == 0   # for that command only


def test_choice_options_say_which_choice_was_meant(tmp_path, run_cli):
    images.write_image(tmp_path / "h.png", np.zeros((8, 8, 1), np.float32))
    res = run_cli("normal", tmp_path / "h.png", "-o", tmp_path / "n.png", "--kernel", "sobell")
    assert res.code == 2 and "did you mean 'sobel'?" in res.err, res.err
    assert "--kernel: must be one of" in res.err
    res = run_cli("normal", tmp_path / "h.png", "-o", tmp_path / "n.exr",
                  "--compression", "zipp")
    assert res.code == 2 and "did you mean 'zip'?" in res.err, res.err
    assert "--compression: unknown compression 'zipp'" in res.err   # the label once
    assert "'compression'" not in res.err
    assert not (tmp_path / "n.exr").exists()


def test_bench_containers_help_shows_its_own_size(run_cli):
    res = run_cli("bench", "containers", "--help")
    assert res.code == 0, res.err
    assert "[default: 1024]" in res.out and "normal map" in res.out
    assert "Object-space" not in res.out
    mesh = run_cli("bench", "mesh", "--help")
    assert "[default: 2048]" in mesh.out


def test_maps_with_no_finite_texel_are_refused_naming_the_file(tmp_path):
    import OpenImageIO as oiio

    from bakery.bakes.common import read_height, read_normal_map
    from bakery.errors import BakeError
    from bakery.report import Report

    path = str(tmp_path / "nan.exr")
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(4, 4, 3, "float"))
    out.write_image(np.full((4, 4, 3), np.nan, np.float32))
    out.close()
    for read in (lambda: read_normal_map(path, green="opengl", report=Report("t")),
                 lambda: read_height(path, channel="r", invert=False, on_nonfinite="fill",
                                     report=Report("t"))):
        with pytest.raises(BakeError) as exc:
            read()
        assert "nan.exr" in str(exc.value) and exc.value.hint


def test_info_says_what_a_png_declares_about_its_colour_space(tmp_path, run_cli):
    # bakery's data maps carry no colour chunk: untagged, shown as Raw (not OIIO's guess)
    assert run_cli("brdf", "-o", tmp_path / "lut.png", "--size", "8", "--samples", "16",
                   "-q").code == 0
    images.write_image(tmp_path / "n.png", np.full((4, 4, 3), 0.5, np.float32),
                       colorspace="data")
    images.write_image(tmp_path / "c.png", np.full((4, 4, 3), 0.5, np.float32),
                       colorspace="srgb")
    for name in ("lut.png", "n.png"):
        desc = json.loads(run_cli("info", tmp_path / name, "--json").out)
        assert desc["colorspace"] == "Raw" and desc["colorspace_declared"] is False
        line = run_cli("info", tmp_path / name).out.splitlines()[0]
        assert "colour space Raw (untagged" in line and "srgb" not in line
    desc = json.loads(run_cli("info", tmp_path / "c.png", "--json").out)
    assert "srgb" in desc["colorspace"].lower() and desc["colorspace_declared"] is True


@pytest.mark.parametrize("entry", ["script", "module"])
def test_a_ctrl_c_while_starting_exits_130_without_a_traceback(tmp_path, entry):
    import os
    import signal
    import subprocess
    import sys
    import time
    from pathlib import Path

    from support import slow_batch

    import bakery

    slow_batch(tmp_path, 3, "h", "r.yaml")   # busy for longer than the last delay
    cmd = [str(Path(sys.executable).parent / "bakery")] if entry == "script" \
        else [sys.executable, "-m", "bakery"]
    ours = str(Path(bakery.__file__).parent)
    # the installed command as a user starts it: not the suite's PYTHONPATH (tests/conftest.py)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    seen = []
    for delay in (0.0, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.7, 1.0):
        proc = subprocess.Popen(cmd + ["bake", "r.yaml"], cwd=tmp_path, text=True, env=env,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        time.sleep(delay)
        proc.send_signal(signal.SIGINT)
        try:
            _, err = proc.communicate(timeout=120)   # a bound against a hang, not a speed test
        except subprocess.TimeoutExpired:
            proc.kill()
            pytest.fail(f"no exit {delay} s after the start and a SIGINT")
        seen.append((delay, proc.returncode))
        first_line = 'bakery/__main__.py", line 1,' in err and "_startup.py" not in err
        if proc.returncode != 130 and (ours not in err or first_line):
            # it came before the interpreter ran any of bakery's code (in site), or while it
            # was still loading the first module, the one that installs the handlers
            continue
        assert proc.returncode == 130, (delay, proc.returncode, err)
        assert "Traceback" not in err and "interrupted" in err, (delay, err)
    # the interpreter's own start (site, an editable install's finder) can take a few tenths
    # of a second on a loaded machine; the later delays land in bakery's imports and run
    assert any(code == 130 for _, code in seen), seen


def test_a_signal_that_a_library_swallows_still_stops_the_command(tmp_path, run_cli,
                                                                  monkeypatch):
    # third-party code wraps optional imports in `except BaseException` (trimesh): the
    # Interrupted a Ctrl-C raises there is lost, yet the command must neither commit a file
    # nor exit 0
    import os
    import signal

    from bakery.bakes import normals

    real = normals.bake_normal

    def swallowing(params, **kwargs):
        try:
            os.kill(os.getpid(), signal.SIGINT)
            for _ in range(100_000):   # the handler runs at the next bytecode boundary
                pass
        except BaseException:  # noqa: BLE001, S110 -- what such a library does
            pass
        return real(params, **kwargs)

    monkeypatch.setattr(normals, "bake_normal", swallowing)
    images.write_image(tmp_path / "h.png", np.zeros((8, 8, 1), np.float32))
    res = run_cli("normal", tmp_path / "h.png", "-o", tmp_path / "n.png")
    assert res.code == 130 and "interrupted" in res.err, res.err
    assert not (tmp_path / "n.png").exists()
    monkeypatch.undo()   # the next command starts with no signal on record
    assert run_cli("normal", tmp_path / "h.png", "-o", tmp_path / "n.png").code == 0


def _numeric_params():
    from bakery.registry import OPS

    return [(op.name, p.name) for op in OPS.values() for p in op.params
            if p.type in (int, float) and (p.min is not None or p.max is not None)]


def _command_line(tmp_path, op, *extra):
    """``bakery COMMAND [--MODE] SLOTS... -o OUT`` for ``op`` (the slots' files need not exist:
    parameters are checked before any file is read)."""
    args = [op.command or op.name]
    if op.mode:
        args += [f"--{op.mode[0]}", op.mode[1]]
    for p in op.params:
        if p.required and p.flag not in extra:
            args += [p.flag, str(p.type(p.min if p.min is not None and p.min > 0 else 1))]
    for slot in op.slots:
        if slot.required:
            args += ([] if slot.positional else [slot.flag]) + [str(tmp_path / f"{slot.name}.exr")]
    return args + ["-o", str(tmp_path / "out.exr"), *extra]


@pytest.mark.parametrize("op_name,name", _numeric_params())
def test_every_out_of_range_parameter_names_its_option_once(tmp_path, run_cli, op_name, name):
    from bakery.registry import OPS

    op = OPS[op_name]
    p = next(p for p in op.params if p.name == name)
    bad = p.max + abs(p.max) + 1 if p.max is not None else p.min - abs(p.min) - 1
    bad = int(bad) if p.type is int else bad
    res = run_cli(*_command_line(tmp_path, op, p.flag, str(bad)))
    assert res.code == 2 and "out of range" in res.err, res.err
    assert res.err.count(p.flag) == 1 and f"'{p.name}'" not in res.err, res.err
    assert f"{p.flag}: {p.type(bad)} is out of range [{p.min:g}, {p.max:g}]" in res.err, res.err
    assert not (tmp_path / "out.exr").exists()
    if p.type is float:
        res = run_cli(*_command_line(tmp_path, op, p.flag, "1e400"))
        assert res.code == 2 and f"{p.flag}: must be finite, not inf" in res.err, res.err
        assert res.err.count(p.flag) == 1 and f"'{p.name}'" not in res.err, res.err


@pytest.mark.parametrize("closed", ["2>&-", "<&- >&- 2>&-"])
def test_a_command_started_with_closed_streams_bakes_and_exits_0(tmp_path, closed):
    import subprocess
    import sys

    images.write_image(tmp_path / "h.png", np.linspace(0, 1, 64, dtype=np.float32)
                       .reshape(8, 8), depth="uint16")
    script = f"exec {closed}; exec {sys.executable} -m bakery normal h.png -o n.png --mips"
    res = subprocess.run(["bash", "-c", script], cwd=tmp_path, check=False,
                         capture_output=True, text=True)
    assert res.returncode == 0, res
    assert images.read_image(tmp_path / "n_mip3.png")[0].shape == (1, 1, 3)


def test_standard_output_on_a_full_disk_is_an_output_error(tmp_path):
    import subprocess
    import sys

    images.write_image(tmp_path / "h.png", np.zeros((4, 4), np.float32), depth="uint16")
    with open("/dev/full", "w") as full:
        res = subprocess.run([sys.executable, "-m", "bakery", "info", "h.png"], cwd=tmp_path,
                             stdout=full, stderr=subprocess.PIPE, text=True, check=False)
    assert res.returncode == 6, res.stderr
    assert res.stderr.strip() == ("bakery: output error: cannot write the standard output: "
                                  "No space left on device")


def test_file_names_that_are_not_utf8_are_read_and_written(tmp_path, run_cli):
    import os

    folder = os.fsdecode(os.fsencode(str(tmp_path)) + b"/d\xfd")
    os.mkdir(folder)
    height = os.fsdecode(os.fsencode(folder) + b"/h\xff.png")
    images.write_image(tmp_path / "plain.png", np.linspace(0, 1, 64, dtype=np.float32)
                       .reshape(8, 8), depth="uint16")
    os.rename(tmp_path / "plain.png", height)
    for ext in ("png", "exr", "tif"):
        out = os.fsdecode(os.fsencode(folder) + b"/n\xfe." + ext.encode())
        res = run_cli("normal", height, "-o", out, "-q")
        assert res.code == 0, res.err
        back = images.read_image(out)[0]
        assert back.shape == (8, 8, 3) and np.isfinite(back).all()
    import subprocess
    import sys

    shown = subprocess.run([sys.executable, "-m", "bakery", "info", os.fsencode(height)],
                           capture_output=True, check=False)
    assert shown.returncode == 0, shown.stderr
    assert shown.stdout.startswith(os.fsencode(height) + b": png 8 x 8")   # its own bytes


def test_a_signal_while_a_native_library_loads_is_answered_once_it_has_loaded():
    """A SIGINT inside :func:`signals_deferred` (the import of OpenImageIO, whose nanobind
    enum set-up aborts the process on a Python exception) raises Interrupted at the block's
    end, not inside it; outside a block it raises at once."""
    import os
    import signal

    from bakery import errors

    old = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    errors.install_signal_handlers()
    try:
        reached_end = False
        with pytest.raises(errors.Interrupted), errors.signals_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            reached_end = True
        assert reached_end
        with pytest.raises(errors.Interrupted):
            os.kill(os.getpid(), signal.SIGINT)
    finally:
        errors.command_finished()
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])
