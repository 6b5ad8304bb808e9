"""What several bakes read the same way: heights, normal maps, environments, cubes, meshes;
and how they split a mesh into its UDIM tiles.

Each reader is the one place its kind of input is read and decoded, so a
height map means the same thing to ``normal``, ``normal_object`` and
``displace``, and a normal map the same thing to ``normal_object
--tangent-map`` and ``preview --normal-map``.
"""

from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import numpy as np

from bakery.errors import BakeError, InputError, named
from bakery.io import images
from bakery.report import Report


@contextmanager
def _no_finite_texel_names(path):
    """A map with no finite texel refused naming ``path`` and what to do (the fill rule
    takes every NaN/Inf texel from the nearest finite one, and there is none)."""
    try:
        yield
    except BakeError as exc:
        if "no finite texel" not in exc.message:
            raise
        raise BakeError(f"{path}: every texel is NaN or Inf, so none can be filled from a "
                        "finite neighbour", hint="re-export the file with real values (check "
                        "it with bakery info)") from None


def read_height(path, *, channel: str, invert: bool, on_nonfinite: str, report: Report
                ) -> np.ndarray:
    """A float32 height ``(H, W)`` (docs/conventions.md section 2), NaN/Inf filled (counted) or refused.

    8/16-bit files are normalised to [0, 1], float files taken as they are;
    ``channel`` picks the channel, ``invert`` negates. ``on_nonfinite``
    ``fill`` replaces NaN/Inf by the nearest finite texel and counts them in
    ``report``; ``error`` refuses the file (exit 4).
    """
    from bakery.ops.fill import fill_nonfinite
    from bakery.ops.normals import select_channel

    with report.timed("read"):
        pixels, info = images.read_image(path)
    report.inputs.append(str(path))
    report.settings.update({"size": f"{info.width}x{info.height}", "input_depth": info.depth})
    height = select_channel(pixels, channel)
    del pixels
    if invert:
        np.negative(height, out=height)
    if on_nonfinite == "error" and not (np.isfinite(height.min()) and
                                        np.isfinite(height.max())):
        bad = int(np.count_nonzero(~np.isfinite(height)))
        raise InputError(f"{path}: {bad} height texels are NaN or Inf",
                         hint=f"fix the file, or set {named('on_nonfinite')} fill to fill "
                              "them from the nearest finite texel")
    with _no_finite_texel_names(path):
        height, fixed = fill_nonfinite(height)
    report.counts["nonfinite_heights_filled"] = fixed
    if fixed:
        report.warnings.append(f"{fixed} NaN/Inf height texels of {path} filled from their "
                               "nearest finite texel")
    return height


def read_normal_map(path, *, green: str, report: Report) -> np.ndarray:
    """Unit tangent-space normals ``(H, W, 3)`` of a normal-map file, in the opengl convention.

    Decoded by :func:`bakery.ops.normals.decode_normal_map` (PNG ``2c - 1``,
    EXR signed, z rebuilt for X/Y-only maps); ``green`` ``directx`` maps
    have their Y negated. NaN/Inf texels are filled and counted.
    """
    from bakery.ops.normals import decode_normal_map

    with report.timed("read"):
        pixels, info = images.read_image(path)
    if pixels.shape[2] < 2:
        raise InputError(f"{path} has {pixels.shape[2]} channel(s); a normal map needs at "
                         "least X and Y", hint="give a normal map (RGB, or RG for X/Y only)")
    with _no_finite_texel_names(path):
        normals, fixed = decode_normal_map(pixels, is_integer=info.is_integer)
    if green == "directx":
        normals[..., 1] *= -1
    report.inputs.append(str(path))
    report.counts["nonfinite_normals_filled"] = fixed
    if fixed:
        report.warnings.append(f"{fixed} NaN/Inf texels of {path} filled from their nearest "
                               "finite texel")
    return normals


def is_srgb_encoded(info: images.ImageInfo, colorspace: str) -> bool:
    """Whether stored values are sRGB-encoded: ``auto`` trusts integer files tagged sRGB."""
    if colorspace == "srgb":
        return True
    if colorspace == "linear":
        return False
    return info.is_integer and "srgb" in info.colorspace.lower()


