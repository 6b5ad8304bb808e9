"""``bakery mips``: any texture to a mip chain made for what it holds (docs/mips.md).

Declared in :mod:`bakery.registry.ops` (op ``mips``); :func:`bake_mips` takes the op's
parameters object and its input slots as keywords and returns a :class:`~bakery.report.Report`.

**Which kind** (``kind auto``, :func:`guess_kind`), in this order, the first that holds:

1. ``normal``: the file's name (before the extension) ends ``_n``, ``_normal`` or ``_nrm``;
   or it is a BC5 KTX2 / DDS (the two-channel normal-map format); or it has 3 or more
   channels, is not tagged sRGB, and every texel decodes (8/16-bit ``2 c - 1``, float as
   stored) to a vector of length within :data:`UNIT_TOLERANCE` of 1 with ``z >= 0`` (an
   integer map whose blue is 0 everywhere: ``x^2 + y^2 <= 1``, an X/Y map), as the maps
   ``bakery normal`` writes do;
2. ``data``: one channel;
3. ``color``: an 8-bit image (2 to 4 channels) tagged sRGB or not tagged at all (a PNG
   without sRGB, gAMA, iCCP or cICP chunk), or a 16-bit one tagged sRGB: sRGB colour,
   alpha (the last of 2 or 4 channels) linear;
4. ``data``: everything else (16-bit untagged, float files, files tagged linear).

``roughness`` and ``alpha-cutout`` are never guessed: ask for them (``--roughness-from``
implies ``roughness``). The report's settings say the kind and why (``kind_used``,
``kind_reason``).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from bakery.errors import BakeError, UsageError, named
from bakery.io import images
from bakery.report import Report
from bakery.values import is_texture_container, mip_path

#: File-name endings (before the extension, any case) that make a file a normal map.
NORMAL_NAME_SUFFIXES = ("_n", "_normal", "_nrm")
#: How far from 1 a decoded vector's length may be for the content rule to call the file a
#: normal map (8-bit quantisation moves it by at most sqrt(3) / 255, 0.7%).
UNIT_TOLERANCE = 0.02
#: The report's ``mips_coverage_max_diff`` is over the levels of at least this many texels.
COVERAGE_FIGURE_TEXELS = 64
#: Formats ``auto`` picks for a KTX2 / DDS output, by what the chain holds.
AUTO_FORMATS = {"normal": "bc5", "srgb": "bc7_srgb", "one-channel": "bc4", "float": "rgba16f",
                "other": "bc7"}


def _encoding(path, info: images.ImageInfo) -> str:
    """``srgb``, ``linear`` or ``untagged``: what the file declares about its encoding."""
    from bakery.bakes.describe import png_colour_chunks

    if info.file_format == "png" and png_colour_chunks(path) == []:
        return "untagged"
    space = info.colorspace.lower()
    if "srgb" in space:
        return "srgb"
    if not space:
        return "untagged"
    return "linear"


def _unit_vectors_everywhere(pixels: np.ndarray, is_integer: bool) -> bool:
    """Whether every texel decodes to a unit vector with z >= 0 (content rule 1)."""
    v = pixels[..., :3].astype(np.float32)
    if is_integer:
        v = v * np.float32(2.0) - np.float32(1.0)
    if not np.isfinite(v).all():
        return False
    if is_integer and not np.any(pixels[..., 2]):          # an X/Y map, blue 0
        return bool((v[..., 0] ** 2 + v[..., 1] ** 2 <= 1.0 + 2 * UNIT_TOLERANCE).all())
    length = np.sqrt((v * v).sum(axis=2))
    return bool((np.abs(length - 1.0) <= UNIT_TOLERANCE).all() and
                (v[..., 2] >= -UNIT_TOLERANCE).all())


def guess_kind(path, pixels: np.ndarray, info: images.ImageInfo) -> tuple[str, str]:
    """``(kind, reason)`` of the ``auto`` rule (module docstring) for a file's pixels."""
    stem = Path(path).stem.lower()
    channels = pixels.shape[2]
    encoding = _encoding(path, info)
    if channels >= 2 and stem.endswith(NORMAL_NAME_SUFFIXES):
        end = next(s for s in NORMAL_NAME_SUFFIXES if stem.endswith(s))
        return "normal", f"the file name ends {end}"
    if info.file_format.endswith(":bc5"):
        return "normal", "a BC5 texture (the two-channel normal-map format)"
    if channels >= 3 and encoding != "srgb" and _unit_vectors_everywhere(pixels,
                                                                         info.is_integer):
        return "normal", ("every texel decodes to a unit vector with z >= 0 (a normal map), "
                          "and the file is not tagged sRGB")
    if channels == 1:
        return "data", "one channel"
    if info.depth == "uint8" and encoding in ("srgb", "untagged"):
        return "color", f"an 8-bit image {'tagged sRGB' if encoding == 'srgb' else 'with no colour tag'}"
    if info.depth == "uint16" and encoding == "srgb":
        return "color", "a 16-bit image tagged sRGB"
    return "data", (f"a {info.depth} image " + ("tagged linear" if encoding == "linear"
                                               else "with no sRGB tag"))


