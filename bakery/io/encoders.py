"""Encoding stored samples into one image file, atomically, and checking what was written.

A write is a list of *parts* ``(data, spec)``: ``data`` the samples the file stores,
``(H, W, C)`` uint8, uint16, float16 or float32 (see :mod:`bakery.io.quantise`), row 0 the
top row; ``spec`` the OpenImageIO ``ImageSpec`` that describes it (size, channels, sample
type, colour-space tag, compression). :func:`write_encoded` runs one of these encoders:

* PNG: fpng for 8-bit RGB and RGBA at the ``fast`` and ``default`` compressions, else
  bakery's own encoder (:mod:`bakery.io.png`: deflate on every core, ISA-L or zlib), as
  :func:`png_encoder` chooses; both encode in memory and Python writes the bytes;
* JPEG: Pillow, at :data:`JPEG_QUALITY`, 4:2:0, encoded in memory;
* everything else (and a PNG whose caller sets header attributes): OpenImageIO.

:func:`write_encoded` writes through :class:`~bakery.io.files.AtomicFile`: the bytes go to
a temporary file in the target's folder, are read back (every part's size and channels;
for :data:`READ_BACK_FORMATS` that OpenImageIO wrote, every pixel) and only then replace
the target. A failure is an :class:`~bakery.errors.OutputError` (exit 6) and leaves the
older file intact.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bakery.errors import OutputError
from bakery.io.files import AtomicFile
from bakery.io.native import quiet_native
from bakery.io.oiio import error_text, last_error, load_oiio
from bakery.values import COMPRESSION_PROFILES

#: Formats that do not store values exactly (hdr: RGBE shares one exponent per texel).
LOSSY_FORMATS = ("jpeg", "webp", "hdr")
#: JPEG quality (Pillow's scale, 1-95 recommended, 100 max); OpenImageIO's default is 98.
JPEG_QUALITY = 98


#: Formats whose OpenImageIO writer can report success on a failed write (a full disk): their
#: files are decoded in full and compared with what was meant before they replace anything.
#: The others report write errors; their files are checked by header (parts, sizes, channels),
#: as are PNGs that bakery encodes in memory and Python writes (fpng, bakery's encoder):
#: Python's writes and ``fsync`` raise on a full disk.
READ_BACK_FORMATS = ("png",)
#: Encoders (``encoder`` of :func:`write_encoded`) whose bytes Python writes.
PYTHON_WRITTEN = ("fpng", "png")


def open_written(oiio, tmp: str, path: Path, config=None):
    """The just-written temporary file opened for reading, or :class:`OutputError`."""
    inp = oiio.ImageInput.open(tmp, config) if config is not None else \
        oiio.ImageInput.open(tmp)
    if inp is None:
        error_text(oiio)
        raise OutputError(f"cannot write {path}: the written file does not read back",
                          hint="is the disk full? The older file (if any) is intact")
    return inp


def _verify_written(tmp: str, path: Path, fmt: str, parts: list[tuple[np.ndarray, object]],
                    lossless: bool, encoder: str = "") -> None:
    """Read back what was written to ``tmp``: every part's size and channels, and for the
    formats of :data:`READ_BACK_FORMATS` that OpenImageIO wrote every pixel, equal to what
    was meant. OpenImageIO's PNG writer reports success on a full disk; this is where such
    a file is caught."""
    full = fmt in READ_BACK_FORMATS and encoder not in PYTHON_WRITTEN
    oiio = load_oiio()
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    inp = open_written(oiio, tmp, path, config)
    try:
        for i, (data, spec) in enumerate(parts):
            if not inp.seek_subimage(i, 0):
                raise OutputError(f"cannot write {path}: part {i} is missing from the file",
                                  hint="is the disk full?")
            got = inp.spec()
            if (got.width, got.height, got.nchannels) != (spec.width, spec.height,
                                                          spec.nchannels):
                raise OutputError(f"cannot write {path}: the file reads back as "
                                  f"{got.width}x{got.height}x{got.nchannels}")
            if not full:
                continue
            back = inp.read_image(i, 0, 0, spec.nchannels, str(data.dtype) if lossless
                                  else "float")
            if back is None or inp.has_error:
                msg = error_text(inp) or error_text(oiio)
                raise OutputError(f"cannot write {path}: the written file is damaged "
                                  f"({' '.join(msg.split()) or 'truncated'})",
                                  hint="is the disk full? The older file (if any) is intact")
            if lossless and not np.array_equal(np.asarray(back).reshape(data.shape), data):
                raise OutputError(f"cannot write {path}: the pixels read back differ from "
                                  "those written", hint="this is a bug; please report it")
    finally:
        inp.close()


def write_encoded(path: Path, fmt: str, parts: list[tuple[np.ndarray, object]],
                  lossless: bool = True, encoder: str = "",
                  png_deflate: tuple[str, int] = ("zlib", 6),
                  colorspace: str = "data") -> None:
    """Encode ``parts`` (data, spec) into one file through :class:`AtomicFile`, checking the
    encoder's status at every step and reading the result back before it replaces ``path``.
    ``encoder`` ``fpng`` / ``png`` take a PNG through fpng / bakery's encoder (with
    ``png_deflate``: the deflate and its level), tagged ``colorspace``; anything else
    goes through OpenImageIO."""
    lossless = lossless and fmt not in LOSSY_FORMATS

    def verify(tmp: str) -> None:
        _verify_written(tmp, path, fmt, parts, lossless, encoder)

    with quiet_native(), AtomicFile(path, verify) as tmp:
        if fmt == "jpeg":
            _encode_jpeg(tmp, path, parts)
        elif encoder == "fpng":
            _encode_fpng(tmp, path, parts, colorspace)
        elif encoder == "png":
            _encode_png(tmp, path, parts, *png_deflate, colorspace)
        else:
            _encode(tmp, path, fmt, parts)


def _encode_jpeg(tmp: str, path: Path, parts: list[tuple[np.ndarray, object]]) -> None:
    """JPEG through Pillow, encoded in memory and written by Python, whose write errors are
    errors: libjpeg inside OpenImageIO calls exit() when its output fails (a full disk)."""
    import io

    from PIL import Image

    (data, _), = parts
    if data.shape[2] not in (1, 3):
        raise OutputError(f"{path}: JPEG holds 1 or 3 channels, not {data.shape[2]}",
                          hint="write .png to keep an alpha channel")
    image = Image.fromarray(data[..., 0] if data.shape[2] == 1 else data)
    buf = io.BytesIO()
    image.save(buf, format="JPEG", quality=JPEG_QUALITY, subsampling="4:2:0", optimize=False)
    try:
        with open(tmp, "wb") as f:
            f.write(buf.getvalue())
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror}",
                          hint="is the disk full? The older file (if any) is intact") from exc


def png_encoder(data: np.ndarray, compression: str | None) -> tuple[str, str, int]:
    """How a PNG of ``data`` (stored samples) is encoded at ``compression``: ``(encoder,
    deflate, level)``. The encoder is ``fpng`` for 8-bit RGB and RGBA at ``fast`` /
    ``default`` (the default), else ``png``: bakery's own (:mod:`bakery.io.png`, deflate on
    every core), with ISA-L's deflate (``isal``) by intent or zlib (``small``, or an
    explicit zlib level). A missing optional encoder falls back to zlib at the level."""
    profile = COMPRESSION_PROFILES.get(compression or "default")
    if profile is None:                      # an explicit zlib level
        return "png", "zlib", int(compression)
    rgb_encoder, deflate, level = profile[0]
    if (rgb_encoder == "fpng" and data.dtype == np.uint8 and data.ndim == 3
            and data.shape[2] in (3, 4)):
        try:
            import fpng  # noqa: F401 -- a dependency; a missing one falls back to zlib
        except ImportError:
            return "png", "zlib", 6
        return "fpng", "", 0
    if deflate == "isal":
        try:
            import isal  # noqa: F401 -- a dependency; a missing one falls back to zlib
        except ImportError:
            return "png", "zlib", 6 if level == 3 else level
    return "png", deflate, level


def _write_bytes(tmp: str, path: Path, encoded: bytes | list[bytes]) -> None:
    try:
        with open(tmp, "wb") as f:
            f.writelines([encoded] if isinstance(encoded, bytes) else encoded)
    except OSError as exc:
        raise OutputError(f"cannot write {path}: {exc.strerror}",
                          hint="is the disk full? The older file (if any) is intact") from exc


def _encode_png(tmp: str, path: Path, parts: list[tuple[np.ndarray, object]],
                deflate: str, level: int, colorspace: str) -> None:
    """PNG through bakery's parallel encoder, in memory, written by Python."""
    from bakery.io.png import encode_png_chunks
    from bakery.ops.parallel import default_threads

    (data, _), = parts
    _write_bytes(tmp, path, encode_png_chunks(data, level=level, colorspace=colorspace,
                                              threads=default_threads(), deflate=deflate))


