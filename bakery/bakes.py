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
from bakery.validate import check_choice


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


# ----------------------------------------------------------------------------- environments

def _is_srgb_encoded(info: images.ImageInfo, colorspace: str) -> bool:
    """Whether stored values are sRGB-encoded: ``auto`` trusts integer files tagged sRGB."""
    if colorspace == "srgb":
        return True
    if colorspace == "linear":
        return False
    if colorspace != "auto":
        raise UsageError(f"unknown colorspace '{colorspace}'", hint="use auto, srgb or linear")
    return info.is_integer and "srgb" in info.colorspace.lower()


def _read_environment(path, colorspace: str, report: Report):
    """A lat-long source as linear float32, NaN/Inf filled (counted)."""
    from bakery.ops.color import srgb_to_linear
    from bakery.ops.fill import fill_nonfinite

    with report.timed("read"):
        pixels, info = images.read_image(path)
    srgb = _is_srgb_encoded(info, colorspace)
    if srgb:
        pixels = srgb_to_linear(pixels)
    pixels, fixed = fill_nonfinite(pixels)
    report.counts["nonfinite_texels_filled"] = fixed
    if fixed:
        report.warnings.append(f"{fixed} NaN/Inf texels of {path} filled from their nearest "
                               "finite texel")
    report.settings.update({"source": f"{info.width}x{info.height}", "source_depth": info.depth,
                            "source_encoding": "srgb" if srgb else "linear"})
    return pixels, info


def _encode_for(path: Path, depth: str | None, pixels_levels):
    """sRGB-encode levels for integer outputs; return (levels, colour tag, depth)."""
    from bakery.ops.color import linear_to_srgb

    depth = images.resolve_depth(path, depth)
    if depth in ("uint8", "uint16"):
        return [linear_to_srgb(lv) for lv in pixels_levels], "srgb", depth
    return list(pixels_levels), "linear", depth


def bake_cubemap(src_path, out_path, *, size: int, convention: str = "unity",
                 rotate: float = 0.0, filter: str = "auto", samples: int | None = None,
                 layout: str = "faces", mips: bool = False, depth: str | None = None,
                 compression: str | None = None, face_names=None,
                 colorspace: str = "auto") -> Report:
    """``bakery cubemap``: a lat-long panorama to a cube map file (or files).

    Filtering happens in linear light: sRGB sources (8/16-bit files tagged
    sRGB, or ``colorspace="srgb"``) are decoded first, and integer outputs are
    encoded back to sRGB. Float outputs are linear.
    """
    from bakery.io import cubes
    from bakery.ops import cubemap as cm

    out_path = Path(out_path)
    names = cubes.parse_face_names(face_names)
    check_choice("layout", layout, cm.LAYOUTS)
    check_choice("filter", filter, cm.FILTERS)
    check_choice("convention", convention, cm.CONVENTIONS)
    for p in cubes.output_paths(out_path, layout, 1, names):
        images.resolve_depth(p, depth)
    report = Report("cubemap", inputs=[str(src_path)])
    pixels, _ = _read_environment(src_path, colorspace, report)
    with report.timed("cube"):
        faces, ran = cm.equirect_to_cube(pixels, size, convention=convention, rotate=rotate,
                                         filter=filter, samples=samples)
    with report.timed("error estimate"):
        report.figures.update(cm.energy_error(pixels, faces))
    del pixels
    levels = [faces]
    if mips:
        with report.timed("mips"):
            levels += cm.cube_mips(faces)
    with report.timed("write"):
        encoded, tag, depth = _encode_for(out_path, depth, levels)
        for r in cubes.write_cube(out_path, encoded, layout, depth=depth, compression=compression,
                                  colorspace=tag, face_names=names):
            report.add_write(r)
    report.settings.update({"size": size, "convention": convention, "rotate": rotate,
                            "filter": ran["filter"], "samples": ran["samples"],
                            "layout": layout, "mips": len(levels), "depth": depth,
                            "output_encoding": tag})
    if ran["filter"] == "area":
        report.settings["area_reduce"] = ran["area_reduce"]
    return report


