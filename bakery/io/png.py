"""bakery's own PNG encoder: rows filtered with numpy, deflated in parallel.

The image is cut into segments of whole rows (a fixed number of bytes, whatever the
number of threads, so the bytes never depend on the machine). Each segment is deflated
on its own thread (zlib, or ISA-L's deflate through ``isal``; both release the
interpreter lock) with the 32 KiB before it as its dictionary, and ended with a sync
flush, the way pigz does: the concatenation is one valid zlib stream (on a 4096^2
16-bit normal map at zlib 6: 40.3 MB, where libpng's single stream gives 40.4 MB),
each segment in an IDAT chunk of its own. The Adler-32 checksums of the segments are
combined as zlib's ``adler32_combine`` does.

Each row takes one filter, chosen as libpng's heuristic does (least sum of absolute
signed bytes among None, Sub, Up, Average and Paeth). Samples are stored as given:
8-bit or 16-bit (big-endian), 1 to 4 channels (grey, grey + alpha, RGB, RGBA), colour
chunks as OpenImageIO writes them (``srgb``: sRGB, gAMA and cHRM; ``linear``: gAMA 1.0;
``data``: none), so a reader sees the same tags.
"""

from __future__ import annotations

import struct
import zlib
from concurrent.futures import ThreadPoolExecutor

import numpy as np

#: input bytes per deflate segment (fixed, so the output does not depend on the threads)
SEGMENT_BYTES = 1 << 20
#: bytes each segment takes from the end of the previous one as its dictionary
WINDOW = 1 << 15
#: colour type by channel count
_COLOUR_TYPE = {1: 0, 2: 4, 3: 2, 4: 6}
_ADLER_BASE = 65521

_SRGB_CHUNKS = ((b"sRGB", b"\x03"), (b"gAMA", struct.pack(">I", 45455)),
                (b"cHRM", struct.pack(">8I", 31270, 32900, 64000, 33000, 30000, 60000,
                                      15000, 6000)))
_COLOUR_CHUNKS = {"srgb": _SRGB_CHUNKS, "linear": ((b"gAMA", struct.pack(">I", 100000)),),
                  "data": ()}


def _chunk(kind: bytes, body: bytes) -> bytes:
    return (struct.pack(">I", len(body)) + kind + body
            + struct.pack(">I", zlib.crc32(body, zlib.crc32(kind))))


def colour_chunks(colorspace: str) -> bytes:
    """The ancillary chunks that tag a PNG's colour space (see the module docstring)."""
    return b"".join(_chunk(k, b) for k, b in _COLOUR_CHUNKS[colorspace])


def adler32_combine(first: int, second: int, second_length: int) -> int:
    """The Adler-32 of two byte strings joined, from theirs (zlib's ``adler32_combine``)."""
    rem = second_length % _ADLER_BASE
    sum1 = first & 0xFFFF
    sum2 = (rem * sum1) % _ADLER_BASE
    sum1 += (second & 0xFFFF) + _ADLER_BASE - 1
    sum2 += (first >> 16) + (second >> 16) + _ADLER_BASE - rem
    sum1 %= _ADLER_BASE
    sum2 %= _ADLER_BASE
    return sum1 | (sum2 << 16)


def _cost(filtered: np.ndarray) -> np.ndarray:
    """libpng's filter cost per row: the sum of the bytes' absolute values as signed bytes."""
    return np.minimum(filtered, np.negative(filtered)).sum(axis=1, dtype=np.uint32)


def _filtered(kind: int, raw: np.ndarray, up: np.ndarray, bpp: int) -> np.ndarray:
    """Rows ``raw`` under PNG filter ``kind`` (0 None, 1 Sub, 2 Up, 3 Average, 4 Paeth),
    ``up`` the rows above them; modulo 256 in uint8, Paeth's predictor in int16."""
    if kind == 0:
        return raw
    if kind == 2:
        return raw - up
    left = np.zeros_like(raw)
    left[:, bpp:] = raw[:, :-bpp]
    if kind == 1:
        return raw - left
    if kind == 3:
        return raw - ((left.astype(np.uint16) + up) >> 1).astype(np.uint8)
    a, b = left.astype(np.int16), up.astype(np.int16)
    c = np.zeros_like(b)
    c[:, bpp:] = b[:, :-bpp]
    pa, pb, pc = np.abs(b - c), np.abs(a - c), np.abs(a + b - c - c)
    predictor = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
    return raw - predictor.astype(np.uint8)