def _is_srgb(params, info: images.ImageInfo, encoding: str) -> bool:
    """Whether a colour input's values are sRGB-encoded (``colorspace`` auto: files tagged
    sRGB, and untagged integer files)."""
    if params.colorspace != "auto":
        return params.colorspace == "srgb"
    return encoding == "srgb" or (encoding == "untagged" and info.is_integer)


def _texture_format(params, kind: str, srgb: bool, channels: int, is_float: bool) -> str:
    """The KTX2 / DDS format of the chain (``auto``: by :data:`AUTO_FORMATS` on the desktop,
    by the platform's table otherwise, :data:`bakery.presets.GPU_FORMATS`), or
    :class:`UsageError` when the asked one cannot hold it."""
    from bakery.values import NORMAL_TEXTURE_FORMATS

    fmt = params.format
    if fmt == "auto":
        key = ("normal" if kind == "normal" else "srgb" if srgb else
               "float" if is_float else "one-channel" if channels == 1 else "other")
        if params.platform == "desktop" or key == "float":   # no HDR GPU format off desktop
            return AUTO_FORMATS[key]
        from bakery.presets import gpu_format

        holds = {"normal": "normal", "srgb": "colour", "one-channel": "packed1"}.get(
            key, "packed2" if channels == 2 else "packed")
        return gpu_format(params.platform, holds)
    what = "sRGB colour" if srgb else f"{kind} data"
    if kind == "normal" and fmt not in NORMAL_TEXTURE_FORMATS:
        raise UsageError(f"{named('format')} {fmt} does not hold normal maps",
                         hint=f"use one of {', '.join(NORMAL_TEXTURE_FORMATS)}")
    if fmt == "bc5" and kind != "normal":
        raise UsageError(f"{named('format')} bc5 holds two-channel normal maps, not {what}",
                         hint="use bc4 (one channel), bc7 or rgba8")
    if fmt.endswith("_srgb") and not srgb:
        raise UsageError(f"{named('format')} {fmt} stores sRGB-encoded colour; this chain "
                         f"holds {what}", hint=f"use {fmt.removesuffix('_srgb')}, or "
                         f"{named('kind')} color with {named('colorspace')} srgb")
    if srgb and not fmt.endswith("_srgb"):
        raise UsageError(f"{named('format')} {fmt} would store sRGB-encoded colour as "
                         "linear values", hint="use rgba8_srgb or bc7_srgb (or "
                         f"{named('colorspace')} linear if the file is linear)")
    return fmt


def _check_lossless(output: Path, params, kind: str, reason: str) -> None:
    """Refuse a lossy file (JPEG, WebP, a lossy EXR compression) for a chain of normals,
    data, roughness or alpha cutout unless ``allow_lossy`` (:class:`UsageError`, before any
    level is made); colour chains may be lossy."""
    from bakery.values import data_format_problem

    problem = data_format_problem(output, params.compression, signed=False,
                                  allow_lossy=params.allow_lossy)
    if problem:
        raise UsageError(f"{named('output')}: this chain is {kind} ({reason}): {problem}",
                         hint=f"or give {named('kind')} color if the texture is a picture")


