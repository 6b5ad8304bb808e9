"""bakery's parallel PNG encoder (bakery/io/png.py), checked against OpenImageIO's reader
(libpng) and zlib."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from bakery.io import images, png


def _chunk_types(data: bytes) -> list[str]:
    i, kinds = 8, []
    while i < len(data):
        (n,) = struct.unpack(">I", data[i:i + 4])
        kinds.append(data[i + 4:i + 8].decode())
        i += 12 + n
    return kinds


def _mixed_image(rng, h, w, c, dtype):
    top = np.iinfo(dtype).max
    y, x = np.mgrid[0:h, 0:w]
    smooth = (np.sin(x / 7.0) * np.cos(y / 5.0) * 0.5 + 0.5)[..., None] * np.ones(c)
    img = (smooth * top).astype(dtype)
    img[h // 3:h // 2] = (rng.random((h // 2 - h // 3, w, c)) * top).astype(dtype)
    img[h // 2:h // 2 + 3] = img[h // 2 - 1]            # repeated rows
    img[:, :4] = 7                                       # a flat band
    return img


@pytest.mark.parametrize("deflate,level", [("zlib", 6), ("isal", 3), ("isal", 0)])
@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize("channels", [1, 2, 3, 4])
def test_every_layout_decodes_exactly_through_libpng(tmp_path, dtype, channels, deflate,
                                                     level, monkeypatch):
    monkeypatch.setattr(png, "SEGMENT_BYTES", 1000)         # several segments
    rng = np.random.default_rng(channels)
    img = _mixed_image(rng, 61, 47, channels, dtype)
    path = tmp_path / "x.png"
    path.write_bytes(png.encode_png(img, level=level, deflate=deflate))
    back, info = images.read_image(path)
    assert info.depth == ("uint8" if dtype == np.uint8 else "uint16")
    top = np.iinfo(dtype).max
    np.testing.assert_array_equal(np.rint(back * top).astype(dtype), img)


def test_bytes_do_not_depend_on_threads_and_segments_join_into_one_stream(monkeypatch):
    monkeypatch.setattr(png, "SEGMENT_BYTES", 4096)         # many segments
    img = _mixed_image(np.random.default_rng(1), 300, 200, 3, np.uint16)
    one = png.encode_png(img, level=6, threads=1)
    two = png.encode_png(img, level=6, threads=2)
    assert one == two
    assert png.encode_png(img, level=3, threads=1, deflate="isal") == \
        png.encode_png(img, level=3, threads=2, deflate="isal")
    # the IDAT stream inflates to the filtered rows, with a valid Adler-32 (zlib checks it)
    i, stream = 8, b""
    while i < len(one):
        (n,) = struct.unpack(">I", one[i:i + 4])
        if one[i + 4:i + 8] == b"IDAT":
            stream += one[i + 8:i + 8 + n]
        i += 12 + n
    raw = zlib.decompress(stream)
    assert len(raw) == 300 * (1 + 200 * 3 * 2)
    # the dictionary keeps the joined stream close to one zlib stream of the same rows
    # (here 4 KiB segments, 39 of them: within 5 percent; 1 MiB segments lose far less)
    assert len(stream) < 1.05 * len(zlib.compress(raw, 6))


def _undo(filtered: np.ndarray, bpp: int) -> np.ndarray:
    """PNG's unfiltering, in plain Python."""
    prev = np.zeros(filtered.shape[1] - 1, np.int64)
    rows = []
    for r in range(len(filtered)):
        kind, data = filtered[r, 0], filtered[r, 1:].astype(np.int64)
        row = np.zeros_like(prev)
        for i in range(len(row)):
            a = row[i - bpp] if i >= bpp else 0
            b, c = prev[i], prev[i - bpp] if i >= bpp else 0
            p = a + b - c
            pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
            paeth = a if pa <= pb and pa <= pc else b if pb <= pc else c
            row[i] = (data[i] + (0, a, b, (a + b) // 2, paeth)[kind]) % 256
        rows.append(row)
        prev = row
    return np.array(rows)


@pytest.mark.parametrize("kind", [None, 0, 1, 2, 3, 4])
def test_every_filter_is_undone(kind):
    rng = np.random.default_rng(2)
    raw = _mixed_image(rng, 80, 64, 3, np.uint8).reshape(80, -1)
    filtered = png.filter_rows(raw, np.zeros(raw.shape[1], np.uint8), 3, kind)
    kinds = set(np.unique(filtered[:, 0]))
    assert len(kinds) >= 3 if kind is None else kinds == {kind}
    np.testing.assert_array_equal(_undo(filtered, 3), raw)


def test_adler32_combine_matches_zlib():
    rng = np.random.default_rng(3)
    for n1, n2 in ((0, 5), (1, 1), (65521, 3), (100_000, 777_777)):
        a, b = rng.bytes(n1), rng.bytes(n2)
        assert png.adler32_combine(zlib.adler32(a), zlib.adler32(b), n2) == zlib.adler32(a + b)


@pytest.mark.parametrize("tag,chunks", [("srgb", {"sRGB", "gAMA", "cHRM"}),
                                        ("linear", {"gAMA"}), ("data", set())])
@pytest.mark.parametrize("depth", ["uint8", "uint16"])
def test_colour_tags_read_back_as_openimageio_writes_them(tmp_path, tag, chunks, depth):
    # 8-bit RGB goes through fpng (its chunks put in), 16-bit through bakery's encoder
    img = np.random.default_rng(4).random((16, 16, 3)).astype(np.float32)
    ours = tmp_path / "ours.png"
    images.write_image(ours, img, depth=depth, colorspace=tag)
    kinds = set(_chunk_types(ours.read_bytes()))
    assert chunks <= kinds and not ({"sRGB", "gAMA", "cHRM"} - chunks) & kinds
    theirs = tmp_path / "theirs.png"     # OpenImageIO's own writer, through attributes
    images.write_image(theirs, img, depth=depth, colorspace=tag, attributes={"x": "1"})
    assert images.read_info(ours).colorspace == images.read_info(theirs).colorspace
    np.testing.assert_array_equal(images.read_image(ours)[0], images.read_image(theirs)[0])


def test_the_report_names_the_encoder(tmp_path):
    img = np.random.default_rng(5).random((8, 8, 3)).astype(np.float32)
    assert images.write_image(tmp_path / "a.png", img, depth="uint16").encoder == "isal 3"
    assert images.write_image(tmp_path / "b.png", img, depth="uint16",
                              compression="fast").encoder == "isal 1"
    assert images.write_image(tmp_path / "b6.png", img, depth="uint16",
                              compression="6").encoder == "zlib 6"
    assert images.write_image(tmp_path / "c.png", img).encoder == "fpng"
    assert images.write_image(tmp_path / "d.png", img, compression="small").encoder == "zlib 9"


def test_header_attributes_go_through_openimageios_writer(tmp_path):
    img = np.random.default_rng(6).random((8, 8, 3)).astype(np.float32)
    for depth in ("uint8", "uint16"):
        path = tmp_path / f"{depth}.png"
        report = images.write_image(path, img, depth=depth, attributes={"bakery:x": "0.5"})
        assert report.encoder.endswith("(OpenImageIO)")
        import OpenImageIO as oiio

        inp = oiio.ImageInput.open(str(path))
        assert inp.spec().get_string_attribute("bakery:x") == "0.5"
        inp.close()
