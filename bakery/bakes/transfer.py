"""``bakery transfer``: maps baked from a high mesh onto a low mesh's UVs (files to files).

The rays, their rules and what each map means: :mod:`bakery.ops.transfer`. Every map
shares one projection; AO and bent normals share their hemisphere rays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bakery import progress
from bakery.bakes.common import load_kernels, load_mesh
from bakery.bakes.figures import normal_error_figures, stored_value_error, written_normal_error
from bakery.bakes.normals import mesh_frames
from bakery.errors import BakeError, InputError, UsageError, named
from bakery.io import images
from bakery.registry.ops import TRANSFER_MAPS
from bakery.report import Report

#: Default reach of the projection rays, as a fraction of the low mesh's diagonal.
DEFAULT_REACH = 0.02
#: Default distance of AO rays and of thickness rays, as fractions of the high diagonal.
DEFAULT_AO_DISTANCE = 0.1
DEFAULT_THICKNESS_DISTANCE = 0.5
#: Ray start offset, as a fraction of the diagonal of both meshes together.
OFFSET = 1e-5
#: Miss rate above which the report warns.
MISS_WARNING = 0.01
#: The most rays a bake casts unless ``BAKERY_MAX_RAYS`` says otherwise (some 10 minutes
#: at the 8 million rays per second measured on 2 cores): a bigger bake is refused up front.
MAX_RAYS = 5_000_000_000


def max_rays() -> int:
    """The most rays one bake may cast: ``BAKERY_MAX_RAYS`` or :data:`MAX_RAYS`.

    The variable holds a whole number of rays, 1 or more, in integer or float notation
    (``20000000000``, ``2e10``); anything else (``inf``, ``nan``, ``-1``, ``0``, ``2.5``,
    ``1e400``, a word) is a :class:`UsageError` naming the variable."""
    import math
    import os

    text = os.environ.get("BAKERY_MAX_RAYS", "").strip()
    if not text:
        return MAX_RAYS
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 1 and value == math.floor(value)):
        raise UsageError(f"BAKERY_MAX_RAYS must be a whole number of rays, 1 or more, "
                         f"not '{text}'",
                         hint=f"e.g. BAKERY_MAX_RAYS=2e10, or unset it for the default "
                              f"{MAX_RAYS:.0e}")
    return int(value)


def _wanted(output: Path, params) -> dict:
    """Map name -> file of every map asked for (``map`` to ``output``, each ``NAME_output``
    given to its file), in the declaration's order (:data:`~bakery.registry.ops.TRANSFER_MAPS`)."""
    from bakery.registry.ops import TRANSFER_MAPS
    from bakery.registry.spec import choice_output

    files = params.values()
    maps = {params.map: Path(output)}
    maps.update({m: Path(files[choice_output(m)]) for m in TRANSFER_MAPS
                 if files[choice_output(m)]})
    return {m: maps[m] for m in TRANSFER_MAPS if m in maps}