def bake_mips(params, *, output: Path, image, roughness_from) -> Report:
    """``bakery mips``: a texture file to its mip chain, made for the kind of data it holds
    (module docstring; :func:`bakery.ops.mips.mip_levels`), written as one KTX2 / DDS or
    tiled mipmapped EXR (``mips_in_file``), or as ``OUT``, ``OUT_mip1.ext`` ... Every level's
    error is measured on the file as written, decoded: PSNR (dB) and the largest
    difference for colour and data, the angle (degrees) for normal maps; alpha-cutout
    chains also give each level's alpha coverage as stored."""
    from bakery.ops import mips as mp

    container = is_texture_container(output)
    depth = images.resolve_depth(output, params.depth)   # a bad output refused before work
    report = Report.of("mips", params)
    with report.timed("read"):
        pixels, info = images.read_image(image)
    report.inputs.append(str(image))
    if not np.isfinite(pixels).all():
        bad = int(np.count_nonzero(~np.isfinite(pixels)))
        raise BakeError(f"{image}: {bad} values are NaN or Inf",
                        hint="a mip filter would spread them; fix the file (bakery info "
                             "shows its range)")
    h, w, c = pixels.shape
    encoding = _encoding(image, info)
    if roughness_from is not None and params.kind not in ("auto", "roughness"):
        raise UsageError(f"{named('roughness_from')} goes with {named('kind')} roughness, "
                         f"not {params.kind}")
    if params.kind != "auto":
        kind, reason = params.kind, "asked for"
    elif roughness_from is not None:
        kind, reason = "roughness", f"{named('roughness_from')} given"
    else:
        kind, reason = guess_kind(image, pixels, info)
    if params.alpha_cutoff is not None and kind != "alpha-cutout":
        raise UsageError(f"{named('alpha_cutoff')} goes with {named('kind')} alpha-cutout "
                         f"(this chain is {kind}: {reason})")
    if params.alpha_weighted and (kind not in ("color", "alpha-cutout") or c not in (2, 4)):
        raise UsageError(f"{named('alpha_weighted')} weights colour by alpha: it goes with a "
                         f"colour or alpha-cutout image with alpha (this chain is {kind}, "
                         f"{reason}, {c} channel(s))",
                         hint=f"leave {named('alpha_weighted')} out, or give {named('kind')} "
                              "color for an RGBA picture")
    if kind == "alpha-cutout" and c not in (2, 4):
        raise BakeError(f"{image} has {c} channel(s) and no alpha: an alpha-cutout chain "
                        "keeps the alpha test's coverage",
                        hint=f"give an image with alpha (grey + alpha, or RGBA), or "
                             f"{named('kind')} color")
    if kind != "color" and not container:
        _check_lossless(output, params, kind, reason)
    srgb = kind in ("color", "alpha-cutout") and _is_srgb(params, info, encoding)
    wrap = params.mip_wrap or "clamp"
    report.settings.update({"size": f"{w}x{h}", "input_depth": info.depth,
                            "kind_used": kind, "kind_reason": reason, "mip_wrap": wrap,
                            "encoding": "srgb" if srgb else "linear"})
    fmt = _texture_format(params, kind, srgb, c, not info.is_integer) if container else None
    value_range = (0.0, 1.0) if info.is_integer and kind != "normal" else None
    xy = False
    with report.timed("mips"):
        if kind == "normal":
            from bakery.ops.normals import decode_normal_map

            xy = c == 2 or (info.is_integer and not np.any(pixels[..., 2]))
            source, _ = decode_normal_map(pixels, is_integer=info.is_integer)
            del pixels
            chain = mp.mip_levels(source, kind="normal", filter=params.mip_filter, wrap=wrap,
                                  levels=params.levels or None)
        elif roughness_from is not None:
            chain = _roughness_chain(params, report, image, pixels, roughness_from)
        else:
            chain = mp.mip_levels(pixels, kind=kind, filter=params.mip_filter, wrap=wrap,
                                  srgb=srgb, levels=params.levels or None,
                                  alpha_cutoff=params.alpha_cutoff if kind == "alpha-cutout"
                                  else None, value_range=value_range,
                                  alpha_weighted=params.alpha_weighted)
            del pixels
    levels = chain.levels
    report.settings["mip_levels"] = len(levels)
    clamped = sum(chain.clamped)
    if clamped:
        report.counts["mip_values_clamped"] = clamped
    if container:
        errors = _write_texture(report, output, levels, kind, fmt, params, xy=xy)
    else:
        errors = _write_images(report, output, levels, kind, depth, params, srgb=srgb, xy=xy)
    for index, (level, err) in enumerate(zip(levels, errors, strict=True)):
        row = {"level": index, "size": f"{level.shape[1]}x{level.shape[0]}", **err}
        if chain.lengths is not None and index:
            row["mean_length"] = float(chain.lengths[index].mean(dtype=np.float64))
        if chain.alpha_scale:
            row["alpha_scale"] = chain.alpha_scale[index]
        if chain.clamped and chain.clamped[index]:
            row["clamped"] = chain.clamped[index]
        report.levels.append(row)
    _figures(report, kind, errors, chain)
    return report


