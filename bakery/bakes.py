"""One function per command, from files to files.

The CLI (and later the recipe runner) calls exactly one of these; each reads
its inputs through :mod:`bakery.io`, calls pure ops from :mod:`bakery.ops`,
writes through :mod:`bakery.io` and returns a :class:`bakery.report.Report`
(or a plain dict for inspection commands).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from bakery.errors import InputError, UsageError
from bakery.io import images
from bakery.ops.stats import channel_stats
from bakery.report import Report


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


def _mip_path(out: Path, level: int) -> Path:
    return out.with_name(f"{out.stem}_mip{level}{out.suffix}")


def bake_normal(height_path: str | os.PathLike, out_path: str | os.PathLike, *,
                options=None, channel: str = "r", invert: bool = False,
                depth: str | None = None, xy: bool = False, mips: bool = False,
                compression: str | None = None, on_nonfinite: str = "fill") -> Report:
    """``bakery normal``: a height file to a tangent-space normal map file.

    Unsigned outputs (PNG, 8/16-bit TIFF) store ``(n + 1) / 2``; float
    outputs (EXR) store ``n`` signed. ``xy`` writes X and Y only (engines
    rebuild Z); PNG cannot hold two colour channels, so there blue is 0.
    ``mips`` also writes ``OUT_mip1.ext`` ... down to 1x1, each level
    renormalised. ``on_nonfinite`` is ``fill`` (nearest finite texel,
    counted) or ``error``.
    """
    from bakery.ops import normals as nm

    options = options or nm.NormalOptions()
    options.validate()
    if on_nonfinite not in ("fill", "error"):
        raise UsageError(f"unknown on_nonfinite '{on_nonfinite}'", hint="use fill or error")
    out_path = Path(out_path)
    depth = images.resolve_depth(out_path, depth)  # refuse a bad output before any work
    report = Report("normal", inputs=[str(height_path)])
    with report.timed("read"):
        pixels, info = images.read_image(height_path)
    with report.timed("normals"):
        height = nm.select_channel(pixels, channel)
        del pixels
        if invert:
            np.negative(height, out=height)
        bad = int(np.count_nonzero(~np.isfinite(height)))
        if bad and on_nonfinite == "error":
            raise InputError(f"{height_path}: {bad} height texels are NaN or Inf",
                             hint="fix the file, or pass --on-nonfinite fill to fill them "
                                  "from the nearest finite texel")
        normals, stats = nm.height_to_normals(height, options)
        del height
    unsigned = depth in ("uint8", "uint16")
    fmt = images.format_for_path(out_path)

    def stored(level: np.ndarray) -> tuple[np.ndarray, tuple[str, ...] | None]:
        data = nm.encode_unsigned(level) if unsigned else level
        if xy:
            if fmt == "png":
                data = data.copy()
                data[..., 2] = 0.0
                return data, None
            return np.ascontiguousarray(data[..., :2]), ("R", "G")
        return data, None

    with report.timed("write"):
        data, names = stored(normals)
        report.add_write(images.write_image(out_path, data, depth=depth, compression=compression,
                                            channel_names=names, alpha=False))
        if mips:
            for i, level in enumerate(nm.normal_mips(normals), start=1):
                data, names = stored(level)
                report.add_write(images.write_image(_mip_path(out_path, i), data, depth=depth,
                                                    compression=compression,
                                                    channel_names=names, alpha=False))
    with report.timed("error estimate"):
        enc = nm.encoding_error(normals, depth, xy=xy)
    report.settings.update({
        "size": f"{info.width}x{info.height}", "input_depth": info.depth, "channel": channel,
        "invert": invert, "scale": options.scale, "per_texel_strength": options.per_texel_strength,
        "kernel": options.kernel, "border": options.border, "convention": options.green,
        "presmooth": options.presmooth, "depth": depth, "xy": xy,
        "strength_u_per_texel": stats.strength_u, "strength_v_per_texel": stats.strength_v,
    })
    report.figures.update({"encoding_error_mean_deg": enc["mean_deg"],
                           "encoding_error_max_deg": enc["max_deg"]})
    report.counts["nonfinite_heights_filled"] = stats.nonfinite_fixed
    if stats.nonfinite_fixed:
        report.warnings.append(f"{stats.nonfinite_fixed} NaN/Inf height texels filled from "
                               "their nearest finite texel")
    if stats.safe_path:
        report.warnings.append("the bump strength is extreme: most sloped texels are "
                               "(near) horizontal")
    return report