def bake_transfer(params, *, output: Path, low, high, cage, texture) -> Report:
    """Bake the maps asked for (``map`` to ``output``, and each ``*_output`` given) from the
    ``high`` mesh onto the UVs of the ``low`` mesh.

    Each covered texel of the low mesh (``size`` x ``size``) sends rays onto the high mesh
    (without a ``cage``: ``max_front`` out and ``max_rear`` in along the low normal, the
    nearer hit; with a ``cage`` mesh or ``cage_offset``: from the cage point through the
    low surface); the hit's interpolated high normal, position and curvature, and the
    hemisphere rays from it, make the maps. Texels whose rays miss are filled by rule
    (normals: the low surface's own normal, i.e. flat (0, 0, 1) in tangent space; AO 1;
    bent normal: the normal; thickness: the distance; curvature 0; height 0; position: the
    low surface point) and counted. Charts are padded by ``padding`` texels; the rest of
    the background is flat (normal maps), 0 (others).

    Refused before any ray: a low UV set with NaN or infinite coordinates and a mesh with
    no triangle of any area (:class:`InputError`, naming the file); a bake of more than
    :func:`max_rays` rays (:class:`BakeError`), checked before the raster is built.
    Distances are in mesh units; every tolerance is relative to the meshes' size, so the
    maps do not depend on it (:mod:`bakery.ops.raycast`).
    """
    from bakery.bakes.common import mesh_with_uvs
    from bakery.ops import objectspace, raster, transfer
    from bakery.ops.meshgeom import bbox_diagonal, vertex_normals, weld_by_position
    from bakery.ops.raycast import RayScene
    from bakery.ops.vectors import unit_vectors
    from bakery.values import parse_axes

    maps = _wanted(output, params)
    axes = parse_axes(params.axes)
    ao_rays, thickness_rays, seed = params.ao_rays, params.thickness_rays, params.seed
    limit = max_rays()
    report = Report.of("transfer", params)
    tangent_needed = any(m in maps for m in ("normal", "bent-normal"))
    if tangent_needed:
        model, frames = mesh_frames(low, params, report=report)
    else:
        model = mesh_with_uvs(low, params, report=report)
        frames = None
        if model.normals is None:
            model.normals = vertex_normals(model.positions, model.faces, weld=True)
    _check_area(model, low)
    width = height_px = params.size
    load_kernels(report, raster, transfer)
    per_texel = (2 + (ao_rays if ("ao" in maps or "bent-normal" in maps) else 0)
                 + (thickness_rays if "thickness" in maps else 0))
    if width * height_px * per_texel > limit:
        # the limit could be passed: checked before the raster (17 bytes a texel) is built,
        # from a lower bound of the covered texels (instant), then from their count (made a
        # band of rows at a time)
        with report.timed("budget count"):
            _check_budget(raster.covered_lower_bound(model.uvs, model.faces, width, height_px),
                          per_texel, limit, at_least=True)
            _check_budget(raster.covered_count(model.uvs, model.faces, width, height_px),
                          per_texel, limit)
    low_settings = dict(report.settings)
    hi = load_mesh(high, report)
    _check_area(hi, high)
    report.settings = {**low_settings, "high_vertices": hi.n_vertices, "high_faces": hi.n_faces,
                       "vertices": model.n_vertices, "faces": model.n_faces}
    with report.timed("high normals"):
        high_normals = (hi.normals if hi.normals is not None else
                        vertex_normals(hi.positions, hi.faces, weld=True)).astype(np.float32)
    low_diag = bbox_diagonal(model.positions)
    both = np.concatenate([model.positions.min(0)[None], model.positions.max(0)[None],
                           hi.positions.min(0)[None], hi.positions.max(0)[None]])
    offset = OFFSET * bbox_diagonal(both)
    high_diag = bbox_diagonal(hi.positions)
    front = params.max_front if params.max_front is not None else DEFAULT_REACH * low_diag
    rear = params.max_rear if params.max_rear is not None else DEFAULT_REACH * low_diag
    cage_positions = _cage(cage, params.cage_offset, model, report)

    with report.timed("raster"):
        r = raster.rasterize(model.uvs, model.faces, width, height_px)
    cov = r.coverage
    texel = np.flatnonzero(cov.ravel())
    if not len(texel):
        raise BakeError(f"{low}: no triangle covers a texel of the {width}x{height_px} map",
                        hint="check the low mesh's UVs (they should lie in the unit square)")
    _check_budget(len(texel), per_texel, limit)
    with report.timed("samples"):
        fc = model.faces
        p = raster.interpolate(r, model.positions.astype(np.float32)[fc]).reshape(-1, 3)[texel]
        n = unit_vectors(raster.interpolate(r, np.asarray(model.normals, np.float32)[fc])
                         .reshape(-1, 3)[texel], min_length=transfer.RAY_MIN_LENGTH)
        c = None
        if cage_positions is not None:
            c = raster.interpolate(r, cage_positions.astype(np.float32)[fc])
            c = c.reshape(-1, 3)[texel]
    with report.timed("build scene"):
        scene = RayScene(hi.positions, hi.faces)
    rays = progress.current().task("transfer rays", len(texel) * (per_texel - 1))
    with report.timed("projection"):
        proj = transfer.project(scene, high_normals, p, n, front=front, rear=rear,
                                offset=offset, cage=c,
                                ignore_backfaces=params.ignore_backfaces)
    rays.advance(len(texel))
    hit = proj.hits.hit
    misses = int((~hit).sum())
    report.counts.update({"covered_texels": len(texel), "missed_texels": misses,
                          "backfaces_passed": proj.passed})
    report.figures["miss_rate"] = misses / float(len(texel))
    report.figures["start_hit_fraction"] = float((hit & (np.abs(proj.distance) <= offset))
                                                 .mean())
    if misses == len(texel):
        raise BakeError(f"no ray from {low} met {high}: every texel missed",
                        hint=f"do the meshes overlap? raise {named('max_front')} / "
                             f"{named('max_rear')} (now {front:.4g} / {rear:.4g} mesh units) "
                             "or give a cage")
    if report.figures["miss_rate"] > MISS_WARNING:
        report.warnings.append(f"{misses} of {len(texel)} texels ({report.figures['miss_rate']:.1%}"
                               ") found no high surface within the ray distances: filled by "
                               f"rule; raise {named('max_front')} / {named('max_rear')} or "
                               "give a cage")
    n_high = unit_vectors(scene.interpolate(proj.hits, high_normals),
                          min_length=transfer.RAY_MIN_LENGTH)
    n_high[~hit] = n[~hit]
    values: dict = {}
    with report.timed("hemisphere"):
        if "ao" in maps or "bent-normal" in maps:
            dist = params.ao_distance if params.ao_distance is not None else \
                DEFAULT_AO_DISTANCE * high_diag
            hemi = _hemisphere(scene, proj, n_high, texel, hit, rays=ao_rays, distance=dist,
                               offset=offset, seed=seed, inward=False, on_rays=rays.advance)
            rays.advance((len(texel) - int(hit.sum())) * ao_rays)   # misses cast none
            vis = np.ones(len(texel), np.float32)
            vis[hit] = hemi.open
            stderr = np.sqrt(np.maximum(vis * (1 - vis), 0.0) / ao_rays)
            report.figures.update({"ao_mean": float(vis.mean()),
                                   "ao_stderr_mean": float(stderr[hit].mean()),
                                   "ao_stderr_max": float(stderr[hit].max()),
                                   "ao_self_hit_fraction": hemi.self_hit_fraction})
            report.settings["ao_distance"] = dist
            values["ao"] = vis[:, None]
            bent = n_high.copy()
            bent[hit] = hemi.bent
            values["bent-normal"] = bent
        if "thickness" in maps:
            dist = params.thickness_distance if params.thickness_distance is not None else \
                DEFAULT_THICKNESS_DISTANCE * high_diag
            hemi = _hemisphere(scene, proj, n_high, texel, hit, rays=thickness_rays,
                               distance=dist, offset=offset, seed=seed + 7, inward=True,
                               on_rays=rays.advance)
            rays.advance((len(texel) - int(hit.sum())) * thickness_rays)
            th = np.full(len(texel), dist, np.float32)
            th[hit] = hemi.mean_distance
            report.figures.update({"thickness_min": float(th[hit].min()),
                                   "thickness_max": float(th[hit].max()),
                                   "thickness_self_hit_fraction": hemi.self_hit_fraction})
            report.settings["thickness_distance"] = dist
            values["thickness"] = (th / dist)[:, None]
    rays.close()
    if "curvature" in maps:
        with report.timed("curvature"):
            k_vertex = transfer.vertex_curvature(hi.positions, hi.faces, high_normals,
                                                 weld_by_position(hi.positions))
            k = scene.interpolate(proj.hits, k_vertex[:, None])[:, 0]
            k[~hit] = 0.0
            values["curvature"] = k[:, None]
            report.figures.update({"curvature_min": float(k[hit].min()),
                                   "curvature_max": float(k[hit].max())})
    colour_tag = "data"
    if "texture" in maps:
        with report.timed("texture"):
            values["texture"], colour_tag = _carried_texture(texture, hi, high, scene, proj,
                                                                 report)
    values["object-normal"] = n_high
    values["normal"] = n_high
    values["height"] = proj.distance[:, None]
    pos = proj.position.copy()
    pos[~hit] = p[~hit]
    values["position"] = pos
    dmin, dmax = float(proj.distance[hit].min()), float(proj.distance[hit].max())
    report.figures.update({"height_min": dmin, "height_max": dmax})

    with report.timed("seams"):
        _seam_figures(report, model, width, height_px, texel, n_high, hit,
                      params.seam_threshold)
    tbn = objectspace.texel_frames(r, frames, params.bitangent) if frames is not None else None
    ranges = {"height": max(front, rear) if c is None else float(np.abs(proj.distance).max()
                                                                  or 1.0),
              "curvature": params.curvature_range or (float(np.abs(values["curvature"]).max())
                                               if "curvature" in values else 1.0) or 1.0}
    lo, hi_box = hi.positions.min(0).astype(np.float32), hi.positions.max(0).astype(np.float32)
    for name, path in maps.items():
        with report.timed(f"write {name}"):
            _write_map(report, name, path, values[name], texel, cov, tbn, params, axes=axes,
                       ranges=ranges, box=(lo, hi_box), colour_tag=colour_tag)
    report.settings.update({
        "size": f"{width}x{height_px}", "maps": ",".join(maps), "max_front": front,
        "max_rear": rear,
        "cage": "mesh" if cage else ("offset" if params.cage_offset else "none"),
        "ray_offset": offset, "height_range": ranges["height"]})
    if "curvature" in maps:
        report.settings["curvature_range"] = ranges["curvature"]
    if "position" in maps:
        report.settings["position_box"] = [lo.tolist(), hi_box.tolist()]
    report.figures["coverage"] = len(texel) / float(width * height_px)
    report.counts["rays"] = scene.rays
    ray_time = sum(report.timings.get(k, 0.0) for k in ("projection", "hemisphere"))
    if ray_time > 0:
        report.figures["rays_per_second"] = scene.rays / ray_time
    return report