def _roughness_chain(params, report: Report, image, pixels: np.ndarray, normals_path):
    """The roughness chain of ``pixels`` (channel 0) widened by the variance of the normal
    map ``normals_path`` (:func:`bakery.ops.roughness.roughness_mips`), same size only."""
    from bakery.bakes.common import read_normal_map
    from bakery.ops import mips as mp

    normals = read_normal_map(normals_path, green="opengl", report=report)
    if normals.shape[:2] != pixels.shape[:2]:
        raise BakeError(f"{normals_path} is {normals.shape[1]}x{normals.shape[0]} and "
                        f"{image} {pixels.shape[1]}x{pixels.shape[0]}: the roughness takes "
                        "in the normals' variance texel by texel, so both must be one size",
                        hint="bake or resample them to one size first (bakery mips offers "
                             "no --resize)")
    h, w = pixels.shape[:2]
    count = mp.level_count(w, h) if not params.levels else min(params.levels,
                                                               mp.level_count(w, h))
    sizes = mp.level_sizes(w, h)[:count]
    from bakery.ops.roughness import roughness_mips

    rough = roughness_mips(normals, np.ascontiguousarray(pixels[..., 0]), sizes)
    report.settings["roughness_from"] = str(normals_path)
    return mp.MipChain([np.asarray(r, np.float32)[..., None] for r in rough],
                       clamped=[0] * len(rough))


def _stored_form(level: np.ndarray, kind: str, depth: str, srgb: bool, xy: bool,
                 two_channels: bool):
    """``(pixels, colour tag, channel names, alpha)`` a level is written as."""
    from bakery.ops.color import srgb_to_linear
    from bakery.ops.normals import pack_normals

    if kind == "normal":
        unsigned = depth in ("uint8", "uint16")
        data, names = pack_normals(level, unsigned=unsigned, xy=xy, two_channels=two_channels,
                                   depth=depth)
        return data, "data", names, False
    c = level.shape[2]
    alpha = c in (2, 4) and kind in ("color", "alpha-cutout")
    if srgb and depth in ("half", "float"):      # float files hold linear light
        lin = level.copy()
        colour = slice(0, c - 1) if alpha else slice(0, c)
        lin[..., colour] = srgb_to_linear(level[..., colour])
        return lin, "linear", None, alpha
    tag = "srgb" if srgb else "linear" if kind in ("color", "alpha-cutout") else "data"
    return level, tag, None, alpha


def _write_images(report: Report, output, levels, kind, depth, params, *, srgb, xy) -> list:
    """The chain as level files (or one tiled EXR with ``mips_in_file``); each level's
    error measured on the file read back."""
    two_channels = images.format_for_path(output) != "png"
    stored = [_stored_form(lv, kind, depth, srgb, xy, two_channels) for lv in levels]
    if params.mips_in_file:
        with report.timed("write"):
            _, tag, names, alpha = stored[0]
            report.add_write(images.write_image_chain(
                output, [s[0] for s in stored], depth=depth, compression=params.compression,
                colorspace=tag, channel_names=names, alpha=alpha))
        with report.timed("error estimate"):
            back = images.read_mip_levels(output)
            return [_level_error(kind, lv, s[0], b, is_integer=False, srgb_linear=s[1] ==
                                 "linear" and srgb, alpha_cutoff=params.alpha_cutoff)
                    for lv, s, b in zip(levels, stored, back, strict=True)]
    errors = []
    for index, (level, (data, tag, names, alpha)) in enumerate(zip(levels, stored,
                                                                    strict=True)):
        path = mip_path(output, index)
        with report.timed("write"):
            report.add_write(images.write_image(path, data, depth=depth,
                                                compression=params.compression,
                                                colorspace=tag, channel_names=names,
                                                alpha=alpha))
        with report.timed("error estimate"):
            back, info = images.read_image(path)
            errors.append(_level_error(kind, level, data, back, is_integer=info.is_integer,
                                       srgb_linear=tag == "linear" and srgb,
                                       alpha_cutoff=params.alpha_cutoff))
    report.settings["depth"] = depth
    return errors