def _encode_fpng(tmp: str, path: Path, parts: list[tuple[np.ndarray, object]],
                 colorspace: str) -> None:
    """8-bit RGB(A) PNG through fpng, encoded in memory and written by Python, with the
    colour chunks OpenImageIO would write put after the header."""
    import fpng

    from bakery.io.png import colour_chunks

    (data, _), = parts
    encoded = fpng.from_ndarray(np.ascontiguousarray(data))
    header = 8 + 25                      # signature, IHDR (13 bytes + length, type, CRC)
    _write_bytes(tmp, path, encoded[:header] + colour_chunks(colorspace) + encoded[header:])


def _encode(tmp: str, path: Path, fmt: str, parts: list[tuple[np.ndarray, object]]) -> bool:
    """Encode ``parts`` into the file ``tmp``, checking the encoder's status at every step."""
    oiio = load_oiio()
    out = oiio.ImageOutput.create(fmt)
    if out is None:
        raise OutputError(f"no writer for {path}: {error_text(oiio)}")
    specs = [spec for _, spec in parts]
    ok = out.open(tmp, specs) if len(specs) > 1 else out.open(tmp, specs[0])
    if not ok:
        raise OutputError(f"cannot open {path} for writing: {last_error(out)}")
    try:
        for i, (data, spec) in enumerate(parts):
            if i and not out.open(tmp, spec, "AppendSubimage"):
                raise OutputError(f"{path}: cannot append part {i}: {last_error(out)}",
                                  hint="this format may not hold several images; use .exr")
            if not out.write_image(data):
                raise OutputError(f"cannot write {path}: {last_error(out)}",
                                  hint="is the disk full? The older file (if any) is intact")
    finally:
        if not out.close():
            raise OutputError(f"cannot finish writing {path}: {last_error(out)}",
                              hint="is the disk full? The older file (if any) is intact")
        error_text(oiio)   # drop what the libraries left in the global error state
    return True
