"""Normal-map and tangent bakes: ``normal`` (tangent space), ``normal_object`` (through a
mesh), ``object_to_tangent`` (an object-space map -> a tangent-space map for a mesh) and
``tangents`` (a mesh as GLB with its MikkTSpace tangents).

Declared in :mod:`bakery.registry.ops`; each function takes its op's
parameters object (validated once by the registry, read as ``params.NAME``)
and every input slot as a keyword, and returns a :class:`bakery.report.Report`
whose settings are the parameters.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from bakery import presets
from bakery.bakes.common import (
    add_tile_report,
    load_kernels,
    mesh_with_uvs,
    read_height,
    read_normal_map,
    tile_report,
    udim_inputs,
    udim_parts,
)
from bakery.bakes.figures import (
    normal_angle_error,
    normal_error_figures,
    written_normal_error,
    written_normal_figures,
)
from bakery.bakes.mips import write_map_chain
from bakery.errors import InputError, named
from bakery.io import images
from bakery.report import Report
from bakery.values import mip_path


def _height_settings(report: Report, stats) -> None:
    report.settings.update({"strength_u_per_texel": stats.strength_u,
                            "strength_v_per_texel": stats.strength_v})
    if stats.safe_path:
        report.warnings.append("the bump strength is extreme: most sloped texels are "
                               "(near) horizontal")


def bake_normal(params, *, output: Path, height) -> Report:
    """``bakery normal``: a height file to a tangent-space normal map file.

    Unsigned outputs (PNG, 8/16-bit TIFF) store ``(n + 1) / 2``; float
    outputs (EXR) store ``n`` signed. ``xy`` writes X and Y only (engines
    rebuild Z); PNG cannot hold two colour channels, so there blue is 0.
    ``mips`` also writes ``OUT_mip1.ext`` ... down to 1x1, each level
    renormalised. ``on_nonfinite`` is ``fill`` (nearest finite texel,
    counted) or ``error``.
    """
    from bakery.ops.normals import height_to_normals, normal_mips, pack_normals

    depth = images.resolve_depth(output, params.depth)  # refuse a bad output before any work
    compression, xy = params.compression, params.xy
    report = Report.of("normal", params)
    if params.preset:
        report.settings["suggested_name"] = presets.suggested_name(params.preset, "normal",
                                                                   output)
    if depth in ("uint8", "uint16") and not params.mips and \
            images.is_lossless(output, compression):
        _bake_stored(report, output, height, params, depth=depth)
        return report
    hgt = read_height(height, channel=params.channel, invert=params.invert,
                      on_nonfinite=params.on_nonfinite, report=report)
    with report.timed("normals"):
        normals, stats = height_to_normals(hgt, params)
        del hgt
    _height_settings(report, stats)
    wrap = params.mip_wrap or ("wrap" if params.border == "wrap" else "clamp")
    levels = [normals] + (normal_mips(normals, filter=params.mip_filter, wrap=wrap)
                          if params.mips else [])
    if params.mips:
        report.settings["mip_wrap"] = wrap
    if depth == "texture":
        write_normal_texture(report, output, levels,
                             presets.gpu_format(params.platform, "normal", params.format),
                             params.quality, params.zstd)
        return report
    unsigned = depth in ("uint8", "uint16")
    two_channels = images.format_for_path(output) != "png"
    if params.mips and params.mips_in_file:
        _write_normal_chain(report, output, levels, depth=depth, compression=compression,
                            xy=xy, allow_lossy=params.allow_lossy)
        return report

    errors = []
    for level_index, level in enumerate(levels):
        path = mip_path(output, level_index)
        with report.timed("write"):
            data, names = pack_normals(level, unsigned=unsigned, xy=xy,
                                       two_channels=two_channels, depth=depth)
            report.add_write(images.write_image(path, data, depth=depth,
                                                compression=compression,
                                                channel_names=names, alpha=False))
            del data
        with report.timed("error estimate"):
            errors.append(written_normal_error(path, level, depth=depth,
                                               compression=compression, xy=xy))
    report.settings["depth"] = depth
    normal_error_figures(report, errors, output, params.allow_lossy)
    return report


def _bake_stored(report: Report, output, height, params, *, depth) -> None:
    """An 8/16-bit lossless normal map of the height file ``height`` made a block of rows
    at a time straight into the integers the file stores
    (:func:`bakery.ops.normals.height_to_stored_normals`): peak memory is the float32 height
    plus the output (the height is let go before the file is encoded), with the same
    bytes and the same error figure (the writer's quantisation on the rows
    :func:`encoding_error` samples) as the whole-map path."""
    import math

    from bakery.ops.normals import ERROR_SAMPLE_TEXELS, encoding_error, height_to_stored_normals

    hgt = read_height(height, channel=params.channel, invert=params.invert,
                      on_nonfinite=params.on_nonfinite, report=report)
    h, w = hgt.shape
    every = max(1, math.ceil(h * w / ERROR_SAMPLE_TEXELS))
    with report.timed("normals"):
        stored, sample, stats = height_to_stored_normals(hgt, params, depth,
                                                         sample_every=every)
        del hgt
    _height_settings(report, stats)
    compression, xy = params.compression, params.xy
    names = None
    if xy:
        if images.format_for_path(output) != "png":
            stored, names = np.ascontiguousarray(stored[..., :2]), ("R", "G")
        else:
            stored[..., 2] = 0
    with report.timed("write"):
        report.add_write(images.write_image(output, stored, depth=depth,
                                            compression=compression, channel_names=names,
                                            alpha=False))
        del stored
    with report.timed("error estimate"):
        err = encoding_error(sample, depth, xy=xy,
                             max_texels=sample.shape[0] * sample.shape[1])
    report.settings.update({"depth": depth, "rows_at_a_time": True})
    normal_error_figures(report, [err], output, False)


def _write_normal_chain(report: Report, output, levels: list, *, depth, compression, xy,
                        allow_lossy) -> None:
    """Normal-map mip ``levels`` as one tiled mipmapped EXR; each level's error is the
    file's (lossy compressions: every level decoded from the file)."""
    from bakery.ops.normals import decode_normal_map, encoding_error, pack_normals

    unsigned = depth in ("uint8", "uint16")
    packed = []
    names = None
    for level in levels:
        data, names = pack_normals(level, unsigned=unsigned, xy=xy, two_channels=True)
        packed.append(data)
    with report.timed("write"):
        report.add_write(images.write_image_chain(output, packed, depth=depth,
                                                  compression=compression,
                                                  channel_names=names, alpha=False))
    del packed
    errors = []
    with report.timed("error estimate"):
        if images.is_lossless(output, compression):
            errors = [encoding_error(level, depth, xy=xy) for level in levels]
        else:
            for level, back in zip(levels, images.read_mip_levels(output), strict=True):
                decoded, _ = decode_normal_map(back, is_integer=False)
                errors.append({**normal_angle_error(level, decoded), "decoded": True})
    report.levels.extend({"level": i, "size": f"{lv.shape[1]}x{lv.shape[0]}",
                          "error_mean_deg": e["mean_deg"], "error_max_deg": e["max_deg"]}
                         for i, (lv, e) in enumerate(zip(levels, errors, strict=True)))
    report.settings.update({"depth": depth, "mip_levels": len(levels)})
    normal_error_figures(report, errors, output, allow_lossy)