def _check_area(mesh, path) -> None:
    """Refuse a mesh none of whose triangles has an area (every one degenerate by
    :data:`bakery.ops.meshgeom.TOL`, relative to the mesh's size: a mesh whose vertices
    all lie at one point, or on one line)."""
    from bakery.ops.meshgeom import face_normals_and_areas

    normals, _ = face_normals_and_areas(np.asarray(mesh.positions, np.float64), mesh.faces)
    if not normals.any():
        raise InputError(f"{path}: none of its {mesh.n_faces:,} triangles has an area "
                         "(its vertices lie at one point or on one line)",
                         hint="check the file (its scale, its export) and give a mesh with "
                              "a surface")


def _check_budget(texels: int, per_texel: int, limit: int, at_least: bool = False) -> None:
    """Refuse a bake of ``texels`` covered texels (``at_least``: a lower bound of them) at
    ``per_texel`` rays each beyond ``limit`` rays (:func:`max_rays`)."""
    planned = texels * per_texel
    if planned > limit:
        many = "at least" if at_least else "about"
        raise BakeError(f"this bake would cast {many} {planned:,} rays ({many} {texels:,} "
                        "texels), "
                        f"more than the limit of {limit:,} (hours of work)",
                        hint=f"lower {named('ao_rays')} / {named('thickness_rays')} or "
                             f"{named('size')}, or raise the limit with BAKERY_MAX_RAYS")


