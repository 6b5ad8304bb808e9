"""``bakery info``: what an image file holds."""

from __future__ import annotations

import os

from bakery.io import images
from bakery.ops.stats import channel_stats


def describe_image(path: str | os.PathLike) -> dict:
    """Header and per-channel statistics of an image file."""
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
