"""One function per command, from files to files.

The CLI (and later the recipe runner) calls exactly one of these; each reads
its inputs through :mod:`bakery.io`, calls pure ops from :mod:`bakery.ops`,
writes through :mod:`bakery.io` and returns a :class:`bakery.report.Report`
(or a plain dict for inspection commands).
"""

from __future__ import annotations

import os

from bakery.io import images
from bakery.ops.stats import channel_stats


def describe_image(path: str | os.PathLike) -> dict:
    """Header and per-channel statistics of an image file (``bakery info``)."""
    pixels, info = images.read_image(path)
    stats = channel_stats(pixels, info.channel_names)
    return {
        "path": info.path,
        "format": info.file_format,
        "width": info.width,
        "height": info.height,
        "channels": info.channels,
        "channel_names": list(info.channel_names),
        "depth": info.depth,
        "colorspace": info.colorspace,
        "subimages": info.subimages,
        **stats,
    }
