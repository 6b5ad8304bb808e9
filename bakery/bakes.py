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

from bakery.errors import InputError, OutputError, UsageError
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
                report.add_write(images.write_image(images.mip_path(out_path, i), data, depth=depth,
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


# ----------------------------------------------------------------------------- meshes

def _load_mesh(path, report: Report):
    from bakery.io.meshes import load_mesh

    with report.timed("read mesh"):
        mesh = load_mesh(path)
    report.inputs.append(str(path))
    report.settings.update({"vertices": mesh.n_vertices, "faces": mesh.n_faces})
    return mesh


def _unwrapped(mesh, options, report: Report):
    """``mesh`` with xatlas UVs (positions and normals follow the vertex map)."""
    from bakery.io.meshes import Mesh
    from bakery.ops.unwrap import unwrap

    with report.timed("unwrap"):
        res = unwrap(mesh.positions, mesh.faces, options, name=mesh.name or "mesh")
    report.figures.update({k: v for k, v in res.stats.items()
                           if k in ("charts", "utilization", "stretch_mean", "stretch_max",
                                    "padding_texels")})
    report.settings["atlas_size"] = res.stats["atlas_size"]
    report.timings["xatlas"] = res.stats["xatlas_s"]
    if res.stats["atlases"] > 1:
        report.warnings.append(f"xatlas made {res.stats['atlases']} atlases; only the first is "
                               "used: raise the resolution or lower texels_per_unit")
    normals = mesh.normals[res.vertex_map] if mesh.normals is not None else None
    return Mesh(mesh.positions[res.vertex_map], res.faces, res.uvs, normals, mesh.name)


def _uv_layout_preview(mesh, size: int) -> np.ndarray:
    """An RGB picture of the UV layout: charts coloured by object-space normal, checkered."""
    from bakery.ops import raster as rs
    from bakery.ops.meshgeom import vertex_normals

    r = rs.rasterize(mesh.uvs, mesh.faces, size, size)
    normals = mesh.normals if mesh.normals is not None else vertex_normals(mesh.positions,
                                                                             mesh.faces)
    n = rs.interpolate(r, normals[mesh.faces])
    uv = rs.interpolate(r, mesh.uvs[mesh.faces])
    checker = ((np.floor(uv[..., 0] * 32) + np.floor(uv[..., 1] * 32)) % 2)[..., None]
    img = (0.5 + 0.5 * n) * (0.75 + 0.25 * checker)
    img[~r.coverage] = 0.08
    return img.astype(np.float32)


def bake_unwrap(mesh_path, out_path, *, options=None, preview_path=None) -> Report:
    """``bakery unwrap``: a mesh with new xatlas UVs (OBJ, PLY or GLB), optionally a layout PNG."""
    from bakery.io.meshes import WRITE_EXTENSIONS, save_mesh
    from bakery.ops.unwrap import UnwrapOptions

    options = options or UnwrapOptions()
    options.validate()
    out_path = Path(out_path)
    if out_path.suffix.lower() not in WRITE_EXTENSIONS:
        raise OutputError(f"unknown mesh output extension '{out_path.suffix}' for {out_path}",
                          hint=f"use one of {', '.join(WRITE_EXTENSIONS)}")
    if preview_path is not None:
        images.resolve_depth(preview_path, None)
    report = Report("unwrap")
    mesh = _load_mesh(mesh_path, report)
    result = _unwrapped(mesh, options, report)
    with report.timed("write"):
        report.outputs.append(save_mesh(out_path, result))
        if preview_path is not None:
            size = min(2048, options.resolution or 1024)
            report.add_write(images.write_image(preview_path, _uv_layout_preview(result, size),
                                                colorspace="srgb"))
    report.settings.update({"resolution": options.resolution, "padding": options.padding,
                            "texels_per_unit": options.texels_per_unit,
                            "rotate": options.rotate, "brute_force": options.brute_force})
    return report


def bake_object_normal(out_path, *, mesh_path, height_path=None, tangent_map_path=None,
                       size: int | None = None, padding: int = 8, axes="x,y,z",
                       supersample: int = 1, options=None, channel: str = "r",
                       invert: bool = False, if_no_uvs: str = "unwrap", unwrap_options=None,
                       depth: str | None = None, compression: str | None = None,
                       coverage_path=None) -> Report:
    """``bakery normal --space object``: an object-space normal map of a mesh.

    With a height map, its tangent-space normals (``options``: scale, kernel,
    border, convention) are taken through the mesh's interpolated frames;
    with ``tangent_map_path`` an existing tangent-space map is converted;
    with neither, the mesh's own interpolated normals are baked. Stored
    like any normal map: PNG ``(n + 1) / 2``, EXR signed. Charts are padded
    by ``padding`` texels (nearest covered texel; -1 fills every background
    texel); the remaining background is 0 (black), outside any valid normal.
    ``coverage_path`` also writes the coverage mask (1 where a triangle covers
    the texel, before padding) as a one-channel image.
    """
    from bakery.ops import normals as nm
    from bakery.ops import objectspace as osp
    from bakery.ops import raster as rs
    from bakery.ops.meshgeom import vertex_normals
    from bakery.ops.padding import pad
    from bakery.ops.sampling import bilinear_uv
    from bakery.ops.tangents import compute_tangents

    if height_path is not None and tangent_map_path is not None:
        raise UsageError("give a height map or a tangent-space map, not both")
    if if_no_uvs not in ("unwrap", "refuse"):
        raise UsageError(f"unknown if_no_uvs '{if_no_uvs}'", hint="use unwrap or refuse")
    if not 1 <= supersample <= 8:
        raise UsageError(f"supersample {supersample} is out of range", hint="use 1 to 8")
    if padding < -1 or padding > 4096:
        raise UsageError(f"padding {padding} is out of range",
                         hint="use 0 to 4096 texels, or -1 to fill all background")
    axes = osp.parse_axes(axes)
    options = options or nm.NormalOptions()
    options.validate()
    out_path = Path(out_path)
    depth = images.resolve_depth(out_path, depth)
    if coverage_path is not None:
        images.resolve_depth(coverage_path, None)
    report = Report("normal (object space)")
    mesh = _load_mesh(mesh_path, report)
    if mesh.uvs is None:
        if if_no_uvs == "refuse":
            raise InputError(f"{mesh_path} has no UVs",
                             hint="unwrap it first (bakery unwrap) or pass --if-no-uvs unwrap")
        from bakery.ops.unwrap import UnwrapOptions

        mesh = _unwrapped(mesh, unwrap_options or UnwrapOptions(), report)
        report.warnings.append(f"{mesh_path} had no UVs: unwrapped with xatlas first")
    tangent_normals = None
    source_size = None
    border = options.border
    if height_path is not None:
        with report.timed("read"):
            px, _ = images.read_image(height_path)
        height = nm.select_channel(px, channel)
        if invert:
            np.negative(height, out=height)
        with report.timed("normals"):
            tangent_normals, stats = nm.height_to_normals(height, options)
        report.counts["nonfinite_heights_filled"] = stats.nonfinite_fixed
        report.inputs.append(str(height_path))
        source_size = (height.shape[1], height.shape[0])
    elif tangent_map_path is not None:
        with report.timed("read"):
            px, tinfo = images.read_image(tangent_map_path)
        if px.shape[2] < 3:
            raise InputError(f"{tangent_map_path} needs 3 channels (X, Y, Z)")
        tangent_normals = nm.decode_unsigned(px[..., :3]) if tinfo.is_integer else px[..., :3]
        from bakery.ops.fill import fill_nonfinite

        tangent_normals, _ = fill_nonfinite(tangent_normals)
        tangent_normals = nm.renormalise(tangent_normals)
        if options.green == "directx":
            tangent_normals[..., 1] *= -1
        report.inputs.append(str(tangent_map_path))
        source_size = (px.shape[1], px.shape[0])
    width, height_px = (size, size) if size else (source_size or (1024, 1024))
    if not (1 <= width <= 16384 and 1 <= height_px <= 16384):
        raise UsageError(f"bake size {width}x{height_px} is out of range", hint="use 1 to 16384")
    k = supersample
    with report.timed("frames"):
        normals = mesh.normals if mesh.normals is not None else vertex_normals(
            mesh.positions, mesh.faces, weld=True)
        frames = compute_tangents(mesh.positions, mesh.faces, mesh.uvs, normals)
    report.timings["numba compile"] = rs.compile_kernels()
    with report.timed("raster"):
        r = rs.rasterize(mesh.uvs, mesh.faces, width * k, height_px * k)
    with report.timed("bake"):
        t, b, n = osp.texel_frames(r, frames)
        cov = r.coverage
        if tangent_normals is None:
            flat = np.zeros(n.shape, np.float32)
            flat[..., 2] = 1.0
            ts = flat
        elif (tangent_normals.shape[1], tangent_normals.shape[0]) == (width * k, height_px * k):
            ts = tangent_normals
        else:
            uv = rs.interpolate(r, mesh.uvs[mesh.faces])
            ts = np.zeros(n.shape, np.float32)
            ts[cov] = bilinear_uv(tangent_normals, uv[cov][:, 0], uv[cov][:, 1],
                                  border if height_path is not None else "wrap")
            ts[cov] = nm.renormalise(ts[cov])
        obj = osp.tangent_to_object(ts, t, b, n, cov)
        obj, cov = osp.downsample_normals(obj, cov, k)
        obj = osp.swizzle(obj, axes)
        covered = int(cov.sum())
        obj, filled = pad(obj, cov, padding)
    with report.timed("write"):
        unsigned = depth in ("uint8", "uint16")
        data = nm.encode_unsigned(obj) if unsigned else obj
        data[~filled] = 0.0
        report.add_write(images.write_image(out_path, data, depth=depth, compression=compression,
                                            alpha=False))
        if coverage_path is not None:
            report.add_write(images.write_image(coverage_path, cov.astype(np.float32)))
    report.settings.update({"size": f"{width}x{height_px}", "supersample": k,
                            "padding": padding, "axes": ",".join(axes), "depth": depth,
                            "source": ("height" if height_path else "tangent map"
                                       if tangent_map_path else "mesh normals")})
    report.figures["coverage"] = covered / float(width * height_px)
    report.counts["covered_texels"] = covered
    report.counts["conservative_texels"] = int((r.kind == 1).sum())
    return report


def bake_displace(mesh_path, height_path, out_path, *, scale: float, midlevel: float = 0.0,
                  subdivide: float | None = None, border: str = "clamp", channel: str = "r",
                  invert: bool = False) -> Report:
    """``bakery displace``: p' = p + scale (h(uv) - midlevel) n on the welded normals."""
    from bakery.io.meshes import WRITE_EXTENSIONS, Mesh, save_mesh
    from bakery.ops import normals as nm
    from bakery.ops.displace import displace, subdivide_to_edge
    from bakery.ops.fill import fill_nonfinite

    out_path = Path(out_path)
    if out_path.suffix.lower() not in WRITE_EXTENSIONS:
        raise OutputError(f"unknown mesh output extension '{out_path.suffix}' for {out_path}",
                          hint=f"use one of {', '.join(WRITE_EXTENSIONS)}")
    report = Report("displace")
    mesh = _load_mesh(mesh_path, report)
    if mesh.uvs is None:
        raise InputError(f"{mesh_path} has no UVs to sample the height at",
                         hint="unwrap it first: bakery unwrap MESH -o MESH_uv.obj")
    with report.timed("read"):
        px, _ = images.read_image(height_path)
    report.inputs.append(str(height_path))
    height = nm.select_channel(px, channel)
    if invert:
        np.negative(height, out=height)
    height, fixed = fill_nonfinite(height)
    report.counts["nonfinite_heights_filled"] = fixed
    positions, faces, uvs = mesh.positions, mesh.faces, mesh.uvs
    if subdivide is not None:
        with report.timed("subdivide"):
            positions, faces, uvs = subdivide_to_edge(positions, faces, uvs, subdivide)
    with report.timed("displace"):
        moved, normals, stats = displace(positions, faces, uvs, height, scale=scale,
                                         midlevel=midlevel, border=border)
    with report.timed("write"):
        report.outputs.append(save_mesh(out_path, Mesh(moved, faces, uvs, normals, mesh.name)))
    report.settings.update({"scale": scale, "midlevel": midlevel, "border": border,
                            "subdivide": subdivide, "faces_out": len(faces)})
    report.figures.update({"offset_min": stats["offset_min"], "offset_max": stats["offset_max"]})
    return report