def filter_rows(raw: np.ndarray, above: np.ndarray, bpp: int, kind: int | None = None
                ) -> np.ndarray:
    """Rows ``raw`` ``(R, S)`` uint8 filtered (``above``: the row before the first, zeros
    for the image's first), each with its filter-type byte first: ``(R, S + 1)``.

    ``kind`` None: each row takes the filter of least cost (libpng's heuristic); else
    every row takes filter ``kind``."""
    up = np.concatenate([above[None], raw[:-1]])
    out = np.empty((raw.shape[0], raw.shape[1] + 1), np.uint8)
    if kind is not None:
        out[:, 0] = kind
        out[:, 1:] = _filtered(kind, raw, up, bpp)
        return out
    out[:, 0] = 0
    out[:, 1:] = raw
    best = _cost(raw)
    for candidate in range(1, 5):
        filtered = _filtered(candidate, raw, up, bpp)
        cost = _cost(filtered)
        take = cost < best
        if take.any():
            best = np.where(take, cost, best)
            out[take, 0] = candidate
            out[take, 1:] = filtered[take]
    return out


def _compressor(deflate: str, level: int, zdict: bytes | None):
    """A raw-deflate compressor of ``deflate`` (``zlib``, or ``isal``: ISA-L's igzip,
    levels 0-3, whose output is the same on every x86-64 with SSE4.2) at ``level``."""
    if deflate == "isal":
        from isal import isal_zlib as codec
    elif deflate == "zlib":
        codec = zlib
    else:
        raise ValueError(f"unknown deflate '{deflate}': zlib or isal")
    if zdict is None:
        return codec.compressobj(level, codec.DEFLATED, -15, 9, codec.Z_DEFAULT_STRATEGY)
    return codec.compressobj(level, codec.DEFLATED, -15, 9, codec.Z_DEFAULT_STRATEGY, zdict=zdict)


def encode_png(data: np.ndarray, **options) -> bytes:
    """PNG bytes of ``data``: :func:`encode_png_chunks` joined."""
    return b"".join(encode_png_chunks(data, **options))