def read_environment_sampler(path, colorspace: str, report: Report, longitude: str,
                             rotate: float, on_allocate=None):
    """A lat-long source read straight into the padded buffer of a
    :class:`~bakery.ops.cube.LatLongSampler` (the only copy held), linear, NaN/Inf filled
    (counted). A half file is held as float16 (its values exactly, half the memory of
    float32), anything else as float32. ``on_allocate(sampler)``, when given, is called
    once the sampler is allocated, before its pixels are read."""
    from bakery.ops.cube import LatLongSampler, check_latlong_shape

    made = []

    def into(info: images.ImageInfo) -> np.ndarray:
        try:                    # before the pixels are allocated or read
            check_latlong_shape(info.height, info.width)
        except BakeError:
            raise BakeError(f"{path} is {info.width} x {info.height}: a lat-long panorama is "
                            "2:1, twice as wide as high (within 1%)",
                            hint="resample it to 2:1 first (bakery does not guess the "
                                 "projection of other shapes); a cube map in one image goes "
                                 f"to ibl with its {named('source_layout')}, or to bakery "
                                 "latlong") from None
        half = info.depth == "half" and not is_srgb_encoded(info, colorspace)
        made.append(LatLongSampler.allocate(info.height, info.width, info.channels,
                                            np.float16 if half else np.float32,
                                            longitude, rotate))
        if on_allocate is not None:
            on_allocate(made[0])
        return made[0].image

    with report.timed("read"):
        pixels, info = images.read_image(path, into=into)
    _linear_filled(pixels, info, path, colorspace, report)
    made[0].finish()
    return made[0]


#: rows of an image decoded from sRGB at a time (in place)
_SRGB_BLOCK_VALUES = 1 << 20