def write_normal_texture(report: Report, output, levels: list, fmt: str, quality: str,
                         zstd: int) -> None:
    """Normal-map mip ``levels`` as one KTX2 or DDS file of ``fmt`` (``auto``: BC5, X and Y
    as (n + 1) / 2, Z rebuilt by the engine, as in eac_rg11; rgba8 and astc_* (n + 1) / 2
    in RGB, alpha 1; rgba16f / rgba32f signed). The error of every level is measured on its
    stored blocks, decoded."""
    from bakery.io.textures import Texture, decode_texture, encode_texture
    from bakery.ops.normals import normal_texture_normals, normal_texture_texels

    fmt = "bc5" if fmt == "auto" else fmt
    stored = [[normal_texture_texels(level, fmt)] for level in levels]
    tex = Texture(fmt, levels[0].shape[1], levels[0].shape[0], 1)
    for index, level in enumerate(stored):
        start = time.perf_counter()
        one = encode_texture(fmt, [level], quality=quality)
        tex.levels.append(one.levels[0])
        report.timings["encode"] = report.timings.get("encode", 0.0) + \
            time.perf_counter() - start
        report.levels.append({"level": index, "size": f"{level[0].shape[1]}x{level[0].shape[0]}",
                              "encode_s": time.perf_counter() - start})
    with report.timed("write"):
        images.write_texture(output, tex, zstd_level=zstd or None)
        report.outputs.append(str(output))
    errors = []
    with report.timed("error estimate"):
        for index, (images_back,) in enumerate(decode_texture(tex)):
            back = normal_texture_normals(images_back, fmt)
            err = normal_angle_error(levels[index], back)
            errors.append(err)
            report.levels[index].update({"error_mean_deg": err["mean_deg"],
                                         "error_max_deg": err["max_deg"]})
    report.settings.update({"format": fmt, "mip_levels": len(levels),
                            "error_measured_on": "the decoded blocks"})
    normal_error_figures(report, errors, output, False)


