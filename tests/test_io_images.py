"""Image I/O: exact round trips, metadata, determinism, bad inputs, range policy."""

from __future__ import annotations

import ast
import hashlib
from pathlib import Path

import numpy as np
import pytest
from support import run_subprocess

from bakery.errors import InputError, OutputError, UsageError
from bakery.io import images, quantise
from bakery.values import EXR_LOSSLESS


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _codes(rng, shape, bits):
    top = 2**bits - 1
    return rng.integers(0, top + 1, size=shape) / top


@pytest.mark.parametrize("channels", [1, 2, 3, 4])
@pytest.mark.parametrize("bits,depth", [(8, "uint8"), (16, "uint16")])
def test_png_round_trip_is_exact(tmp_path, channels, bits, depth):
    rng = np.random.default_rng(1)
    pixels = _codes(rng, (13, 17, channels), bits).astype(np.float32)
    if channels in (2, 4):
        pixels[..., -1] = 0.0  # zero alpha must not wipe the packed colour channels
    path = tmp_path / "a.png"
    images.write_image(path, pixels, depth=depth)
    back, info = images.read_image(path)
    assert back.dtype == np.float32 and back.shape == pixels.shape
    np.testing.assert_array_equal(np.rint(back * (2**bits - 1)), np.rint(pixels * (2**bits - 1)))
    assert info.depth == depth and info.channels == channels


def test_png_quantises_to_nearest_code(tmp_path):
    pixels = np.array([[[0.5 / 255 - 1e-4, 0.5 / 255 + 1e-4, 127.6 / 255]]], np.float32)
    images.write_image(tmp_path / "q.png", pixels)
    back, _ = images.read_image(tmp_path / "q.png")
    np.testing.assert_array_equal(np.rint(back[0, 0] * 255), [0, 1, 128])


@pytest.mark.parametrize("depth,dtype", [("half", np.float16), ("float", np.float32)])
def test_exr_round_trip_exact_where_representable(tmp_path, depth, dtype):
    rng = np.random.default_rng(2)
    pixels = (rng.standard_normal((9, 11, 3)) * 1000).astype(dtype).astype(np.float32)
    path = tmp_path / "a.exr"
    report = images.write_image(path, pixels, depth=depth, colorspace="linear",
                                channel_names=("X", "Y", "Z"))
    assert report.clamped == 0
    back, info = images.read_image(path)
    np.testing.assert_array_equal(back, pixels)
    assert info.depth == depth
    assert info.channel_names == ("X", "Y", "Z")
    assert info.colorspace == "lin_rec709_scene"


@pytest.mark.parametrize("compression", EXR_LOSSLESS)
def test_exr_lossless_compressions_are_exact_and_kept(tmp_path, compression):
    import OpenImageIO as oiio

    pixels = np.linspace(-2, 2, 8 * 8 * 3, dtype=np.float32).reshape(8, 8, 3)
    path = tmp_path / "c.exr"
    images.write_image(path, pixels, depth="float", compression=compression)
    np.testing.assert_array_equal(images.read_image(path)[0], pixels)
    assert oiio.ImageInput.open(str(path)).spec().get_string_attribute("compression") == compression


def test_unknown_exr_compression_is_refused(tmp_path):
    with pytest.raises(UsageError, match="unknown EXR compression 'bogus'"):
        images.write_image(tmp_path / "c.exr", np.zeros((2, 2, 3), np.float32), compression="bogus")
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name,depth", [("d.exr", "half"), ("d.exr", "float"), ("d.png", "uint8"),
                                        ("d.png", "uint16"), ("d.tif", "uint16")])
def test_writes_are_deterministic(tmp_path, name, depth):
    pixels = np.random.default_rng(3).random((32, 32, 3), dtype=np.float32)
    a, b = tmp_path / "a" / name, tmp_path / "b" / name
    images.write_image(a, pixels, depth=depth)
    images.write_image(b, pixels, depth=depth)
    assert _digest(a) == _digest(b)
    assert b"DateTime" not in a.read_bytes() and b"capDate" not in a.read_bytes()


def test_half_overflow_is_clamped_and_counted(tmp_path):
    pixels = np.array([[[1e6, -1e6, 65504.0], [70000.0, 1.0, -65505.0]]], np.float32)
    report = images.write_image(tmp_path / "h.exr", pixels, depth="half")
    assert report.clamped == 4
    assert "clamped" in report.warnings[0]
    back, _ = images.read_image(tmp_path / "h.exr")
    assert np.isfinite(back).all()
    np.testing.assert_array_equal(back[0, 0], [65504, -65504, 65504])
    np.testing.assert_array_equal(back[0, 1], [65504, 1, -65504])