def _write_texture(report: Report, output, levels, kind, fmt, params, *, xy) -> list:
    """The chain as one KTX2 / DDS of ``fmt``; each level's error on its decoded blocks."""
    from bakery.io.textures import FORMATS, Texture, decode_texture, encode_texture
    from bakery.ops.normals import normal_texture_normals, normal_texture_texels, reconstruct_z

    if kind == "normal":
        levels = [reconstruct_z(lv) if lv.shape[2] == 2 else lv for lv in levels]
        stored = [normal_texture_texels(lv, fmt) for lv in levels]
    else:
        holds = FORMATS[fmt][4]
        if holds < levels[0].shape[2]:
            raise UsageError(f"{named('format')} {fmt} holds {holds} channels and the "
                             f"image has {levels[0].shape[2]}",
                             hint="take a format with as many channels (etc2_rgba_srgb, "
                                  "astc_*, bc7, rgba8) or drop the extra channels first")
        stored = levels
    tex = Texture(fmt, levels[0].shape[1], levels[0].shape[0], 1)
    for index, level in enumerate(stored):
        start = time.perf_counter()
        tex.levels.append(encode_texture(fmt, [[level]], quality=params.quality).levels[0])
        report.timings["encode"] = report.timings.get("encode", 0.0) + \
            time.perf_counter() - start
    with report.timed("write"):
        images.write_texture(output, tex, zstd_level=params.zstd or None)
        report.outputs.append(str(output))
    errors = []
    with report.timed("error estimate"):
        for level, src, (back,) in zip(levels, stored, decode_texture(tex), strict=True):
            if kind == "normal":
                errors.append(_normal_error(level, normal_texture_normals(back, fmt)))
            else:
                errors.append(_level_error(kind, level, src, back[..., :src.shape[2]],
                                           is_integer=not fmt.startswith(("rgba16f",
                                                                          "rgba32f", "bc6h")),
                                           srgb_linear=False,
                                           alpha_cutoff=params.alpha_cutoff))
    report.settings.update({"format": fmt, "error_measured_on": "the decoded blocks"})
    return errors


def _normal_error(level: np.ndarray, decoded: np.ndarray) -> dict:
    """The angle (degrees) between the chain's unit normals and the file's, decoded as
    every normal map is (z rebuilt for X/Y maps)."""
    from bakery.bakes.figures import normal_angle_error
    from bakery.ops.normals import reconstruct_z
    from bakery.ops.vectors import unit_vectors

    if decoded.shape[2] == 2 or not np.any(decoded[..., 2] != -1):
        got = reconstruct_z(decoded[..., :2])
    else:
        got = unit_vectors(decoded[..., :3])
    err = normal_angle_error(level, got)
    return {"error_mean_deg": err["mean_deg"], "error_max_deg": err["max_deg"]}


def _level_error(kind, level, stored, back, *, is_integer, srgb_linear, alpha_cutoff) -> dict:
    """One level's error as the file holds it: the angle for normal maps; else the PSNR
    (dB; peak 1 for integer files, the level's largest magnitude for float ones) and the
    largest difference of the values read back from the values written, in the file's
    encoding (sRGB-encoded for sRGB files, linear light for float files of sRGB colour);
    for ``alpha-cutout`` also the alpha coverage read back."""
    from bakery.ops import mips as mp

    if kind == "normal":
        if is_integer:
            back = back * np.float32(2.0) - np.float32(1.0)
        if level.shape[2] == 2:
            from bakery.ops.normals import reconstruct_z

            level = reconstruct_z(level)
        return _normal_error(level, back[..., :3] if back.shape[2] >= 3 else back)
    want = np.asarray(stored, np.float32)
    got = np.asarray(back, np.float32)[..., :want.shape[2]]
    diff = got - want                                   # float32: no float64 image copies
    mse = float(np.mean(np.square(diff), dtype=np.float64))
    peak = 1.0 if is_integer else max(float(np.abs(want).max()), 1e-12)
    psnr = float("inf") if mse == 0 else 10.0 * math.log10(peak * peak / mse)
    out = {"psnr_db": psnr, "max_error": float(np.abs(diff).max())}
    if kind == "alpha-cutout":
        cutoff = mp.DEFAULT_ALPHA_CUTOFF if alpha_cutoff is None else alpha_cutoff
        out["coverage"] = mp.alpha_coverage(np.asarray(back)[..., want.shape[2] - 1], cutoff)
    return out