def bake_object_normal(params, *, output: Path, mesh, height, tangent_map) -> Report:
    """``bakery normal --space object``: an object-space normal map of a mesh.

    With a height map, its tangent-space normals (scale, kernel, border,
    green) are taken through the mesh's interpolated frames; with
    ``tangent_map`` an existing tangent-space map is converted (decoded as
    every normal map is, its green sign given by ``green``); with
    neither, the mesh's own interpolated normals are baked. Stored like any
    normal map: PNG ``(n + 1) / 2``, EXR signed. Charts are padded by
    ``padding`` texels (nearest covered texel; -1 fills every background
    texel; ``margin_mode`` adjacent: beside a UV seam, the chart across it,
    :mod:`bakery.ops.seams`); the remaining background is 0 (black), outside any
    valid normal.
    ``coverage`` also writes the coverage mask (1 where a triangle covers the
    texel, before padding) as a one-channel image. ``mips`` also writes the map's mip
    chain (``OUT_mip1.ext`` ..., or one tiled EXR with ``mips_in_file``), made from the
    padded map with its background as zero vectors (adding nothing to the coarse texels it
    meets; a coarse texel of background only is (0, 0, 1)), renormalised
    (:func:`bakery.bakes.mips.write_map_chain`). Frames are MikkTSpace's
    (:mod:`bakery.ops.tangents`), the bitangent rebuilt per ``bitangent``; ``part``
    and ``if_no_uvs`` choose the mesh's parts (:func:`mesh_with_uvs`).

    With ``udim_tiles`` the output (and ``coverage``) holds ``<UDIM>`` and is written once
    per tile, each the bake above of the mesh's triangles in that tile, their UVs shifted
    by minus the tile's corner (:func:`~bakery.bakes.common.udim_parts`); a height or
    tangent map named with ``<UDIM>`` is read per tile (every tile's file checked before
    the first is baked), one named without it serves every tile (read once).
    """
    from bakery.values import parse_axes, udim_path

    axes = parse_axes(params.axes)
    depth = images.resolve_depth(output, params.depth)
    if params.coverage is not None:
        images.resolve_depth(params.coverage, None)
    report = Report.of("normal (object space)", params)
    if height is None and tangent_map is None:
        # the mesh's own normals: no tangent frames needed (N interpolated is the frames' N)
        from bakery.ops.meshgeom import vertex_normals

        model = mesh_with_uvs(mesh, params, report=report)
        if model.normals is None:
            model.normals = vertex_normals(model.positions, model.faces, weld=True)
        frames = None
    else:
        model, frames = mesh_frames(mesh, params, report=report)
    if params.udim_tiles is None:
        _bake_object_map(params, report, model, frames,
                         _object_normal_source(params, report, height, tangent_map),
                         mesh=mesh, output=output, coverage=params.coverage, axes=axes,
                         depth=depth)
        return report
    parts = udim_parts(params, model, frames, mesh)
    heights = udim_inputs(height, params, "height map")
    maps = udim_inputs(tangent_map, params, "tangent-space map")
    held = (None, None)                   # (files, source) last read
    for tile, _, part, part_frames in parts:
        one = tile_report(report, params, "normal (object space)")
        files = (heights[tile], maps[tile])
        if files != held[0]:              # a map serving every tile is read once
            held = (files, _object_normal_source(params, one, *files))
        _bake_object_map(params, one, part, part_frames, held[1], mesh=mesh,
                         output=udim_path(output, tile),
                         coverage=params.coverage and udim_path(params.coverage, tile),
                         axes=axes, depth=depth)
        add_tile_report(report, one, tile)
    report.settings["udim_tiles"] = ",".join(str(part[0]) for part in parts)
    return report