def test_float_exr_keeps_large_values(tmp_path):
    pixels = np.full((2, 2, 3), 1e30, np.float32)
    assert images.write_image(tmp_path / "f.exr", pixels, depth="float").clamped == 0
    np.testing.assert_array_equal(images.read_image(tmp_path / "f.exr")[0], pixels)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_are_refused_on_write(tmp_path, bad):
    pixels = np.zeros((4, 4, 3), np.float32)
    pixels[1, 2, 0] = bad
    with pytest.raises(OutputError, match="refusing to write 1 NaN/Inf"):
        images.write_image(tmp_path / "n.exr", pixels)
    assert not list(tmp_path.iterdir())


def test_non_finite_values_are_read_as_they_are(tmp_path):
    import OpenImageIO as oiio

    pixels = np.array([[[np.nan, np.inf, -np.inf]]], np.float32)
    spec = oiio.ImageSpec(1, 1, 3, "float")
    out = oiio.ImageOutput.create(str(tmp_path / "n.exr"))
    out.open(str(tmp_path / "n.exr"), spec)
    out.write_image(pixels)
    out.close()
    back, _ = images.read_image(tmp_path / "n.exr")
    assert np.isnan(back[0, 0, 0]) and back[0, 0, 1] == np.inf and back[0, 0, 2] == -np.inf


def test_unsigned_outputs_clip_and_count(tmp_path):
    report = images.write_image(tmp_path / "c.png", np.array([[[-0.5, 0.5, 1.5]]], np.float32))
    assert report.clamped == 2


# ---------------------------------------------------------------------------- bad input

def _good_file(tmp_path, name):
    path = tmp_path / ("good_" + name)
    images.write_image(path, np.random.default_rng(0).random((64, 64, 3), dtype=np.float32))
    return path


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        images.read_image(tmp_path / "missing.png")


def test_zero_byte_file(tmp_path):
    (tmp_path / "zero.exr").write_bytes(b"")
    with pytest.raises(InputError, match=r"empty file \(0 bytes\)"):
        images.read_image(tmp_path / "zero.exr")


@pytest.mark.parametrize("name", ["t.png", "t.exr"])
def test_truncated_file(tmp_path, name):
    good = _good_file(tmp_path, name)
    data = good.read_bytes()
    bad = tmp_path / name
    bad.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="truncated or corrupt"):
        images.read_image(bad)


def test_text_file_named_png(tmp_path):
    (tmp_path / "text.png").write_text("this is not an image\n")
    with pytest.raises(InputError, match="cannot read .*text.png as an image"):
        images.read_image(tmp_path / "text.png")


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("x")  # a file where a folder should be: unwritable even for root
    with pytest.raises(OutputError, match="cannot write into folder"):
        images.write_image(blocker / "out.png", np.zeros((2, 2, 3), np.float32))


def test_unknown_output_extension(tmp_path):
    with pytest.raises(OutputError, match=r"unknown output extension '\.xyz'"):
        images.write_image(tmp_path / "out.xyz", np.zeros((2, 2, 3), np.float32))
    assert not list(tmp_path.iterdir())


def test_depth_not_storable_in_format(tmp_path):
    with pytest.raises(UsageError, match="cannot store depth 'half'"):
        images.write_image(tmp_path / "out.png", np.zeros((2, 2, 3), np.float32), depth="half")


