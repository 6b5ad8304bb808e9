"""``bakery info``: what an image file holds."""

from __future__ import annotations

import os
import struct

from bakery.io import images
from bakery.ops.stats import channel_stats

#: PNG chunks that declare how the samples are encoded (PNG 3rd edition, section 11.3)
PNG_COLOUR_CHUNKS = (b"sRGB", b"gAMA", b"iCCP", b"cICP")


def png_colour_chunks(path: str | os.PathLike) -> list[str] | None:
    """The colour-declaring chunks (:data:`PNG_COLOUR_CHUNKS`) before a PNG's first IDAT, in
    file order; None when ``path`` is not a readable PNG."""
    found = []
    try:
        with open(path, "rb") as f:
            if f.read(8) != b"\x89PNG\r\n\x1a\n":
                return None
            while True:
                head = f.read(8)
                if len(head) < 8:
                    return found
                length, kind = struct.unpack(">I4s", head)
                if kind in (b"IDAT", b"IEND"):
                    return found
                if kind in PNG_COLOUR_CHUNKS:
                    found.append(kind.decode("ascii"))
                f.seek(length + 4, os.SEEK_CUR)             # the data and its CRC
    except OSError:
        return None


def describe_image(path: str | os.PathLike) -> dict:
    """Header and per-channel statistics of an image file. ``colorspace`` is what the file
    declares: a PNG without an sRGB, gAMA, iCCP or cICP chunk declares nothing
    (``colorspace_declared`` False) and is shown as ``Raw``, as bakery writes its data
    maps, not as OpenImageIO's guess for it."""
    pixels, info = images.read_image(path)
    stats = channel_stats(pixels, info.channel_names)
    colorspace, declared = info.colorspace, True
    if info.file_format == "png":
        chunks = png_colour_chunks(path)
        if chunks is not None and not chunks:
            colorspace, declared = "Raw", False
    return {
        "path": info.path,
        "format": info.file_format,
        "width": info.width,
        "height": info.height,
        "channels": info.channels,
        "channel_names": list(info.channel_names),
        "depth": info.depth,
        "colorspace": colorspace,
        "colorspace_declared": declared,
        "subimages": info.subimages,
        **stats,
    }