def _object_normal_source(params, report: Report, height, tangent_map) -> tuple:
    """What :func:`bake_object_normal` takes through the frames: ``(tangent-space normals
    (H, W, 3) or None, their (width, height) or None, what they are)`` from the ``height``
    file, the ``tangent_map`` file, or neither (the mesh's own normals)."""
    from bakery.ops.normals import height_to_normals

    if height is not None:
        hgt = read_height(height, channel=params.channel, invert=params.invert,
                          on_nonfinite=params.on_nonfinite, report=report)
        with report.timed("normals"):
            tangent_normals, stats = height_to_normals(hgt, params)
        _height_settings(report, stats)
        source_size = (hgt.shape[1], hgt.shape[0])
        del hgt
        return tangent_normals, source_size, "height"
    if tangent_map is not None:
        tangent_normals = read_normal_map(tangent_map, green=params.green, report=report)
        return tangent_normals, (tangent_normals.shape[1], tangent_normals.shape[0]), \
            "tangent map"
    return None, None, "mesh normals"


def _bake_object_map(params, report: Report, model, frames, source: tuple, *, mesh, output,
                     coverage, axes, depth) -> None:
    """:func:`bake_object_normal`'s bake of ``model`` (its ``frames``, None for the mesh's
    own normals) and ``source`` (:func:`_object_normal_source`) to ``output`` and
    ``coverage``, into ``report``."""
    from bakery.ops import objectspace, raster
    from bakery.ops.padding import pad
    from bakery.ops.quantise import quantise_unsigned
    from bakery.values import MAX_SIDE

    tangent_normals, source_size, kind = source
    size = params.size
    width, height_px = (size, size) if size else (source_size or (1024, 1024))
    if not (1 <= width <= MAX_SIDE and 1 <= height_px <= MAX_SIDE):
        raise InputError(f"bake size {width}x{height_px} (from the input map) is out of range",
                         hint=f"give {named('size')} from 1 to {MAX_SIDE}")
    k = params.supersample
    load_kernels(report, raster)
    with report.timed("raster"):
        r = raster.rasterize(model.uvs, model.faces, width * k, height_px * k, source=str(mesh))
    conservative = int((r.kind == 1).sum())
    r.kind = None                  # counted; the bake needs the triangles and barycentrics
    with report.timed("bake"):
        cov = r.coverage
        if frames is None:
            obj = objectspace.unit_normals(r, np.asarray(model.normals, np.float32)
                                           [model.faces])
        else:
            ts = objectspace.tangent_normals_at_texels(
                tangent_normals, r, model.uvs[model.faces],
                params.border if kind == "height" else "wrap")
            obj = objectspace.tangent_to_object(ts, r, frames, params.bitangent)
            del ts
        del r                      # the raster's barycentrics: 12 bytes per texel
        obj, cov = objectspace.downsample_normals(obj, cov, k)
        if tuple(axes) != ("x", "y", "z"):
            obj = objectspace.swizzle(obj, axes)
        covered = int(cov.sum())
        obj, filled = pad(obj, cov, params.padding, in_place=True)
    if params.margin_mode == "adjacent" and params.padding != 0:
        _adjacent_margins(report, model, obj, cov, filled, params.padding)
    with report.timed("write"):
        integer = depth in ("uint8", "uint16")
        if integer:                           # the stored integers, no float copy
            data = quantise_unsigned(obj, depth)
            data[~filled] = 0
        else:
            data = obj
            data[~filled] = 0.0
        if params.mips:
            obj[~filled] = 0.0                # background adds nothing to a coarse texel
            write_map_chain(report, None, output, obj, data,
                            lambda lv: quantise_unsigned(lv, depth) if integer else lv,
                            kind="normal", params=params, depth=depth,
                            compression=params.compression, alpha=False)
        else:
            report.add_write(images.write_image(output, data, depth=depth,
                                                compression=params.compression, alpha=False))
        del data
        if coverage is not None:
            report.add_write(images.write_image(coverage, cov.astype(np.float32)))
    written_normal_figures(report, output, obj, filled, depth, params.compression,
                           params.allow_lossy)
    report.settings.update({"size": f"{width}x{height_px}", "depth": depth, "source": kind})
    report.figures["coverage"] = covered / float(width * height_px)
    report.counts["covered_texels"] = covered
    report.counts["conservative_texels"] = conservative