def _cage(cage, cage_offset, model, report: Report):
    """Cage positions per low vertex: a cage mesh of the low mesh's topology, or the low mesh
    pushed out along its welded normals by ``cage_offset``; None without a cage."""
    from bakery.ops.meshgeom import vertex_normals

    if cage is not None:
        mesh = load_mesh(cage, Report("cage"))
        report.inputs.append(str(cage))
        if mesh.n_vertices != model.n_vertices or mesh.n_faces != model.n_faces or \
                not np.array_equal(mesh.faces, model.faces):
            raise InputError(f"the cage {cage} does not have the low mesh's topology "
                             f"({mesh.n_vertices} vertices / {mesh.n_faces} faces against "
                             f"{model.n_vertices} / {model.n_faces}, faces in the same order)",
                             hint="export the cage from the low mesh with only its vertices "
                                  f"moved, or use {named('cage_offset')}")
        return mesh.positions
    if cage_offset:
        welded = vertex_normals(model.positions, model.faces, weld=True)
        return model.positions + welded * cage_offset
    return None


def _hemisphere(scene, proj, n_high, texel, hit, *, rays, distance, offset, seed, inward,
                on_rays):
    """AO (outward) or thickness (inward) rays from the hits; ``on_rays(k)`` as ``k`` are
    cast."""
    from bakery.ops import transfer

    tri = proj.hits.triangle[hit]
    geo = transfer.face_normals(scene.positions, scene.faces)[tri]
    shading = n_high[hit]
    geo = np.where((np.einsum("ij,ij->i", geo, shading) < 0)[:, None], -geo, geo)
    if inward:
        shading, geo = -shading, -geo
    return transfer.hemisphere(scene, proj.position[hit], shading, geo, texel[hit],
                               rays=rays, distance=distance, offset=offset, seed=seed,
                               measure="distance" if inward else "occlusion",
                               on_rays=on_rays)