def _figures(report: Report, kind: str, errors: list, chain) -> None:
    """Level 0's and the worst mip's figures in the report."""
    if kind == "normal":
        report.figures.update({"encoding_error_mean_deg": errors[0]["error_mean_deg"],
                               "encoding_error_max_deg": errors[0]["error_max_deg"]})
        if len(errors) > 1:
            report.figures["mips_encoding_error_max_deg"] = max(e["error_max_deg"]
                                                                for e in errors[1:])
        return
    report.figures["psnr_db"] = errors[0]["psnr_db"]
    if len(errors) > 1:
        report.figures["mips_psnr_min_db"] = min(e["psnr_db"] for e in errors[1:])
    if kind == "alpha-cutout":
        base = errors[0]["coverage"]
        report.figures["alpha_coverage"] = base
        # levels of 8 x 8 and up: a level of N texels holds coverages in steps of 1 / N
        report.figures["mips_coverage_max_diff"] = max(
            abs(e["coverage"] - base) for e, lv in zip(errors, chain.levels, strict=True)
            if lv.shape[0] * lv.shape[1] >= COVERAGE_FIGURE_TEXELS)


def write_map_chain(report: Report, label: str | None, path, level0: np.ndarray, data0,
                    encode, *, kind: str, params, depth: str, srgb: bool = False,
                    **write) -> None:
    """A baked map and its mip chain (the ``mips`` of ``transfer`` and ``normal --space
    object``): the chain of ``level0`` (float32 ``(H, W, C)``, the padded map as the values
    its file holds: signed unit normals, [0, 1] for 8/16-bit files, sRGB-encoded colour
    with ``srgb``) made by :func:`bakery.ops.mips.mip_levels` as ``kind`` with
    ``params.mip_filter`` and ``params.mip_wrap`` (None: clamp), clipped to [0, 1] for
    8/16-bit ``depth``; level 0 written as ``data0`` (the caller's pixels), level ``k``
    as ``encode(level)``, each with ``write`` (``compression``, ``colorspace``, ...):
    ``{stem}_mip{k}{ext}`` files, or with ``params.mips_in_file`` one tiled mipmapped EXR
    at ``path``. Each level's error as written (:func:`written_level_errors`; level 0's is
    the caller's) goes to the report's ``levels`` (``map`` ``label``) and the worst to its
    figures (``LABEL_mips_encoding_error_max_deg`` or ``LABEL_mips_value_error_max``).
    Timed by the caller (its ``write`` timer)."""
    from bakery.bakes.figures import written_level_errors
    from bakery.ops.mips import mip_levels

    wrap = params.mip_wrap or "clamp"
    integer = depth in ("uint8", "uint16")
    chain = mip_levels(level0, kind=kind, filter=params.mip_filter, wrap=wrap, srgb=srgb,
                       value_range=(0.0, 1.0) if integer and kind != "normal" else None)
    levels = chain.levels
    stored = [data0] + [encode(level) for level in levels[1:]]
    if params.mips_in_file:
        report.add_write(images.write_image_chain(path, stored, depth=depth, **write))
    else:
        for k, data in enumerate(stored):
            report.add_write(images.write_image(mip_path(path, k), data, depth=depth, **write))
    del stored
    normal = kind == "normal"
    errors = written_level_errors(path, levels, normal=normal, depth=depth,
                                  compression=write.get("compression"),
                                  in_file=params.mips_in_file)
    prefix = f"{label}_" if label else ""
    for k, err in enumerate(errors, start=1):
        row = {"level": k, "size": f"{levels[k].shape[1]}x{levels[k].shape[0]}"}
        if label:
            row = {"map": label, **row}
        if normal:
            row.update({"error_mean_deg": err["mean_deg"], "error_max_deg": err["max_deg"]})
        else:
            row["max_error"] = err["max_error"]
        report.levels.append(row)
    if errors:
        key = "max_deg" if normal else "max_error"
        name = "mips_encoding_error_max_deg" if normal else "mips_value_error_max"
        report.figures[prefix + name] = max(e[key] for e in errors)
    if sum(chain.clamped):
        report.counts[prefix + "mip_values_clamped"] = sum(chain.clamped)
    report.settings.update({prefix + "mip_levels": len(levels), "mip_wrap": wrap})