def _adjacent_margins(report: Report, model, obj, cov, filled, padding: int) -> None:
    """``--margin-mode adjacent``: the margin beside UV seams from across the seam
    (:mod:`bakery.ops.seams`), in place."""
    from bakery.ops.meshgeom import weld_by_position
    from bakery.ops.seams import adjacent_margins, boundary_edges, check_work

    with report.timed("margins"):
        bound = boundary_edges(model.uvs, model.faces, weld_by_position(model.positions),
                               cov.shape[1], cov.shape[0])
        check_work(bound, padding, cov.shape[1], cov.shape[0])
        adjacent_margins(obj, cov, filled, bound, padding, unit=True)
    report.settings["margin_mode"] = "adjacent"
    report.counts["margin_seam_edges"] = bound.n_seams


def mesh_frames(mesh, params, *, report: Report):
    """The mesh (its chosen parts, with UVs: :func:`mesh_with_uvs`, from ``params``'
    ``part``, ``if_no_uvs`` and ``uv_set``) and its MikkTSpace frames per triangle corner;
    degenerate, unreached and zero-tangent corners counted."""
    from bakery.ops import tangents
    from bakery.ops.meshgeom import vertex_normals
    from bakery.ops.tangents import compute_tangents

    model = mesh_with_uvs(mesh, params, report=report)
    load_kernels(report, tangents)
    with report.timed("frames"):
        normals = model.normals if model.normals is not None else vertex_normals(
            model.positions, model.faces, weld=True)
        frames = compute_tangents(model.positions, model.faces, model.uvs, normals,
                                  model.polygons, model.triangle_corners, str(mesh))
    report.counts.update({k: v for k, v in frames.counts.items() if v})
    if frames.counts["corners_unreached"]:
        report.warnings.append(f"{mesh}: {frames.counts['corners_unreached']} corners lie only "
                               "on faces with no UV area or no area: MikkTSpace gives them "
                               "tangent (1, 0, 0), sign -1")
    model.normals = normals
    return model, frames


def bake_object_to_tangent(params, *, output: Path, object_map, mesh) -> Report:
    """``bakery object-to-tangent``: an object-space normal map baked elsewhere becomes a
    tangent-space map for this mesh's MikkTSpace frames (the inverse of
    ``normal --space object``).

    ``object_map`` stores the mesh axes named by ``axes`` as R, G, B (decoded as every
    normal map is: PNG ``2c - 1``, EXR signed). At each texel a triangle covers, the
    map's normal is expressed in the interpolated frame (``[T B N] m = n_obj`` solved and
    ``m`` normalised), written with the green sign ``green``; the output has the
    object map's size, texel for texel. Background texels are flat (0, 0, 1), charts are
    padded by ``padding`` texels.

    With ``udim_tiles`` the object map and the output hold ``<UDIM>``: tile ``T``'s
    object map (``object.T.exr``) becomes tile ``T``'s output (``tangent.T.png``) through
    the frames of the mesh's triangles in that tile, their UVs shifted by minus the tile's
    corner (:func:`~bakery.bakes.common.udim_parts`). Every tile's object map is checked
    before the first is baked (a missing one: :class:`InputError` naming the file).
    """
    from bakery.values import parse_axes, udim_path

    axes = parse_axes(params.axes)
    depth = images.resolve_depth(output, params.depth)
    report = Report.of("object to tangent", params)
    if params.udim_tiles is None:
        obj = _read_object_map(object_map, axes, report)
        model, frames = mesh_frames(mesh, params, report=report)
        _bake_tangent_map(params, report, obj, model, frames, mesh=mesh, output=output,
                          depth=depth)
        return report
    model, frames = mesh_frames(mesh, params, report=report)
    parts = udim_parts(params, model, frames, mesh)
    maps = udim_inputs(object_map, params, "object-space map")
    for tile, _, part, part_frames in parts:
        one = tile_report(report, params, "object to tangent")
        _bake_tangent_map(params, one, _read_object_map(maps[tile], axes, one), part,
                          part_frames, mesh=mesh, output=udim_path(output, tile),
                          depth=depth)
        add_tile_report(report, one, tile)
    report.settings["udim_tiles"] = ",".join(str(part[0]) for part in parts)
    return report