def _seam_figures(report, model, width, height, texel, n_high, hit, threshold) -> None:
    """Texel pairs across the low mesh's UV seams whose object-space normals differ by more
    than ``threshold`` degrees."""
    from bakery.ops.meshgeom import weld_by_position
    from bakery.ops.transfer import seam_samples

    pairs, _ = seam_samples(model.uvs, model.faces, weld_by_position(model.positions), width,
                            height)
    if not len(pairs):
        report.counts.update({"seam_pairs": 0, "seam_disagreeing": 0})
        report.figures["seam_disagree_fraction"] = 0.0
        return
    where = np.full(width * height, -1, np.int64)
    where[texel] = np.arange(len(texel))
    a, b = where[pairs[:, 0]], where[pairs[:, 1]]
    ok = (a >= 0) & (b >= 0)
    a, b = a[ok], b[ok]
    ok = hit[a] & hit[b]
    a, b = a[ok], b[ok]
    cos = np.clip(np.einsum("ij,ij->i", n_high[a], n_high[b]), -1.0, 1.0)
    bad = int((np.degrees(np.arccos(cos)) > threshold).sum())
    report.counts.update({"seam_pairs": len(a), "seam_disagreeing": bad})
    report.figures["seam_disagree_fraction"] = bad / max(len(a), 1)
    report.settings["seam_threshold_deg"] = threshold


def _image(values: np.ndarray, texel: np.ndarray, shape, background) -> np.ndarray:
    img = np.empty((shape[0] * shape[1], values.shape[1]), np.float32)
    img[:] = background
    img[texel] = values
    return img.reshape(shape[0], shape[1], values.shape[1])