def test_failed_write_keeps_the_older_good_file(tmp_path):
    target = tmp_path / "keep.exr"
    images.write_image(target, np.ones((4, 4, 3), np.float32))
    before = _digest(target)
    bad = np.ones((4, 4, 3), np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(OutputError):
        images.write_image(target, bad)
    assert _digest(target) == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.exr"]


def test_other_formats_read(tmp_path):
    ramp = np.linspace(0.2, 0.8, 16, dtype=np.float32)
    pixels = np.stack(np.broadcast_arrays(ramp[None, :], ramp[:, None], 0.5), -1)
    for name in ["a.tif", "a.hdr", "a.jpg"]:
        images.write_image(tmp_path / name, pixels)
        back, _ = images.read_image(tmp_path / name)
        assert back.shape == (16, 16, 3)
        np.testing.assert_allclose(back, pixels, atol=0.03 if name.endswith("jpg") else 0.01)


def test_multipart_exr(tmp_path):
    parts = [(f"p{i}", np.full((4, 4, 3), i, np.float32)) for i in range(3)]
    images.write_parts(tmp_path / "m.exr", parts)
    back = images.read_subimages(tmp_path / "m.exr")
    assert [n for n, _ in back] == ["p0", "p1", "p2"]
    for i, (_, px) in enumerate(back):
        assert (px == i).all()


def test_png_compression_level(tmp_path):
    pixels = np.random.default_rng(7).random((64, 64, 3), dtype=np.float32)
    images.write_image(tmp_path / "fast.png", pixels, compression="1")
    images.write_image(tmp_path / "small.png", pixels, compression="9")
    a, _ = images.read_image(tmp_path / "fast.png")
    b, _ = images.read_image(tmp_path / "small.png")
    np.testing.assert_array_equal(a, b)
    with pytest.raises(UsageError, match="zlib level"):
        images.write_image(tmp_path / "bad.png", pixels, compression="zip")
    with pytest.raises(UsageError, match="EXR and PNG files only"):
        images.write_image(tmp_path / "bad.tif", pixels, compression="zip")


def test_unchanged_output_is_not_rewritten(tmp_path):
    import os

    pixels = np.random.default_rng(9).random((8, 8, 3), dtype=np.float32)
    target = tmp_path / "same.png"
    images.write_image(target, pixels)
    os.utime(target, (1_000_000, 1_000_000))
    images.write_image(target, pixels)
    assert target.stat().st_mtime == 1_000_000
    images.write_image(target, 1 - pixels)
    assert target.stat().st_mtime != 1_000_000
    assert [p.name for p in tmp_path.iterdir()] == ["same.png"]


@pytest.mark.parametrize("name,depth,dtype", [("a.exr", "half", np.float16),
                                              ("a.exr", "float", np.float32),
                                              ("a.png", "uint16", np.float32),
                                              ("a.hdr", None, np.float32)])
def test_read_into_a_callers_array_gives_the_same_values(tmp_path, name, depth, dtype):
    rng = np.random.default_rng(9)
    images.READ_BLOCK_VALUES, saved = 999, images.READ_BLOCK_VALUES   # many row blocks
    try:
        path = tmp_path / name
        images.write_image(path, rng.random((37, 53, 3), dtype=np.float32), depth=depth)
        want, _ = images.read_image(path)
        padded = np.full((39, 54, 3), -1, dtype)
        got, info = images.read_image(path, into=lambda i: padded[1:-1, :i.width])
    finally:
        images.READ_BLOCK_VALUES = saved
    assert info.width == 53 and got.base is not None
    np.testing.assert_array_equal(got.astype(np.float32), want)
    np.testing.assert_array_equal(padded[0], -1)       # nothing written outside the view
    np.testing.assert_array_equal(padded[:, 53], -1)
    with pytest.raises(ValueError, match="int32"):
        images.read_image(path, into=lambda i: np.empty((37, 53, 3), np.int32))


def test_stored_halves_are_written_as_they_are(tmp_path):
    report = images.WriteReport("x", "half")
    stored = quantise.to_stored(np.array([[[1e6, -1e6, 0.5]]], np.float32), "half", report)
    assert stored.dtype == np.float16 and report.clamped == 2
    path = tmp_path / "s.exr"
    images.write_image(path, stored, depth="half")
    np.testing.assert_array_equal(images.read_image(path)[0], [[[65504, -65504, 0.5]]])


def test_rgbe_values_are_what_a_radiance_file_holds(tmp_path):
    rng = np.random.default_rng(12)
    img = (rng.random((40, 50, 3)) ** 3 * 100).astype(np.float32)
    img[0, :6] = [[0, 0, 0], [1e-30, 0, 0], [1, 2, 3], [65504, 1, 1e-3], [1e30, 1e-5, 3],
                  [0.5, 0.5, 0.5]]
    path = tmp_path / "x.hdr"
    images.write_image(path, img)
    back, _ = images.read_image(path)
    np.testing.assert_array_equal(quantise.rgbe_values(img), back)
    assert not np.array_equal(back, img)            # the format does lose precision


def test_io_modules_import_no_private_names():
    """A helper one module of ``bakery.io`` uses from another has a public name."""
    found = []
    for path in sorted(Path(images.__file__).parent.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("bakery"):
                found += [f"{path.name}:{node.lineno} {node.module}.{alias.name}"
                          for alias in node.names if alias.name.startswith("_")]
    assert found == []


def test_importing_images_loads_no_codec_or_compiler():
    """OpenImageIO, the encoders' packages and numba load on first use, not on import."""
    lazy = ("OpenImageIO", "numba", "PIL", "fpng", "isal", "etcpak", "texture2ddecoder")
    res = run_subprocess("-c", "import sys, bakery.io.images, bakery.io.encoders\n"
                               f"print([m for m in {lazy!r} if m in sys.modules])")
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


@pytest.mark.parametrize("name, depth", [("c.png", "uint8"), ("c.png", "uint16"),
                                         ("c.tif", "uint8"), ("c.tif", "uint16")])
def test_integer_files_read_as_openimageio_scales_every_code(tmp_path, name, depth):
    """8/16-bit files are read as their codes and scaled by bakery: every code gives the
    float OpenImageIO's own conversion gives, bit for bit."""
    from bakery.io.oiio import load_oiio

    oiio = load_oiio()
    dtype = np.uint8 if depth == "uint8" else np.uint16
    codes = np.arange(np.iinfo(dtype).max + 1, dtype=dtype).reshape(-1, 64, 1)
    path = tmp_path / name
    images.write_image(path, codes, depth=depth)
    got, info = images.read_image(path)
    inp = oiio.ImageInput.open(str(path))
    want = np.asarray(inp.read_image("float"), np.float32).reshape(got.shape)
    inp.close()
    assert info.depth == depth and got.dtype == np.float32
    assert got.tobytes() == want.tobytes()