def _linear_filled(pixels: np.ndarray, info: images.ImageInfo, path, colorspace: str,
                   report: Report) -> np.ndarray:
    """``pixels`` in place: sRGB decoded (for sRGB-encoded files), NaN/Inf filled by the
    one rule (counted, warned); the source is noted in ``report``."""
    from bakery.ops.color import srgb_to_linear
    from bakery.ops.fill import fill_nonfinite

    report.inputs.append(str(path))
    srgb = is_srgb_encoded(info, colorspace)
    if srgb:
        rows = max(1, _SRGB_BLOCK_VALUES // max(1, pixels[0].size))
        for y0 in range(0, pixels.shape[0], rows):
            pixels[y0:y0 + rows] = srgb_to_linear(pixels[y0:y0 + rows])
    with _no_finite_texel_names(path):
        filled, fixed = fill_nonfinite(pixels)
    if fixed:
        pixels[...] = filled
        del filled
    report.counts["nonfinite_texels_filled"] = fixed
    if fixed:
        report.warnings.append(f"{fixed} NaN/Inf texels of {path} filled from their nearest "
                               "finite texel")
    report.settings.update({"source": f"{info.width}x{info.height}", "source_depth": info.depth,
                            "source_encoding": "srgb" if srgb else "linear"})
    return pixels


def read_cube_linear(path, layout: str, face_names, colorspace: str, report: Report):
    """Six faces ``(6, N, N, C)`` as linear float32, NaN/Inf filled (counted)."""
    from bakery.io import cubes
    from bakery.ops.color import srgb_to_linear
    from bakery.ops.fill import fill_nonfinite
    from bakery.values import parse_face_names

    with report.timed("read"):
        faces, info, files = cubes.read_cube(path, layout, parse_face_names(face_names))
    report.inputs.extend(files)
    srgb = is_srgb_encoded(info, colorspace)
    if srgb:
        faces = srgb_to_linear(faces)
    fixed = 0
    for f in range(6):
        with _no_finite_texel_names(files[f] if len(files) == 6 else path):
            faces[f], k = fill_nonfinite(faces[f])
        fixed += k
    report.counts["nonfinite_texels_filled"] = fixed
    report.settings.update({"face_size": faces.shape[1], "source_encoding":
                            "srgb" if srgb else "linear"})
    return faces


def encode_for(path: Path, depth: str | None, levels):
    """sRGB-encode colour levels for integer outputs; return (levels, colour tag, depth)."""
    from bakery.ops.color import linear_to_srgb

    depth = images.resolve_depth(path, depth)
    if depth in ("uint8", "uint16"):
        return [linear_to_srgb(lv) for lv in levels], "srgb", depth
    return list(levels), "linear", depth


def load_mesh(path, report: Report, uv_set: int = 0):
    """A mesh file through :func:`bakery.io.meshes.load_mesh`, timed and noted in ``report``."""
    from bakery.io.meshes import load_mesh as load

    with report.timed("read mesh"):
        mesh = load(path, uv_set)
    report.inputs.append(str(path))
    report.settings.update({"vertices": mesh.n_vertices, "faces": mesh.n_faces})
    report.counts.update(mesh.counts)
    if mesh.counts.get("normals_invalid"):
        report.warnings.append(f"{path}: {mesh.counts['normals_invalid']} vertex normals are NaN "
                               "or zero: those were recomputed from the faces")
    if mesh.counts.get("normals_renormalised"):
        report.warnings.append(f"{path}: {mesh.counts['normals_renormalised']} vertex normals "
                               "were not unit length: normalised")
    return mesh


def mesh_with_uvs(path, params, *, report: Report):
    """The mesh a bake needs UVs on: its parts named ``params.part`` (a glob; all when
    None), with the UVs of set ``params.uv_set`` the file has; ``params.if_no_uvs`` says
    what becomes of parts without UVs.

    A UV set holding a NaN or infinite coordinate (the reader drops such a set) is refused
    (:class:`InputError`, exit 4, naming the file), whatever ``if_no_uvs``: a map baked to
    part of it, or to an unwrap in its place, would not fit the UVs the file gives.
    Where no chosen part has UVs, ``if_no_uvs`` ``unwrap`` unwraps the whole mesh with
    xatlas; ``skip`` and ``refuse`` refuse it. Where only some parts have UVs, those
    keep theirs and the others are, by ``if_no_uvs``: ``unwrap``: unwrapped on their own
    with xatlas into the UV tile to the right of the file's (u from 1 to 2, so they
    overlap nothing; a bake covers only the [0, 1] square: choose them with ``part`` to
    bake them), ``skip``: left out, ``refuse``: an error. The report names those parts.
    """
    from bakery.io.meshes import combine, select_parts, subset
    from bakery.registry import OPS

    part, if_no_uvs, uv_set = params.part, params.if_no_uvs, params.uv_set
    model = load_mesh(path, report, uv_set)
    if model.counts.get("uv_sets_dropped_nonfinite"):
        raise InputError(f"{path}: UV set {uv_set} holds NaN or infinite coordinates",
                         hint="fix the UVs in the authoring tool (or remove them to have the "
                              "mesh unwrapped)")
    if part is not None:
        model = select_parts(model, part, str(path))
    lacking = [i for i, p in enumerate(model.parts)
               if not p.has_uvs and (model.triangle_part == i).any()]
    names = ", ".join(model.parts[i].name for i in lacking)
    with_uv = ~np.isin(model.triangle_part, lacking)
    if model.uvs is None or not with_uv.any():
        if if_no_uvs != "unwrap":
            raise InputError(f"{path} has no UVs" + (f" (part {names})" if part else ""),
                             hint=f"unwrap it first (bakery unwrap) or set {named('if_no_uvs')} "
                                  "unwrap")
        report.warnings.append(f"{path} had no UVs: unwrapped with xatlas first")
        return unwrapped(model, OPS["unwrap"].parameters(), report, path)
    if not lacking:
        return model
    report.counts["parts_without_uvs"] = len(lacking)
    if if_no_uvs == "refuse":
        raise InputError(f"{path}: these parts have no UVs: {names}",
                         hint=f"set {named('if_no_uvs')} skip (leave them out) or unwrap, or "
                              f"choose parts with {named('part')}")
    keep = subset(model, with_uv)
    if if_no_uvs == "skip":
        report.warnings.append(f"{path}: parts without UVs left out: {names}")
        return keep
    extra = unwrapped(subset(model, ~with_uv), OPS["unwrap"].parameters(), report, path)
    extra.uvs[:, 0] += 1.0
    report.warnings.append(f"{path}: parts without UVs unwrapped on their own into the UV "
                           f"tile u 1..2 (outside the baked square): {names}")
    return combine(keep, extra)


def unwrapped(mesh, options, report: Report, source):
    """``mesh`` (read from the file ``source``) with xatlas UVs; positions and normals follow
    the vertex map."""
    from bakery.io.meshes import Mesh
    from bakery.ops.unwrap import unwrap

    with report.timed("unwrap"):
        res = unwrap(mesh.positions, mesh.faces, options, name=str(source))
    report.figures.update({k: v for k, v in res.stats.items()
                           if k in ("charts", "utilization", "stretch_mean", "stretch_max",
                                    "padding_texels")})
    report.settings["atlas_size"] = res.stats["atlas_size"]
    report.figures["xatlas_s"] = res.stats["xatlas_s"]    # a part of the unwrap stage
    if res.stats["atlases"] > 1:
        report.warnings.append(f"xatlas made {res.stats['atlases']} atlases; only the first is "
                               "used: raise the resolution or lower texels_per_unit")
    normals = mesh.normals[res.vertex_map] if mesh.normals is not None else None
    part = material = None
    if len(res.faces) == mesh.n_faces:       # xatlas keeps the faces in their order
        part, material = mesh.triangle_part, mesh.triangle_material
    return Mesh(mesh.positions[res.vertex_map], res.faces, res.uvs, normals, mesh.name,
                dict(mesh.counts), triangle_part=part, parts=list(mesh.parts),
                materials=None if material is None else list(mesh.materials),
                triangle_material=material)


#: About how long a first compile of each kernel group takes on 2 cores (the demo's mesh
#: kernels 10 s of CPU, 16 s wall at load 4, 53 s at load 8-10, the ibl kernels 67 s at
#: load 8; 2026-12-17).
KERNEL_COMPILE_TIME = {"mesh": "15-60 s", "image-based lighting": "20-70 s",
                       "cube map": "10-30 s"}


def announce_kernels(what: str, *cached) -> bool:
    """Whether the kernels of ``what`` compile now: some of ``cached`` (each a module's
    ``kernels_cached``) says they are not in numba's disk cache. Then the terminal is told
    first (:func:`bakery.progress.kernel_notice`), once a process."""
    from bakery import progress

    cold = not all(c() for c in cached)
    if cold and what not in _ANNOUNCED:
        _ANNOUNCED.add(what)
        progress.kernel_notice(what, KERNEL_COMPILE_TIME[what])
    return cold


_ANNOUNCED: set = set()     # kernel groups announced in this process


def load_kernels(report: Report, *modules) -> None:
    """Load (the first time on a machine: compile) the numba kernels of the ops ``modules``
    (each with ``kernels_cached`` and ``compile_kernels``), timed as the stage ``kernel
    compile`` when some were compiled, else ``kernel cache load``."""
    cold = announce_kernels("mesh", *(m.kernels_cached for m in modules))
    stage = "kernel compile" if cold else "kernel cache load"
    report.timings[stage] = report.timings.get(stage, 0.0) + \
        sum(m.compile_kernels() for m in modules)


def udim_faces(params, model, source) -> dict:
    """UDIM tile -> boolean mask of the triangles of ``model`` (read from the file
    ``source``) in it (the tile of each triangle's UV centroid), for every tile of
    ``udim_tiles``; a triangle in an unlisted tile (or left of u = 0, below v = 0, right of
    u = 10) and a listed tile with no triangle are refused (:class:`InputError`, naming the
    file and the tile)."""
    from bakery.values import parse_udim_tiles, udim_tile

    listed = parse_udim_tiles(params.udim_tiles)
    centroid = model.uvs[model.faces].mean(axis=1)
    cell = np.floor(centroid).astype(np.int64)
    outside = (cell[:, 0] < 0) | (cell[:, 0] > 9) | (cell[:, 1] < 0)
    if outside.any():
        u, v = centroid[np.flatnonzero(outside)[0]]
        raise InputError(f"{source}: {int(outside.sum())} triangles lie outside the UDIM "
                         f"tiles (a UV centroid at ({u:.4g}, {v:.4g}); tiles span u 0..10, v "
                         "0 up)", hint="move those UVs into a UDIM tile")
    tile = udim_tile(cell[:, 0], cell[:, 1])
    found = np.unique(tile).tolist()
    unlisted = [t for t in found if t not in listed]
    if unlisted:
        more = unlisted[1:13]
        raise InputError(f"{source}: triangles lie in UDIM tile {unlisted[0]}, which "
                         f"{named('udim_tiles')} ({','.join(map(str, listed))}) does not list"
                         + (f" (also {', '.join(map(str, more))}"
                            + (f" and {len(unlisted) - 13} more" if len(unlisted) > 13 else "")
                            + ")" if more else ""),
                         hint=f"add it: {named('udim_tiles')} "
                              f"{','.join(map(str, sorted(listed + unlisted)))}")
    empty = [t for t in listed if t not in found]
    if empty:
        raise InputError(f"{source}: no triangle lies in UDIM tile {empty[0]} of "
                         f"{named('udim_tiles')}",
                         hint=f"list only the tiles the UVs use: {named('udim_tiles')} "
                              f"{','.join(map(str, found))}")
    return {t: tile == t for t in listed}


def udim_parts(params, model, frames, source) -> list:
    """``(tile, keep, part, part_frames)`` for every tile of ``udim_tiles``
    (:func:`udim_faces`), in tile order: the mask of the triangles of ``model`` in the
    tile, those triangles as their own mesh (:func:`bakery.io.meshes.subset`), UVs shifted by minus the tile's corner (into the unit square), and their
    MikkTSpace ``frames`` (None when ``frames`` is None). The frames of the whole mesh are
    the part's: a shift of the UVs leaves the tangents as they are."""
    from bakery.io.meshes import subset
    from bakery.ops.tangents import TangentFrames
    from bakery.values import udim_offset

    parts = []
    for tile, keep in udim_faces(params, model, source).items():
        part = subset(model, keep)
        part.uvs = part.uvs - np.asarray(udim_offset(tile), part.uvs.dtype)
        part_frames = None if frames is None else TangentFrames(
            frames.tangent[keep], frames.normal[keep], frames.sign[keep], frames.counts)
        parts.append((tile, keep, part, part_frames))
    return parts


def udim_inputs(path, params, what: str) -> dict:
    """UDIM tile -> the file of input ``path`` for it (``<UDIM>`` replaced by the tile;
    a name without the token: that one file for every tile; None: None), for every tile
    of ``udim_tiles``. Every tile's file is checked before any is baked: a missing one is
    an :class:`InputError` naming the file, its tile and ``what`` (the input's name)."""
    from bakery.values import UDIM_TOKEN, parse_udim_tiles, udim_path

    tiles = parse_udim_tiles(params.udim_tiles)
    if path is None or UDIM_TOKEN not in str(path):
        return dict.fromkeys(tiles, path)
    files = {tile: udim_path(path, tile) for tile in tiles}
    for tile, file in files.items():
        if not file.is_file():
            raise InputError(f"no such file: {file} (the {what} of UDIM tile {tile}, from "
                             f"{path})", hint=f"bake or export every tile of "
                             f"{named('udim_tiles')}, or list only the tiles that have one")
    return files


def tile_report(report: Report, params, command: str) -> Report:
    """An empty report of one UDIM tile's bake, its settings those of ``report`` so far;
    :func:`add_tile_report` adds it to ``report``."""
    one = Report.of(command, params)
    one.settings = dict(report.settings)
    return one


def add_tile_report(report: Report, one: Report, tile: int) -> None:
    """Add the report ``one`` of UDIM tile ``tile``'s bake to ``report``: its outputs and
    inputs, its mip levels (each with its ``tile``), its warnings (each named by its tile),
    its counts and timings summed, its figures and the settings it changed under
    ``tile_NNNN``."""
    report.outputs.extend(one.outputs)
    report.inputs.extend(i for i in one.inputs if i not in report.inputs)
    report.warnings.extend(f"tile {tile}: {w}" for w in one.warnings)
    for k, v in one.counts.items():
        report.counts[k] = report.counts.get(k, 0) + v
    for k, v in one.timings.items():
        report.timings[k] = report.timings.get(k, 0.0) + v
    report.levels.extend({"tile": tile, **level} for level in one.levels)
    report.figures[f"tile_{tile}"] = one.figures
    report.settings[f"tile_{tile}"] = {k: v for k, v in one.settings.items()
                                       if report.settings.get(k) != v}