def _read_cube_linear(cube_path, layout: str, face_names, colorspace: str, report: Report):
    from bakery.io import cubes
    from bakery.ops.color import srgb_to_linear
    from bakery.ops.fill import fill_nonfinite

    names = cubes.parse_face_names(face_names)
    with report.timed("read"):
        faces, info, files = cubes.read_cube(cube_path, layout, names)
    report.inputs = files
    srgb = _is_srgb_encoded(info, colorspace)
    if srgb:
        faces = srgb_to_linear(faces)
    fixed = 0
    for f in range(6):
        faces[f], k = fill_nonfinite(faces[f])
        fixed += k
    report.counts["nonfinite_texels_filled"] = fixed
    report.settings.update({"face_size": faces.shape[1], "source_encoding":
                            "srgb" if srgb else "linear"})
    return faces


def bake_equirect(cube_path, out_path, *, layout: str = "auto", width: int | None = None,
                  convention: str = "unity", rotate: float = 0.0, samples: int = 2,
                  depth: str | None = None, compression: str | None = None, face_names=None,
                  colorspace: str = "auto") -> Report:
    """``bakery equirect``: a cube map (any layout) back to a lat-long image.

    ``width`` defaults to 4 x the face size; each texel averages ``samples x
    samples`` seamless bilinear taps weighted by solid angle.
    """
    from bakery.ops import envmap

    out_path = Path(out_path)
    images.resolve_depth(out_path, depth)
    report = Report("equirect")
    faces = _read_cube_linear(cube_path, layout, face_names, colorspace, report)
    width = width or 4 * faces.shape[1]
    with report.timed("equirect"):
        img = envmap.cube_to_equirect(faces, width, convention=convention, rotate=rotate,
                                      samples=samples)
    with report.timed("write"):
        (encoded,), tag, depth = _encode_for(out_path, depth, [img])
        report.add_write(images.write_image(out_path, encoded, depth=depth,
                                            compression=compression, colorspace=tag))
    report.settings.update({"width": width, "convention": convention, "rotate": rotate,
                            "samples": samples, "depth": depth, "output_encoding": tag})
    return report


def bake_preview(cube_path, out_path, *, layout: str = "auto", size: int = 512,
                 normal_map_path=None, convention_green: str = "opengl", exposure: float = 0.0,
                 tiles: int = 4, face_names=None, colorspace: str = "auto") -> Report:
    """``bakery preview``: a mirror sphere under a cube map, tone-mapped to an sRGB image.

    Radiance is scaled by ``2 ** exposure``, clipped to [0, 1] and sRGB-encoded
    (for 8/16-bit outputs; float outputs keep linear radiance). With a
    tangent-space normal map (PNG decoded as 2c - 1, EXR signed) the sphere
    is bumped by it.
    """
    import math

    from bakery.ops import envmap
    from bakery.ops import normals as nm

    out_path = Path(out_path)
    depth = images.resolve_depth(out_path, None)
    check_choice("convention", convention_green, nm.GREENS)
    if not math.isfinite(exposure) or abs(exposure) > 64:
        raise UsageError(f"exposure {exposure} EV is out of range", hint="use -64 to 64")
    if not 1 <= tiles <= 64:
        raise UsageError(f"tiles {tiles} is out of range", hint="use 1 to 64")
    report = Report("preview")
    faces = _read_cube_linear(cube_path, layout, face_names, colorspace, report)
    normal_map = None
    if normal_map_path is not None:
        with report.timed("read"):
            px, ninfo = images.read_image(normal_map_path)
        if px.shape[2] < 2:
            raise InputError(f"{normal_map_path} has {px.shape[2]} channel(s); a normal map "
                             "needs at least X and Y")
        normal_map = nm.decode_unsigned(px) if ninfo.is_integer else px
        if normal_map.shape[2] == 2 or (ninfo.is_integer and np.all(px[..., 2] == 0)):
            normal_map = nm.reconstruct_z(normal_map[..., :2])
        normal_map = normal_map[..., :3]
        report.inputs.append(str(normal_map_path))
    with report.timed("render"):
        img = envmap.render_preview(faces, size, normal_map=normal_map, green=convention_green,
                                    tiles=tiles)
        img *= np.float32(2.0 ** exposure)
    with report.timed("write"):
        (encoded,), tag, depth = _encode_for(out_path, depth, [img])
        report.add_write(images.write_image(out_path, encoded, depth=depth, colorspace=tag))
    report.settings.update({"size": size, "exposure": exposure, "tiles": tiles,
                            "normal_map": str(normal_map_path) if normal_map_path else None})
    return report
