"""bakery's own PNG encoder: rows filtered with numpy, deflated in parallel.

The image is cut into segments of whole rows (a fixed number of bytes, whatever the
number of threads, so the bytes never depend on the machine). Each segment is deflated
on its own thread (``zlib`` releases the interpreter lock) with the 32 KiB before it as
its dictionary, and ended with a sync flush, the way pigz does: the concatenation is
one valid zlib stream, within a fraction of a percent of the single-stream size. The
Adler-32 checksums of the segments are combined as zlib's ``adler32_combine`` does.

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


def filter_rows(raw: np.ndarray, above: np.ndarray, bpp: int) -> np.ndarray:
    """Rows ``raw`` ``(R, S)`` uint8 filtered (``above``: the row before the first, zeros
    for the image's first), each with its filter-type byte first: ``(R, S + 1)``. The
    arithmetic is modulo 256 in uint8, as PNG's; Paeth's predictor in int16."""
    up = np.concatenate([above[None], raw[:-1]])
    left = np.zeros_like(raw)
    left[:, bpp:] = raw[:, :-bpp]
    upleft = np.zeros_like(raw)
    upleft[:, bpp:] = up[:, :-bpp]
    out = np.empty((raw.shape[0], raw.shape[1] + 1), np.uint8)
    out[:, 0] = 0
    out[:, 1:] = raw
    best = _cost(raw)

    def offer(kind: int, filtered: np.ndarray) -> None:
        nonlocal best
        cost = _cost(filtered)
        take = cost < best
        if take.any():
            best = np.where(take, cost, best)
            out[take, 0] = kind
            out[take, 1:] = filtered[take]

    offer(1, raw - left)
    offer(2, raw - up)
    offer(3, raw - ((left.astype(np.uint16) + up) >> 1).astype(np.uint8))
    a, b, c = left.astype(np.int16), up.astype(np.int16), upleft.astype(np.int16)
    pa, pb, pc = np.abs(b - c), np.abs(a - c), np.abs(a + b - c - c)
    predictor = np.where((pa <= pb) & (pa <= pc), a, np.where(pb <= pc, b, c))
    offer(4, raw - predictor.astype(np.uint8))
    return out


def encode_png(data: np.ndarray, *, level: int = 6, colorspace: str = "data",
               threads: int = 2) -> bytes:
    """PNG bytes of ``data`` ``(H, W, C)`` uint8 or uint16 (C 1 to 4) at zlib ``level``
    (0 to 9), tagged ``colorspace`` (``data``, ``srgb``, ``linear``), deflated on
    ``threads`` threads; the same bytes for any number of threads."""
    if data.ndim == 2:
        data = data[:, :, None]
    h, w, c = data.shape
    if data.dtype not in (np.uint8, np.uint16) or c not in _COLOUR_TYPE:
        raise ValueError(f"PNG holds 1-4 channels of uint8 or uint16, not {data.dtype} x {c}")
    bits = 8 * data.dtype.itemsize
    rows = np.ascontiguousarray(data.astype(">u2", copy=False) if bits == 16 else data)
    raw = rows.view(np.uint8).reshape(h, w * c * data.dtype.itemsize)
    bpp = c * data.dtype.itemsize
    per_segment = max(1, SEGMENT_BYTES // raw.shape[1])
    starts = list(range(0, h, per_segment))

    def segment(index: int) -> tuple[bytes, int, int]:
        y0 = starts[index]
        y1 = min(h, y0 + per_segment)
        above = raw[y0 - 1] if y0 else np.zeros(raw.shape[1], np.uint8)
        filtered = filter_rows(raw[y0:y1], above, bpp).tobytes()
        if index:   # the end of the previous segment's filtered rows: its dictionary
            back = max(0, y0 - 1 - WINDOW // (raw.shape[1] + 1))
            prev = filter_rows(raw[back:y0], raw[back - 1] if back else
                               np.zeros(raw.shape[1], np.uint8), bpp).tobytes()[-WINDOW:]
            comp = zlib.compressobj(level, zlib.DEFLATED, -15, 9, zlib.Z_DEFAULT_STRATEGY,
                                    zdict=prev)
        else:
            comp = zlib.compressobj(level, zlib.DEFLATED, -15, 9, zlib.Z_DEFAULT_STRATEGY)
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
    stream = (struct.pack(">H", header) + b"".join(p[0] for p in parts)
              + struct.pack(">I", adler))
    ihdr = struct.pack(">IIBBBBB", w, h, bits, _COLOUR_TYPE[c], 0, 0, 0)
    idat = b"".join(_chunk(b"IDAT", stream[i:i + (1 << 24)])
                    for i in range(0, len(stream), 1 << 24))
    return (b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + colour_chunks(colorspace) + idat
            + _chunk(b"IEND", b""))