def encode_png_chunks(data: np.ndarray, *, level: int = 6, colorspace: str = "data",
                      threads: int = 2, deflate: str = "zlib") -> list[bytes]:
    """A PNG of ``data`` ``(H, W, C)`` uint8 or uint16 (C 1 to 4) at ``deflate``'s
    ``level`` (zlib 0 to 9, isal 0 to 3), tagged ``colorspace`` (``data``, ``srgb``,
    ``linear``), deflated on ``threads`` threads, as the byte strings that make the file
    in order (one IDAT chunk per segment, given as its header, data and CRC: no copy of the
    deflated segments or of the whole file is made); the same
    bytes for any number of threads. Each row is filtered by libpng's heuristic (see
    :func:`filter_rows`); 16-bit rows are made big-endian a segment at a time."""
    if deflate == "isal" and not 0 <= level <= 3:
        raise ValueError(f"ISA-L's deflate has levels 0 to 3, not {level}")
    if data.ndim == 2:
        data = data[:, :, None]
    h, w, c = data.shape
    if data.dtype not in (np.uint8, np.uint16) or c not in _COLOUR_TYPE:
        raise ValueError(f"PNG holds 1-4 channels of uint8 or uint16, not {data.dtype} x {c}")
    bits = 8 * data.dtype.itemsize
    stride = w * c * data.dtype.itemsize
    bpp = c * data.dtype.itemsize
    per_segment = max(1, SEGMENT_BYTES // stride)
    starts = list(range(0, h, per_segment))

    def raw(y0: int, y1: int) -> np.ndarray:
        """Rows y0..y1 as PNG stores their samples (uint8 ``(R, stride)``)."""
        if y0 < 0:
            return np.zeros((1, stride), np.uint8)
        block = np.ascontiguousarray(data[y0:y1].astype(">u2") if bits == 16 else data[y0:y1])
        return block.view(np.uint8).reshape(y1 - y0, stride)

    def bounds(index: int) -> tuple[int, int]:
        return starts[index], min(h, starts[index] + per_segment)

    def filtered_rows(y0: int, y1: int) -> bytes:
        return filter_rows(raw(y0, y1), raw(y0 - 1, y0)[0], bpp).tobytes()

    def segment(index: int) -> tuple[bytes, int, int]:
        y0, y1 = bounds(index)
        filtered = filtered_rows(y0, y1)
        # the dictionary: the last 32 KiB of the filtered rows before this segment
        tail, back = b"", index
        while len(tail) < WINDOW and back > 0:
            back -= 1
            b0, b1 = bounds(back)
            b0 = max(b0, b1 - (WINDOW - len(tail)) // (stride + 1) - 1)
            tail = filtered_rows(b0, b1) + tail
        comp = _compressor(deflate, level, tail[-WINDOW:] if index else None)
        last = index == len(starts) - 1
        body = comp.compress(filtered) + comp.flush(zlib.Z_FINISH if last else
                                                    zlib.Z_SYNC_FLUSH)
        return body, zlib.adler32(filtered), len(filtered)

    if threads > 1 and len(starts) > 1:
        with ThreadPoolExecutor(threads) as pool:
            parts = list(pool.map(segment, range(len(starts))))
    else:
        parts = [segment(i) for i in range(len(starts))]
    adler = parts[0][1]
    for _, a, n in parts[1:]:
        adler = adler32_combine(adler, a, n)
    header = 0x7801 if level < 2 else 0x785E if level < 6 else 0x789C if level == 6 else 0x78DA
    ihdr = struct.pack(">IIBBBBB", w, h, bits, _COLOUR_TYPE[c], 0, 0, 0)
    pieces = [b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + colour_chunks(colorspace)]
    for index, (body, _, _) in enumerate(parts):
        # each IDAT as its length and type, its data (the zlib header before the first
        # segment, the Adler-32 after the last) and its CRC: the segments are not copied
        data = [body]
        if index == 0:
            data.insert(0, struct.pack(">H", header))
        if index == len(parts) - 1:
            data.append(struct.pack(">I", adler))
        crc = zlib.crc32(b"IDAT")
        for piece in data:
            crc = zlib.crc32(piece, crc)
        pieces += [struct.pack(">I", sum(len(d) for d in data)) + b"IDAT", *data,
                   struct.pack(">I", crc)]
    return pieces + [_chunk(b"IEND", b"")]


class PNGFileError(ValueError):
    """A PNG file whose chunk structure is broken (what is wrong, in words)."""


_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def check_png_file(path, block: int = 1 << 22) -> None:
    """Check a PNG file's structure without decoding its pixels: the signature, IHDR first,
    every chunk complete with a matching CRC-32, at least one IDAT, and the file ending
    with IEND (so a truncated or damaged file is caught). Raises :class:`PNGFileError`
    (and ``OSError`` when the file cannot be read)."""
    with open(path, "rb") as f:
        if f.read(8) != _SIGNATURE:
            raise PNGFileError("no PNG signature")
        first, idat = True, False
        while True:
            head = f.read(8)
            if len(head) < 8:
                raise PNGFileError("the file ends before its IEND chunk" if head or not first
                                   else "no chunks")
            length, kind = struct.unpack(">I4s", head)
            if first and kind != b"IHDR":
                raise PNGFileError("the first chunk is not IHDR")
            first = False
            crc = zlib.crc32(kind)
            left = length
            while left:
                piece = f.read(min(block, left))
                if not piece:
                    raise PNGFileError(f"the file ends inside its {kind.decode('latin-1')} chunk")
                crc = zlib.crc32(piece, crc)
                left -= len(piece)
            stored = f.read(4)
            if len(stored) < 4:
                raise PNGFileError(f"the file ends inside its {kind.decode('latin-1')} chunk")
            if struct.unpack(">I", stored)[0] != crc:
                raise PNGFileError(f"its {kind.decode('latin-1')} chunk fails its CRC")
            idat = idat or kind == b"IDAT"
            if kind == b"IEND":
                if not idat:
                    raise PNGFileError("no IDAT chunk")
                if f.read(1):
                    raise PNGFileError("bytes after the IEND chunk")
                return