def _read_object_map(path, axes, report: Report) -> np.ndarray:
    """The unit object-space normals ``(H, W, 3)`` in the mesh's axes of the map file
    ``path``, which stores the axes ``axes`` as R, G, B."""
    from bakery.ops import objectspace

    return objectspace.unswizzle(read_normal_map(path, green="opengl", report=report), axes)


def _bake_tangent_map(params, report: Report, obj, model, frames, *, mesh, output,
                      depth) -> None:
    """:func:`bake_object_to_tangent`'s bake of the object-space normals ``obj`` through
    ``model``'s ``frames`` to ``output``, into ``report``."""
    from bakery.ops import objectspace, raster
    from bakery.ops.padding import pad
    from bakery.ops.quantise import encode_unsigned

    height_px, width = obj.shape[:2]
    load_kernels(report, raster)
    with report.timed("raster"):
        r = raster.rasterize(model.uvs, model.faces, width, height_px, source=str(mesh))
    with report.timed("bake"):
        t, b, n = objectspace.texel_frames(r, frames, params.bitangent)
        ts = objectspace.object_to_tangent(obj, t, b, n, r.coverage)
        del t, b, n
        ts, filled = pad(ts, r.coverage, params.padding)
        ts[~filled] = (0.0, 0.0, 1.0)
        if params.green == "directx":
            ts[..., 1] *= -1
    with report.timed("write"):
        data = encode_unsigned(ts) if depth in ("uint8", "uint16") else ts
        report.add_write(images.write_image(output, data, depth=depth,
                                            compression=params.compression, alpha=False))
    written_normal_figures(report, output, ts, filled, depth, params.compression,
                           params.allow_lossy)
    covered = int(r.coverage.sum())
    report.settings.update({"size": f"{width}x{height_px}", "depth": depth})
    report.figures["coverage"] = covered / float(width * height_px)
    report.counts["covered_texels"] = covered


def bake_tangents(params, *, output: Path, mesh) -> Report:
    """``bakery tangents``: the mesh as GLB with its MikkTSpace tangents (glTF ``TANGENT``,
    xyz the tangent, w the bitangent sign), so engines need not recompute them.

    Vertices are split only where a vertex's corners have different frames (fans, mirror
    seams). UVs are written as glTF stores them (``v`` flipped to its top-left origin);
    the tangents are computed on bakery's v-up UVs, as Blender computes and exports them,
    so the bitangent ``w (N x T)`` points along +v of the texture's up direction.
    """
    from bakery.io.gltf import write_tangent_glb
    from bakery.ops.tangents import corner_vertices

    report = Report.of("tangents", params)
    model, frames = mesh_frames(mesh, params, report=report)
    with report.timed("split"):
        vertex, corner, faces = corner_vertices(model.faces, frames)
    with report.timed("write"):
        report.outputs.append(write_tangent_glb(
            output, positions=model.positions[vertex], normals=model.normals[vertex],
            uvs=model.uvs[vertex], tangents=frames.tangent.reshape(-1, 3)[corner],
            signs=frames.sign.reshape(-1)[corner], faces=faces, name=model.name))
    report.settings.update({"vertices_out": len(vertex),
                            "faces": len(faces)})
    report.counts["vertices_split"] = int(len(vertex) - len(np.unique(vertex)))
    return report