def _write_map(report: Report, name: str, path: Path, vals: np.ndarray, texel, cov, tbn,
               params, *, axes, ranges, box, colour_tag: str = "data") -> None:
    from bakery.ops import objectspace
    from bakery.ops.padding import pad
    from bakery.ops.quantise import quantise_unsigned

    shape = cov.shape
    depth, compression, padding = params.depth, params.compression, params.padding
    d = images.resolve_depth(path, depth if _depth_fits(path, depth) else None)
    integer = d in ("uint8", "uint16")
    if TRANSFER_MAPS[name] in ("normal", "object-normal"):
        img = _image(vals, texel, shape, (0.0, 0.0, 1.0))
        if name == "object-normal":
            img = objectspace.swizzle(img, axes)
        else:
            t, b, n = tbn
            img = objectspace.object_to_tangent(img, t, b, n, cov)
            if params.green == "directx":
                img[..., 1] *= -1
        img, filled = pad(img, cov, padding)
        img[~filled] = (0.0, 0.0, 1.0) if name != "object-normal" else 0.0
        data = quantise_unsigned(img, d) if integer else img   # the stored integers
        report.add_write(images.write_image(path, data, depth=d, compression=compression,
                                            alpha=False))
        del data
        err = written_normal_error(path, img, depth=d, compression=compression, mask=filled)
        sub = Report(name)
        normal_error_figures(sub, [err], path, params.allow_lossy)
        report.figures.update({f"{name}_{k}": v for k, v in sub.figures.items()})
        report.warnings.extend(sub.warnings)
        return
    img = _image(vals, texel, shape, 0.0)
    img, filled = pad(img, cov, padding)
    img[~filled] = 0.0
    if integer:
        if name == "height":
            img = 0.5 + 0.5 * img / ranges["height"]
        elif name == "curvature":
            img = 0.5 + 0.5 * img / ranges["curvature"]
        elif name == "position":
            lo, hi = box
            img = (img - lo) / np.maximum(hi - lo, 1e-30)
            img[~filled] = 0.0
        img = np.clip(img, 0.0, 1.0)
    report.add_write(images.write_image(
        path, img, depth=d, compression=compression,
        colorspace=colour_tag if name == "texture" else "data",
        alpha=name == "texture" and img.shape[-1] in (2, 4)))
    report.figures[f"{name}_value_error_max"] = stored_value_error(path, img, filled, d,
                                                                   compression)


def _carried_texture(texture, hi, hi_path, scene, proj, report: Report):
    """The ``texture`` (on the high mesh's UVs) at each hit, bilinear and tiling, its values
    as stored (an sRGB texture stays sRGB-encoded, and its output is tagged so); 0 where a
    ray missed. Returns (values, colour tag)."""
    from bakery.ops.sampling import bilinear_uv

    if hi.uvs is None and hi.counts.get("uv_sets_dropped_nonfinite"):
        raise InputError(f"the high mesh's UVs hold NaN or infinite coordinates: {texture} "
                         "cannot be carried over", where=hi_path,
                         hint="fix the high mesh's UVs in the authoring tool")
    if hi.uvs is None:
        raise InputError(f"the high mesh has no UVs: {texture} cannot be carried over",
                         hint="give a high mesh with UVs (the texture's), or leave the "
                              "texture map out")
    pixels, info = images.read_image(texture)
    report.inputs.append(str(texture))
    if not np.isfinite(pixels).all():
        bad = int((~np.isfinite(pixels)).sum())
        report.counts["texture_nonfinite_zeroed"] = bad
        pixels = np.nan_to_num(pixels, nan=0.0, posinf=0.0, neginf=0.0)
    uv = scene.interpolate(proj.hits, hi.uvs.astype(np.float32))
    vals = bilinear_uv(pixels, uv[:, 0], uv[:, 1], "wrap").astype(np.float32)
    vals[~proj.hits.hit] = 0.0
    report.settings["texture_channels"] = pixels.shape[-1]
    srgb = getattr(info, "colorspace", "").lower().startswith("srgb")
    return vals, ("srgb" if srgb else "data")


def _depth_fits(path: Path, depth) -> bool:
    from bakery.values import check_depth_for

    return depth is None or check_depth_for(depth, path) is None
