"""``bakery transfer``: maps baked from a high mesh onto a low mesh's UVs (files to files).

The rays, their rules and what each map means: :mod:`bakery.ops.transfer`. Every map
shares one projection; AO and bent normals share their hemisphere rays.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bakery import progress
from bakery.bakes.common import load_kernels, load_mesh
from bakery.bakes.figures import normal_error_figures, stored_value_error, written_normal_error
from bakery.bakes.mips import write_map_chain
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
#: Default ``cavity_scale``, as a fraction of the high mesh's diagonal.
DEFAULT_CAVITY_SCALE = 0.01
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
    low surface point) and counted. Charts are padded by ``padding`` texels (``margin_mode``
    extend: nearest covered texel; adjacent: beside a UV seam, the chart across it,
    :mod:`bakery.ops.seams`); the rest of the background is flat (normal maps), 0
    (others).

    With ``samples`` N > 1 each texel is sampled at the N cell centres of a sqrt(N) x
    sqrt(N) grid over its square (:func:`subsample_offsets`), each sub-sample rasterised
    at its own UV position (one outside every triangle does not count), cast and shaded
    on its own (hemisphere patterns seeded by ``texel N + k``); the texel's value is the
    box filter of its covered sub-samples that hit: normals (tangent-space ones each
    through its own sub-sample's frame) summed and renormalised, data averaged. A texel
    none of whose sub-samples hits, or that only the conservative rule covers, takes its
    centre sample (the one-sample bake's value). The sub-samples are cast one grid cell
    at a time over the whole map, so memory holds one set of samples and the sums.

    Refused before any ray: a low UV set with NaN or infinite coordinates and a mesh with
    no triangle of any area (:class:`InputError`, naming the file); a bake of more than
    :func:`max_rays` rays (:class:`BakeError`), checked before the raster is built.
    Distances are in mesh units; every tolerance is relative to the meshes' size, so the
    maps do not depend on it (:mod:`bakery.ops.raycast`).

    With ``udim_tiles`` every map file holds ``<UDIM>`` and is written once per tile, each
    the bake above of the triangles in that tile (:func:`_bake_udim`).
    """
    from bakery.bakes.common import mesh_with_uvs
    from bakery.ops.meshgeom import vertex_normals

    maps = _wanted(output, params)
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
    if params.udim_tiles is None:
        return _bake_maps(params, maps, model, frames, report, low=low, high=high, cage=cage,
                          texture=texture)
    return _bake_udim(params, maps, model, frames, report, low=low, high=high, cage=cage,
                      texture=texture)


def _bake_udim(params, maps: dict, model, frames, report: Report, *, low, high, cage,
               texture) -> Report:
    """One bake per UDIM tile (:func:`~bakery.bakes.common.udim_faces`): the tile's
    triangles, their UVs shifted by minus the tile's corner, each map to its file with the
    tile number for ``<UDIM>``. The cage is made once from the whole low mesh, the high
    mesh loaded once, and the default distances are the whole low mesh's. ``report``
    gathers every tile's outputs
    and warnings (each warning named by its tile), the counts summed, and each tile's
    settings and figures under ``tile_NNNN``."""
    from bakery.bakes.common import add_tile_report, tile_report, udim_parts
    from bakery.ops.groups import parse_match
    from bakery.values import udim_path

    parts = udim_parts(params, model, frames, low)
    cage_positions = _cage(cage, params.cage_offset, params.cage_normals or "averaged", model,
                           report)
    _write_cage(params, model, cage_positions, report)
    shared = {"low": model}          # the high mesh loaded once, distances from every tile
    if parse_match(params.match) is not None:
        shared["taken_high"] = set()    # the high parts some tile's groups take
    for tile, keep, part, part_frames in parts:
        one = tile_report(report, params, "transfer")
        tile_cage = None
        if cage_positions is not None:      # the vertices of the tile's triangles, in order
            used = np.zeros(model.n_vertices, bool)
            used[model.faces[keep].ravel()] = True
            tile_cage = cage_positions[used]
        _bake_maps(params, {m: udim_path(p, tile) for m, p in maps.items()}, part,
                   part_frames, one, low=low, high=high, cage=cage, texture=texture,
                   cage_positions=tile_cage, shared=shared)
        add_tile_report(report, one, tile)
    if "taken_high" in shared:
        hi = shared["high"].mesh
        _unmatched_high_warning(report, high, _untaken_high(hi, shared["taken_high"]))
    report.settings["udim_tiles"] = ",".join(str(part[0]) for part in parts)
    return report


_OWN_CAGE = object()


def _write_cage(params, model, cage_positions, report: Report) -> None:
    """Write the cage (per vertex of ``model``) to ``cage_out`` when it is given."""
    if params.cage_out:
        from bakery.io.meshes import Mesh, save_mesh

        report.outputs.append(save_mesh(params.cage_out, Mesh(
            np.asarray(cage_positions, np.float64), model.faces, model.uvs, None, "cage")))


def _bake_maps(params, maps: dict, model, frames, report: Report, *, low, high, cage,
               texture, cage_positions=_OWN_CAGE, shared: dict | None = None) -> Report:
    """:func:`bake_transfer`'s bake of ``maps`` (map name -> file) onto the UVs of
    ``model`` (the low mesh, its ``frames``), into ``report``; ``cage_positions`` (per
    vertex of ``model``, or None) in place of the cage made from ``model``. ``shared``
    holds what the bakes of one mesh's UDIM tiles share: the high mesh (``high``, a
    :class:`_High`, loaded by the first bake) and the whole low mesh (``low``, whose size
    sets the default distances; else ``model``'s)."""
    from bakery.ops import raster, transfer
    from bakery.ops.meshgeom import bbox_diagonal
    from bakery.values import parse_axes

    shared = {} if shared is None else shared

    axes = parse_axes(params.axes)
    ao_rays, thickness_rays = params.ao_rays, params.thickness_rays
    n_sub = params.samples
    limit = max_rays()
    width = height_px = params.size
    load_kernels(report, raster, transfer)
    per_texel = (2 + (ao_rays if ("ao" in maps or "bent-normal" in maps) else 0)
                 + (thickness_rays if "thickness" in maps else 0))
    with report.timed("budget count"):
        if width * height_px * per_texel * n_sub > limit:
            # the limit could be passed: checked first from a lower bound of the covered
            # texels (instant)
            _check_budget(raster.covered_lower_bound(model.uvs, model.faces, width, height_px),
                          per_texel, limit, at_least=True, samples=n_sub)
        # the covered texels, counted a band of rows at a time (no raster held): the budget
        # and the progress's total
        covered = raster.covered_count(model.uvs, model.faces, width, height_px)
    _check_budget(covered, per_texel, limit, samples=n_sub)
    if not covered:
        raise BakeError(f"{low}: no triangle covers a texel of the {width}x{height_px} map",
                        hint="check the low mesh's UVs (they should lie in the unit square)")
    if shared.get("high") is None:
        shared["high"] = _load_high(params, maps, high, texture, report)
    h = shared["high"]
    hi, high_normals = h.mesh, h.normals
    report.settings.update({"high_vertices": hi.n_vertices, "high_faces": hi.n_faces,
                            "vertices": model.n_vertices, "faces": model.n_faces})
    # distances from the whole low mesh (every UDIM tile casts as far)
    whole = shared.get("low", model)
    low_diag = bbox_diagonal(whole.positions)
    both = np.concatenate([whole.positions.min(0)[None], whole.positions.max(0)[None],
                           hi.positions.min(0)[None], hi.positions.max(0)[None]])
    offset = OFFSET * bbox_diagonal(both)
    high_diag = bbox_diagonal(hi.positions)
    front = params.max_front if params.max_front is not None else DEFAULT_REACH * low_diag
    rear = params.max_rear if params.max_rear is not None else DEFAULT_REACH * low_diag
    cage_normals = params.cage_normals or "averaged"
    if cage_positions is _OWN_CAGE:
        cage_positions = _cage(cage, params.cage_offset, cage_normals, model, report)
        _write_cage(params, model, cage_positions, report)

    face_group, group_sets = _match_groups(params.match, model, hi, low, high)
    if face_group is not None:
        _check_some_group(model, hi, face_group, low, high)
    margins = _seam_margins(report, params, model, (height_px, width))
    scene = h.whole_scene(report) if face_group is None else None
    rays = progress.current().task("transfer rays", covered * (per_texel - 1) * n_sub)
    ctx = _Bake(
        params=params, maps=maps, model=model, frames=frames, scene=scene,
        high_normals=high_normals, hi=hi, cage=cage_positions, front=front, rear=rear,
        offset=offset,
        ao_distance=(params.ao_distance if params.ao_distance is not None
                     else DEFAULT_AO_DISTANCE * high_diag),
        thickness_distance=(params.thickness_distance if params.thickness_distance is not None
                            else DEFAULT_THICKNESS_DISTANCE * high_diag),
        rays=rays, report=report)
    ctx.cavity_scale = h.settings.get("cavity_scale", 0.0)
    ctx.curvature, ctx.texture, ctx.face_colour = h.curvature, h.texture, h.face_colour
    colour_tag = h.colour_tag
    report.settings.update(h.settings)
    if "vertex-color" in maps:
        ctx.vertex_colour = hi.colours
    if face_group is not None:
        with report.timed("build scene"):
            ctx.face_group = face_group
            by_part = np.argsort(hi.triangle_part, kind="stable")
            starts = np.searchsorted(hi.triangle_part[by_part], np.arange(len(hi.parts) + 1))
            ctx.groups = [_group_context(ctx, hi, np.sort(np.concatenate(
                [by_part[starts[j]:starts[j + 1]] for j in s]))) for s in group_sets]
    scenes = [scene] if face_group is None else [g.scene for g in ctx.groups]
    with report.timed("seams"):
        seams = _SeamPairs.of(model, width, height_px)
    t = _Totals.empty(len(model.parts) if face_group is not None else 0)
    maps_out: dict = {}
    cov = np.zeros((height_px, width), bool)
    for band in _bands(width, height_px):
        _bake_band(ctx, band, width, height_px, n_sub, t, maps_out, cov, seams)
    rays.close()
    if not t.texels:                 # every covered texel on a part no high part matched
        raise BakeError(f"{low}: the matched low parts cover no texel of the "
                        f"{width}x{height_px} map",
                        hint="check their UVs (they should lie in the unit square)")
    if face_group is not None:
        _group_report(report, params.match, model, hi, face_group, group_sets, t, low, high,
                      shared.get("taken_high"))
    report.counts.update({"covered_texels": t.texels, "missed_texels": t.texels - t.hits,
                          "missed_samples": t.stats["missed"],
                          "backfaces_passed": t.stats["passed"]})
    report.figures["miss_rate"] = t.stats["missed"] / float(max(t.stats["samples"], 1))
    report.figures["start_hit_fraction"] = (t.stats["start_hits"]
                                            / float(max(t.stats["samples"], 1)))
    if not t.hits:
        raise BakeError(f"no ray from {low} met {high}: every texel missed",
                        hint=f"do the meshes overlap? raise {named('max_front')} / "
                             f"{named('max_rear')} (now {front:.4g} / {rear:.4g} mesh units) "
                             "or give a cage")
    if report.figures["miss_rate"] > MISS_WARNING:
        what = "texels" if n_sub == 1 else "texel sub-samples"
        report.warnings.append(f"{t.stats['missed']} of {t.stats['samples']} {what} "
                               f"({report.figures['miss_rate']:.1%}) found no high surface "
                               "within the ray distances: filled by rule; raise "
                               f"{named('max_front')} / {named('max_rear')} or give a cage")
    if t.ao_sum is not None:
        report.figures.update({"ao_mean": t.ao_sum / t.texels,
                               "ao_stderr_mean": t.stderr_sum / t.hits,
                               "ao_stderr_max": t.stderr_max,
                               "ao_self_hit_fraction": t.self_hit("ao_self_hit")})
        report.settings["ao_distance"] = ctx.ao_distance
    if "thickness" in t.low_high:
        lo_th, hi_th = t.low_high["thickness"]
        report.figures.update({"thickness_min": lo_th, "thickness_max": hi_th,
                               "thickness_self_hit_fraction": t.self_hit("thickness_self_hit")})
        report.settings["thickness_distance"] = ctx.thickness_distance
    if "curvature" in t.low_high:
        report.figures.update(dict(zip(("curvature_min", "curvature_max"),
                                       t.low_high["curvature"], strict=True)))
    report.figures.update(dict(zip(("height_min", "height_max"), t.low_high["height"],
                                   strict=True)))
    if "ray-fail" in maps:
        for code, name in zip(transfer.RAY_FAILURES, ("missed", "beyond_reach", "backface"),
                              strict=True):
            report.counts[f"ray_fail_{name}_texels"] = int(t.fail_counts[code])
    if n_sub > 1:
        _edge_figures(report, ctx.maps, t)
    with report.timed("seams"):
        seams.figures(report, params.seam_threshold)
    ranges = {"height": max(front, rear) if cage_positions is None else (
                  t.abs_max.get("height", 0.0) or 1.0),
              "curvature": params.curvature_range or t.abs_max.get("curvature", 0.0) or 1.0}
    lo, hi_box = hi.positions.min(0).astype(np.float32), hi.positions.max(0).astype(np.float32)
    for name, path in maps.items():
        with report.timed(f"write {name}"):
            _write_map(report, name, path, maps_out.pop(name), cov, params, axes=axes,
                       ranges=ranges, box=(lo, hi_box), colour_tag=colour_tag, margins=margins)
    report.settings.update({
        "size": f"{width}x{height_px}", "maps": ",".join(maps), "max_front": front,
        "max_rear": rear,
        "cage": "mesh" if cage else ("offset" if params.cage_offset else "none"),
        "ray_offset": offset, "height_range": ranges["height"], "samples": n_sub})
    if cage_positions is not None and cage is None:
        report.settings["cage_normals"] = cage_normals
    if n_sub > 1:
        report.settings["sample_filter"] = "box"
    if "curvature" in maps:
        report.settings["curvature_range"] = ranges["curvature"]
    if "position" in maps:
        report.settings["position_box"] = [lo.tolist(), hi_box.tolist()]
    report.figures["coverage"] = t.texels / float(width * height_px)
    report.counts["rays"] = sum(s.rays for s in scenes)
    ray_time = sum(report.timings.get(k, 0.0) for k in ("projection", "hemisphere"))
    if ray_time > 0:
        report.figures["rays_per_second"] = report.counts["rays"] / ray_time
    return report


#: Texels per band of a transfer bake: the map is rasterised, cast, shaded and stored a band
#: of rows at a time, so a bake holds its maps' images and one band's samples (some 200
#: bytes a texel), whatever the map's size.
TILE_TEXELS = 1 << 20


def _bands(width: int, height: int) -> list[range]:
    """The row bands of a ``width x height`` map a bake works in: :data:`TILE_TEXELS` texels
    each (whole rows, one at least), top to bottom."""
    rows = max(1, TILE_TEXELS // max(width, 1))
    return [range(r0, min(height, r0 + rows)) for r0 in range(0, height, rows)]


@dataclass
class _Totals:
    """What a bake sums over its bands for the report: texel and hit counts, the sample
    counts of :func:`_bake_samples`, running sums, extremes and per-part texel counts."""

    texels: int
    hits: int
    stats: dict
    self_hits: dict
    fail_counts: dict
    low_high: dict
    abs_max: dict
    ao_sum: float | None
    stderr_sum: float
    stderr_max: float
    texels_of: np.ndarray
    ungrouped: int
    edge: dict

    @classmethod
    def empty(cls, parts: int) -> _Totals:
        return cls(0, 0, {"samples": 0, "missed": 0, "passed": 0, "start_hits": 0}, {}, {},
                   {}, {}, None, 0.0, 0.0, np.zeros(parts, np.int64), 0,
                   {"texels": 0, "coverage": 0, "samples": 1, "changes": {}})

    def extremes(self, name: str, values: np.ndarray) -> None:
        """Fold the band's ``values`` (at its hits) into the map's min and max."""
        if values.size:
            lo, hi = float(values.min()), float(values.max())
            old = self.low_high.get(name, (lo, hi))
            self.low_high[name] = (min(old[0], lo), max(old[1], hi))

    def self_hit(self, key: str) -> float:
        """The fraction of hemisphere rays that met their own start, over every band,
        weighted by the band's hits."""
        found = self.self_hits.get(key, [])
        weight = sum(w for _, w in found)
        return sum(f * w for f, w in found) / max(weight, 1)


def _bake_band(ctx: _Bake, band: range, width: int, height: int, n_sub: int, t: _Totals,
               maps_out: dict, cov: np.ndarray, seams) -> None:
    """Bake the covered texels of the map rows ``band``: rasterise them (with a row either
    side for the neighbours supersampling looks at), cast and shade them, store each asked
    map's values in its image of ``maps_out`` (made on the first band that has texels,
    filled with the map's background), mark them in ``cov`` and fold the figures into
    ``t``. Each texel's arithmetic and hemisphere seed (its flat index in the map) are
    those of the whole map's bake, so the band does not change a byte."""
    from bakery.ops import raster, transfer

    report, model = ctx.report, ctx.model
    top, bottom = max(0, band.start - 1), min(height, band.stop + 1)
    with report.timed("raster"):
        r = raster.rasterize(model.uvs, model.faces, width, height, rows=range(top, bottom))
    inner = r.coverage
    inner[:band.start - top] = False
    inner[band.stop - top:] = False
    local = np.flatnonzero(inner.ravel())
    del inner
    if ctx.face_group is not None:
        tri = r.triangle.ravel()[local]
        ingroup = ctx.face_group[tri] >= 0
        t.texels_of += np.bincount(model.triangle_part[tri], minlength=len(t.texels_of))
        t.ungrouped += int((~ingroup).sum())
        local = local[ingroup]
    if not len(local):
        return
    base = top * width
    texel = local + base
    if n_sub == 1:
        one = _bake_samples(ctx, r, local, texel)
        values, hit, codes, used, stats = (one.values, one.hit, one.codes,
                                           one.hit.astype(np.int32), one.stats)
    else:
        values, hit, codes, used, stats = _supersample(ctx, r, local, n_sub, base, t.edge)
    del r
    cov.ravel()[texel] = True
    hits = int(hit.sum())
    t.texels += len(texel)
    t.hits += hits
    for key in t.stats:
        t.stats[key] += stats[key]
    for key in ("ao_self_hit", "thickness_self_hit"):
        if key in stats:
            t.self_hits.setdefault(key, []).append((stats[key], hits))
    if "ao" in values:
        vis = values["ao"][:, 0]
        stderr = np.sqrt(np.maximum(vis * (1 - vis), 0.0)
                         / (ctx.params.ao_rays * np.maximum(used, 1)))
        t.ao_sum = (t.ao_sum or 0.0) + float(vis.sum(dtype=np.float64))
        if hits:
            t.stderr_sum += float(stderr[hit].sum(dtype=np.float64))
            t.stderr_max = max(t.stderr_max, float(stderr[hit].max()))
    if "thickness" in values:
        t.extremes("thickness", (values["thickness"][:, 0]
                                 * np.float32(ctx.thickness_distance))[hit])
    for name in ("curvature", "height"):
        if name in values:
            t.extremes(name, values[name][hit, 0])
            t.abs_max[name] = max(t.abs_max.get(name, 0.0),
                                  float(np.abs(values[name]).max()))
    if codes is not None:
        for code in transfer.RAY_FAILURES:
            t.fail_counts[code] = t.fail_counts.get(code, 0) + int((codes == code).sum())
        values["ray-fail"] = (codes.astype(np.float32)
                              / np.float32(transfer.RAY_FAIL_SCALE))[:, None]
    seams.take(texel, values["object-normal"], hit)
    for name in ctx.maps:
        vals = values[name]
        if name not in maps_out:
            maps_out[name] = _background(name, height, width, vals.shape[1])
        maps_out[name].reshape(-1, vals.shape[1])[texel] = vals


def _background(name: str, height: int, width: int, channels: int) -> np.ndarray:
    """The image of map ``name`` before any texel is baked: ``(height, width, channels)``
    float32 of its background (normal maps flat (0, 0, 1), the ray-fail map the background
    code, the rest 0)."""
    from bakery.ops.transfer import RAY_BACKGROUND, RAY_FAIL_SCALE

    img = np.empty((height, width, channels), np.float32)
    if TRANSFER_MAPS[name] in ("normal", "object-normal"):
        img[:] = (0.0, 0.0, 1.0)
    elif name == "ray-fail":
        img[:] = RAY_BACKGROUND / RAY_FAIL_SCALE
    else:
        img[:] = 0.0
    return img


@dataclass
class _High:
    """The high mesh of a bake and what every bake onto it shares (the UDIM tiles of a low
    mesh load it once): its unit vertex normals (the file's, else welded, float32), vertex
    curvature (curvature and cavity maps), carried texture and its tag, id colours, the
    report settings they bring, and its ray scene (built on first use)."""

    mesh: object
    normals: np.ndarray
    curvature: np.ndarray | None
    texture: np.ndarray | None
    colour_tag: str
    face_colour: np.ndarray | None
    settings: dict
    scene: object = None

    def whole_scene(self, report: Report):
        """The ray scene of the whole high mesh."""
        if self.scene is None:
            from bakery.ops.raycast import RayScene

            with report.timed("build scene"):
                self.scene = RayScene(self.mesh.positions, self.mesh.faces)
        return self.scene


def _load_high(params, maps: dict, high, texture, report: Report) -> _High:
    """Load the ``high`` mesh and what ``maps`` need of it (:class:`_High`); a mesh with no
    area, or without colours for the vertex-color map, is refused (:class:`InputError`)."""
    from bakery.ops import transfer
    from bakery.ops.meshgeom import bbox_diagonal, vertex_normals, weld_by_position

    hi = load_mesh(high, report)
    _check_area(hi, high)
    if "vertex-color" in maps and hi.colours is None:
        raise InputError(f"{high} has no vertex colours: the vertex-color map has nothing "
                         "to carry over",
                         hint="give a high mesh with vertex colours (PLY red/green/blue), "
                              "or leave the vertex-color map out")
    with report.timed("high normals"):
        normals = (hi.normals if hi.normals is not None else
                   vertex_normals(hi.positions, hi.faces, weld=True)).astype(np.float32)
    own = Report("high")            # the settings every bake onto this mesh reports
    curvature = pixels = face_colour = None
    tag = "data"
    if "cavity" in maps:
        own.settings["cavity_scale"] = (params.cavity_scale if params.cavity_scale is not None
                                        else DEFAULT_CAVITY_SCALE * bbox_diagonal(hi.positions))
    if "curvature" in maps or "cavity" in maps:
        with report.timed("curvature"):
            curvature = transfer.vertex_curvature(hi.positions, hi.faces, normals,
                                                  weld_by_position(hi.positions))
    if "texture" in maps:
        pixels, tag = _load_texture(texture, hi, high, own)
    if "id" in maps:
        face_colour = _id_colours(hi, own, params.id_by, high)
    if "vertex-color" in maps:
        own.settings["vertex_colours"] = f"{hi.colour_source}, interpolated as linear"
    report.inputs.extend(own.inputs)
    report.counts.update(own.counts)
    return _High(hi, normals, curvature, pixels, tag, face_colour, own.settings)


def subsample_offsets(samples: int) -> list[tuple[float, float]]:
    """The sub-sample positions of a texel for ``samples`` N (a square): the cell centres of
    a sqrt(N) x sqrt(N) grid over the texel's square, as ``(dx, dy)`` pixels from its
    centre (x to the right, y down the image), row by row from the top left; ``[(0, 0)]``
    for N = 1. The same for every texel and every run."""
    k = round(samples ** 0.5)
    cells = [(i + 0.5) / k - 0.5 for i in range(k)]
    return [(dx, dy) for dy in cells for dx in cells]


@dataclass
class _Bake:
    """What every pass of sub-samples shares: the inputs and settings of one bake."""

    params: object
    maps: dict
    model: object
    frames: object
    scene: object
    high_normals: np.ndarray
    hi: object
    cage: np.ndarray | None
    front: float
    rear: float
    offset: float
    ao_distance: float
    thickness_distance: float
    rays: object
    report: Report
    curvature: np.ndarray | None = None
    texture: np.ndarray | None = None
    #: the id map: each high triangle's linear colour (:func:`bakery.ops.transfer.id_colour`)
    face_colour: np.ndarray | None = None
    #: the vertex-color map: the high mesh's vertex colours, linear ``(V, 3)``
    vertex_colour: np.ndarray | None = None
    #: the cavity map's scale (mesh units): cavity = clamp(0.5 + 0.5 scale k, 0, 1)
    cavity_scale: float = 0.0
    #: bake groups: each low triangle's group (-1: none) and each group's own context
    face_group: np.ndarray | None = None
    groups: list | None = None


@dataclass
class _Samples:
    """One value per sample of every map (``values``: name -> ``(M, C)`` float32, normal
    maps in their final space), whether its rays took a hit, its ray-fail code, and counts."""

    values: dict
    hit: np.ndarray
    codes: np.ndarray | None
    stats: dict


def _bake_samples(ctx: _Bake, r, flat: np.ndarray, index: np.ndarray) -> _Samples:
    """The samples of raster ``r`` at the flat texel indices ``flat`` (all covered by it):
    their projection, hemisphere rays (seeded by ``index``) and map values. With bake
    groups, each sample is cast against its low triangle's group only (every sample's
    triangle is in a group)."""
    at = _sample_inputs(ctx, r, flat, frames=ctx.groups is not None)
    if ctx.groups is None:
        return _bake_one(ctx, at, index)
    group = ctx.face_group[r.triangle.ravel()[flat]]
    m = len(flat)
    values: dict = {}
    hit = np.zeros(m, bool)
    codes = np.zeros(m, np.uint8) if "ray-fail" in ctx.maps else None
    stats = {"samples": 0, "missed": 0, "passed": 0, "start_hits": 0}
    self_hits: dict = {}
    order = np.argsort(group, kind="stable")
    bounds = np.searchsorted(group[order], np.arange(len(ctx.groups) + 1))
    for k, sub in enumerate(ctx.groups):
        sel = order[bounds[k]:bounds[k + 1]]
        if not len(sel):
            continue
        s = _bake_one(sub, {key: None if v is None or key == "r" else v[sel]
                            for key, v in at.items()}, index[sel])
        for name, vals in s.values.items():
            if name not in values:
                values[name] = np.zeros((m, vals.shape[1]), np.float32)
            values[name][sel] = vals
        hit[sel] = s.hit
        if codes is not None:
            codes[sel] = s.codes
        for key in stats:
            stats[key] += s.stats[key]
        for key in ("ao_self_hit", "thickness_self_hit"):
            if key in s.stats:
                self_hits.setdefault(key, []).append((s.stats[key], int(s.hit.sum())))
    for key, found in self_hits.items():
        weight = sum(w for _, w in found)
        stats[key] = sum(f * w for f, w in found) / max(weight, 1)
    return _Samples(values, hit, codes, stats)


def _sample_inputs(ctx: _Bake, r, flat: np.ndarray, frames: bool) -> dict:
    """The low surface at the samples of raster ``r`` at the flat texel indices ``flat``:
    point ``p``, unit normal ``n``, cage point ``c`` (None without a cage) and, for
    tangent-space maps with ``frames``, the frame ``t``, ``b``, ``nn`` (each ``(M, 3)``;
    else None: :func:`_bake_one` makes them from ``r`` and ``flat`` once the rays are
    cast, when less is held)."""
    from bakery.ops import raster, transfer
    from bakery.ops.vectors import unit_vectors

    report, model = ctx.report, ctx.model
    with report.timed("samples"):
        fc = model.faces
        p = raster.interpolate(r, model.positions.astype(np.float32)[fc]).reshape(-1, 3)[flat]
        n = unit_vectors(raster.interpolate(r, np.asarray(model.normals, np.float32)[fc])
                         .reshape(-1, 3)[flat], min_length=transfer.RAY_MIN_LENGTH)
        c = None
        if ctx.cage is not None:
            c = raster.interpolate(r, ctx.cage.astype(np.float32)[fc])
            c = c.reshape(-1, 3)[flat]
    at = {"p": p, "n": n, "c": c, "t": None, "b": None, "nn": None, "r": r, "flat": flat}
    if ctx.frames is not None and frames:
        at["t"], at["b"], at["nn"] = _texel_frames(ctx, r, flat)
    return at


def _texel_frames(ctx: _Bake, r, flat: np.ndarray):
    from bakery.ops import objectspace

    return objectspace.texel_frames_at(r, ctx.frames, flat, ctx.params.bitangent)


def _bake_one(ctx: _Bake, at: dict, index: np.ndarray) -> _Samples:
    """:func:`_bake_samples` against the one scene of ``ctx``, from the samples' low
    surface ``at`` (:func:`_sample_inputs`)."""
    from bakery.ops import objectspace, transfer
    from bakery.ops.vectors import unit_vectors

    report, maps, scene, params = ctx.report, ctx.maps, ctx.scene, ctx.params
    p, n, c = at["p"], at["n"], at["c"]
    m = len(p)
    with report.timed("projection"):
        proj = transfer.project(scene, ctx.high_normals, p, n, front=ctx.front, rear=ctx.rear,
                                offset=ctx.offset, cage=c,
                                ignore_backfaces=params.ignore_backfaces)
    ctx.rays.advance(m)
    hit = proj.hits.hit
    codes = None
    if "ray-fail" in maps:
        with report.timed("ray-fail"):
            codes = transfer.fail_codes(scene, ctx.high_normals, p, n, proj.hits,
                                        front=ctx.front, rear=ctx.rear, offset=ctx.offset,
                                        cage=c, ignore_backfaces=params.ignore_backfaces)
    stats = {"samples": m, "missed": int((~hit).sum()), "passed": proj.passed,
             "start_hits": int((hit & (np.abs(proj.distance) <= ctx.offset)).sum())}
    n_high = unit_vectors(scene.interpolate(proj.hits, ctx.high_normals),
                          min_length=transfer.RAY_MIN_LENGTH)
    n_high[~hit] = n[~hit]
    values: dict = {}
    hits = int(hit.sum())
    with report.timed("hemisphere"):
        if "ao" in maps or "bent-normal" in maps:
            vis = np.ones(m, np.float32)
            bent = n_high.copy()
            if hits:
                hemi = _hemisphere(scene, proj, n_high, index, hit, rays=params.ao_rays,
                                   distance=ctx.ao_distance, offset=ctx.offset,
                                   seed=params.seed, inward=False,
                                   on_rays=ctx.rays.advance)
                vis[hit] = hemi.open
                bent[hit] = hemi.bent
                stats["ao_self_hit"] = hemi.self_hit_fraction
            ctx.rays.advance((m - hits) * params.ao_rays)   # misses cast none
            values["ao"] = vis[:, None]
            values["bent-normal"] = bent
        if "thickness" in maps:
            dist = ctx.thickness_distance
            th = np.full(m, dist, np.float32)
            if hits:
                hemi = _hemisphere(scene, proj, n_high, index, hit,
                                   rays=params.thickness_rays, distance=dist,
                                   offset=ctx.offset, seed=params.seed + 7, inward=True,
                                   on_rays=ctx.rays.advance)
                th[hit] = hemi.mean_distance
                stats["thickness_self_hit"] = hemi.self_hit_fraction
            ctx.rays.advance((m - hits) * params.thickness_rays)
            values["thickness"] = (th / dist)[:, None]
    if ctx.curvature is not None:
        with report.timed("curvature"):
            k = scene.interpolate(proj.hits, ctx.curvature[:, None])[:, 0]
            k[~hit] = 0.0
            if "curvature" in maps:
                values["curvature"] = k[:, None]
            if "cavity" in maps:         # misses: k = 0, 0.5
                values["cavity"] = transfer.cavity(k, ctx.cavity_scale)[:, None]
    if ctx.texture is not None:
        with report.timed("texture"):
            values["texture"] = _carried_texture(ctx.texture, ctx.hi, scene, proj)
    if ctx.face_colour is not None:
        tri = np.where(hit, proj.hits.triangle, 0)
        values["id"] = np.where(hit[:, None], ctx.face_colour[tri], np.float32(0.0))
    if ctx.vertex_colour is not None:         # 0 where a ray missed
        values["vertex-color"] = scene.interpolate(proj.hits, ctx.vertex_colour)
    values["object-normal"] = n_high
    if ctx.frames is not None:
        # tangent-space maps through this sample's own frame
        t, b, nn = (at["t"], at["b"], at["nn"]) if at["t"] is not None else \
            _texel_frames(ctx, at["r"], at["flat"])
        for name, vec in (("normal", n_high), ("bent-normal", values.get("bent-normal"))):
            if name in maps:
                values[name] = objectspace.object_to_tangent_vectors(vec, t, b, nn)
    values["height"] = proj.distance[:, None]
    pos = proj.position.copy()
    pos[~hit] = p[~hit]
    values["position"] = pos
    del proj
    return _Samples(values, hit, codes, stats)


#: Maps whose sub-samples are unit vectors (summed, then renormalised).
_VECTOR_MAPS = ("normal", "object-normal", "bent-normal")


def _supersample(ctx: _Bake, r, texel: np.ndarray, n_sub: int, base: int, edge: dict):
    """The maps of ``n_sub`` sub-samples per texel (:func:`bake_transfer`): per covered
    texel of the centre raster ``r`` (a band of the map; flat indices ``texel`` into it,
    ``base`` the map index of its first texel) the filtered values, whether any sample hit,
    the ray-fail code (0 when every covered sub-sample hit, else the most frequent failure
    among them, ties to the lower code), the samples averaged, and the pass counts summed.
    Adds the band's chart-edge texels, their coverage and each map's change from the centre
    sample to ``edge`` (:func:`_edge_figures`)."""
    from bakery.ops import raster, transfer
    from bakery.ops.vectors import unit_vectors

    report, model = ctx.report, ctx.model
    t_count = len(texel)
    where = np.full(r.triangle.size, -1, np.int64)
    where[texel] = np.arange(t_count)
    sums: dict = {}
    covered = np.zeros(t_count, np.int32)
    used = np.zeros(t_count, np.int32)
    fails = np.zeros((t_count, len(transfer.RAY_FAILURES)), np.uint8) \
        if "ray-fail" in ctx.maps else None
    stats = {"samples": 0, "missed": 0, "passed": 0, "start_hits": 0}
    self_hits: dict = {"ao_self_hit": [], "thickness_self_hit": []}
    rows, width = r.triangle.shape
    for k, shift in enumerate(subsample_offsets(n_sub)):
        with report.timed("raster"):
            rk = raster.rasterize(model.uvs, model.faces, width, r.map_height,
                                  conservative=False, shift=shift,
                                  rows=range(r.row0, r.row0 + rows))
        flat = np.flatnonzero(rk.coverage.ravel())
        flat = flat[where[flat] >= 0]        # inside the texel's square: covered by r too
        if ctx.face_group is not None:       # on a low part of a bake group
            flat = flat[ctx.face_group[rk.triangle.ravel()[flat]] >= 0]
        at = where[flat]
        s = _bake_samples(ctx, rk, flat, (flat + base) * n_sub + k)
        del rk
        for key in stats:
            stats[key] += s.stats[key]
        for key, found in self_hits.items():
            if key in s.stats:
                found.append(s.stats[key])
        covered[at] += 1
        h = s.hit
        used[at[h]] += 1
        for name, vals in s.values.items():
            if name not in sums:
                sums[name] = np.zeros((t_count, vals.shape[1]), np.float32)
            sums[name][at[h]] += vals[h]
        if fails is not None:
            for j, code in enumerate(transfer.RAY_FAILURES):
                fails[at[s.codes == code], j] += 1
        del s
    values = {}
    some = used > 0
    for name, total in sums.items():
        if name in _VECTOR_MAPS:
            values[name] = unit_vectors(total, min_length=transfer.RAY_MIN_LENGTH)
        else:
            values[name] = total / np.maximum(used, 1).astype(np.float32)[:, None]
    # the texel centre (the one-sample bake) where no sub-sample hit, and at chart edges
    # (some sub-samples covered, not all) for the edge figures; a texel no sub-sample
    # falls in (a chart grazes it) at the point of its triangle nearest its centre
    on_edge = (covered > 0) & (covered < n_sub)
    need = ~some | on_edge
    alone = covered == 0
    if alone.any():
        flat = texel[alone]
        tri, bary = raster.nearest_points(r, model.uvs, model.faces, flat)
        if ctx.face_group is not None:   # a neighbour of a part in no group: its own point
            other = (tri >= 0) & (ctx.face_group[np.maximum(tri, 0)] < 0)
            tri[other] = r.triangle.ravel()[flat][other]
            bary[other] = r.bary.reshape(-1, 3)[flat][other]
        r = replace(r, triangle=r.triangle.copy(), bary=r.bary.copy())
        r.triangle.ravel()[flat] = tri
        r.bary.reshape(-1, 3)[flat] = bary
    centre = _bake_samples(ctx, r, texel[need], texel[need] + base)
    at = np.flatnonzero(need)
    fill = ~some[need]
    for name, vals in centre.values.items():
        if name not in values:          # no sub-sample fell in any texel
            values[name] = np.zeros((t_count, vals.shape[1]), np.float32)
        values[name][at[fill]] = vals[fill]
    hit = some.copy()
    hit[at[fill]] = centre.hit[fill]
    used[at[fill]] = centre.hit[fill]
    codes = None
    if fails is not None:
        for j, code in enumerate(transfer.RAY_FAILURES):
            fails[at[alone[need] & (centre.codes == code)], j] += 1
        codes = np.where(fails.any(1), np.asarray(transfer.RAY_FAILURES, np.uint8)[
            fails.argmax(1)], np.uint8(transfer.RAY_HIT)).astype(np.uint8)
    for key, found in self_hits.items():
        if found:
            stats[key] = float(np.mean(found))
        elif key in centre.stats:
            stats[key] = centre.stats[key]
    # the change from the one-sample value at chart-edge texels both hit
    both = on_edge[need] & centre.hit & some[need]
    edge["texels"] += int(on_edge.sum())
    edge["coverage"] += int(covered[on_edge].sum())
    edge["samples"] = n_sub
    for name in ctx.maps:
        if name not in values or not both.any():
            continue
        a, b = values[name][at[both]], centre.values[name][both]
        if name in _VECTOR_MAPS:
            cos = np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)
            change = np.degrees(np.arccos(cos))
        else:
            change = np.abs(a - b).mean(axis=1)
        total, count = edge["changes"].get(name, (0.0, 0))
        edge["changes"][name] = (total + float(change.sum(dtype=np.float64)),
                                 count + len(change))
    return values, hit, codes, used, stats


def _edge_figures(report: Report, maps: dict, t: _Totals) -> None:
    """The supersampling figures of the chart-edge texels (some sub-samples covered, not
    all): their count, mean coverage, and each map's mean change from the one-sample value
    (degrees for normal maps) where both hit."""
    edge = t.edge
    report.counts["edge_texels"] = edge["texels"]
    report.figures["edge_coverage_mean"] = (edge["coverage"] / (edge["texels"] * edge["samples"])
                                            if edge["texels"] else 1.0)
    for name in maps:
        if name in edge["changes"]:
            total, count = edge["changes"][name]
            key = f"{name}_edge_change_deg" if name in _VECTOR_MAPS else f"{name}_edge_change"
            report.figures[key] = total / count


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


def _check_budget(texels: int, per_texel: int, limit: int, at_least: bool = False,
                  samples: int = 1) -> None:
    """Refuse a bake of ``texels`` covered texels (``at_least``: a lower bound of them) at
    ``samples`` sub-samples of ``per_texel`` rays each beyond ``limit`` rays
    (:func:`max_rays`)."""
    planned = texels * per_texel * samples
    if planned > limit:
        many = "at least" if at_least else "about"
        each = f" x {samples} sub-samples" if samples > 1 else ""
        raise BakeError(f"this bake would cast {many} {planned:,} rays ({many} {texels:,} "
                        f"texels{each}), "
                        f"more than the limit of {limit:,} (hours of work)",
                        hint=f"lower {named('ao_rays')} / {named('thickness_rays')}, "
                             f"{named('samples')} or "
                             f"{named('size')}, or raise the limit with BAKERY_MAX_RAYS")


def _cage(cage, cage_offset, cage_normals: str, model, report: Report):
    """Cage positions per low vertex: a cage mesh of the low mesh's topology, or the low mesh
    pushed out by ``cage_offset`` along its ``averaged`` normals (welded by position: one
    normal per position, the angle-weighted sum of the face normals around it, so the cage
    has no gap at hard edges) or its ``split`` ones (the low mesh's own vertex normals,
    unit); None without a cage."""
    from bakery.ops.meshgeom import vertex_normals
    from bakery.ops.vectors import unit_vectors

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
        if cage_normals == "split":
            normals = unit_vectors(np.asarray(model.normals, np.float64), min_length=1e-300)
        else:
            normals = vertex_normals(model.positions, model.faces, weld=True)
        return model.positions + normals * cage_offset
    return None


def _hemisphere(scene, proj, n_high, index, hit, *, rays, distance, offset, seed, inward,
                on_rays):
    """AO (outward) or thickness (inward) rays from the hits, their patterns seeded by the
    samples' ``index``; ``on_rays(k)`` as ``k`` are cast."""
    from bakery.ops import transfer

    tri = proj.hits.triangle[hit]
    geo = transfer.face_normals(scene.positions, scene.faces)[tri]
    shading = n_high[hit]
    geo = np.where((np.einsum("ij,ij->i", geo, shading) < 0)[:, None], -geo, geo)
    if inward:
        shading, geo = -shading, -geo
    return transfer.hemisphere(scene, proj.position[hit], shading, geo, index[hit],
                               rays=rays, distance=distance, offset=offset, seed=seed,
                               measure="distance" if inward else "occlusion",
                               on_rays=on_rays)


class _SeamPairs:
    """Texel pairs across the low mesh's UV seams (:func:`bakery.ops.transfer.seam_samples`)
    and the object-space normals baked at their texels, gathered band by band
    (:meth:`take`), for the report's seam figures (:meth:`figures`)."""

    def __init__(self, pairs: np.ndarray) -> None:
        self.pairs = pairs
        self.texels = np.unique(pairs.ravel())
        self.normals = np.zeros((len(self.texels), 3), np.float32)
        self.hit = np.zeros(len(self.texels), bool)

    @classmethod
    def of(cls, model, width: int, height: int) -> _SeamPairs:
        from bakery.ops.meshgeom import weld_by_position
        from bakery.ops.transfer import seam_samples

        pairs, _ = seam_samples(model.uvs, model.faces, weld_by_position(model.positions),
                                width, height)
        return cls(np.asarray(pairs, np.int64).reshape(-1, 2))

    def take(self, texel: np.ndarray, n_high: np.ndarray, hit: np.ndarray) -> None:
        """Keep the normals ``n_high`` and hits of the baked ``texel`` (map indices,
        ascending) that are seam-pair texels."""
        if not len(self.texels) or not len(texel):
            return
        at = np.minimum(np.searchsorted(texel, self.texels), len(texel) - 1)
        mine = texel[at] == self.texels
        self.normals[mine] = n_high[at[mine]]
        self.hit[mine] = hit[at[mine]]

    def figures(self, report: Report, threshold: float) -> None:
        """Pairs both of whose texels hit, and those whose object-space normals differ by
        more than ``threshold`` degrees."""
        if not len(self.pairs):
            report.counts.update({"seam_pairs": 0, "seam_disagreeing": 0})
            report.figures["seam_disagree_fraction"] = 0.0
            return
        a, b = (np.searchsorted(self.texels, self.pairs[:, i]) for i in (0, 1))
        ok = self.hit[a] & self.hit[b]
        a, b = a[ok], b[ok]
        cos = np.clip(np.einsum("ij,ij->i", self.normals[a], self.normals[b]), -1.0, 1.0)
        bad = int((np.degrees(np.arccos(cos)) > threshold).sum())
        report.counts.update({"seam_pairs": len(a), "seam_disagreeing": bad})
        report.figures["seam_disagree_fraction"] = bad / max(len(a), 1)
        report.settings["seam_threshold_deg"] = threshold


def _seam_margins(report, params, model, shape):
    """For ``--margin-mode adjacent``: the low mesh's chart boundary on the map of ``shape``
    (rows, columns; :mod:`bakery.ops.seams`); None for ``extend``."""
    if params.margin_mode != "adjacent" or params.padding == 0:
        return None
    from bakery.ops.meshgeom import weld_by_position
    from bakery.ops.seams import boundary_edges, check_work

    height, width = shape
    with report.timed("margins"):
        bound = boundary_edges(model.uvs, model.faces, weld_by_position(model.positions),
                               width, height)
    check_work(bound, params.padding, width, height)
    report.settings["margin_mode"] = "adjacent"
    report.counts["margin_seam_edges"] = bound.n_seams
    return bound


def _write_map(report: Report, name: str, path: Path, img: np.ndarray, cov, params, *,
               axes, ranges, box, colour_tag: str = "data", margins=None) -> None:
    """Write one map from its image ``img`` (:func:`_background` where ``cov`` is False;
    tangent-space maps already in tangent space; padded and encoded in place): padded (not the ray-fail map; across seams given ``margins``, the chart
    boundary), encoded, its error as stored reported. With ``mips`` its mip chain too, made
    from the padded map as written (:func:`bakery.bakes.mips.write_map_chain`: normals as
    normals, the texture as colour, sRGB in linear light, the rest as data); the ray-fail
    map (codes) is written as level 0 only."""
    from bakery.ops import objectspace
    from bakery.ops.padding import pad
    from bakery.ops.quantise import quantise_unsigned
    from bakery.ops.seams import adjacent_margins

    def pad_map(img, unit):
        img, filled = pad(img, cov, padding, in_place=True)
        if margins is not None:
            with report.timed("margins"):
                adjacent_margins(img, cov, filled, margins, padding, unit=unit)
        return img, filled

    shape = cov.shape
    depth, compression, padding = params.depth, params.compression, params.padding
    d = images.resolve_depth(path, depth if _depth_fits(path, depth) else None)
    integer = d in ("uint8", "uint16")
    if name == "ray-fail":           # each texel's own code: no padding
        report.add_write(images.write_image(path, img, depth=d, compression=compression,
                                            colorspace="data", alpha=False))
        if params.mips:
            report.settings["ray-fail_mips"] = "level 0 only (codes are not filtered)"
        report.figures[f"{name}_value_error_max"] = stored_value_error(
            path, img, np.ones(shape, bool), d, compression)
        return
    if TRANSFER_MAPS[name] in ("normal", "object-normal"):
        if name == "object-normal":
            img = objectspace.swizzle(img, axes)
        elif params.green == "directx":
            img[..., 1] *= -1
        img, filled = pad_map(img, True)
        img[~filled] = (0.0, 0.0, 1.0) if name != "object-normal" else 0.0
        data = quantise_unsigned(img, d) if integer else img   # the stored integers
        if params.mips:
            write_map_chain(report, name, path, img, data,
                            lambda lv: quantise_unsigned(lv, d) if integer else lv,
                            kind="normal", params=params, depth=d, compression=compression,
                            alpha=False)
        else:
            report.add_write(images.write_image(path, data, depth=d, compression=compression,
                                                alpha=False))
        del data
        err = written_normal_error(path, img, depth=d, compression=compression, mask=filled)
        sub = Report(name)
        normal_error_figures(sub, [err], path, params.allow_lossy)
        report.figures.update({f"{name}_{k}": v for k, v in sub.figures.items()})
        report.warnings.extend(sub.warnings)
        return
    img, filled = pad_map(img, False)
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
    tag = colour_tag if name == "texture" else "data"
    if name in _COLOUR_MAPS:         # linear values: sRGB-encoded in integer files
        from bakery.ops.color import linear_to_srgb

        img, tag = (linear_to_srgb(img), "srgb") if integer else (img, "linear")
    write = {"compression": compression, "colorspace": tag,
             "alpha": name == "texture" and img.shape[-1] in (2, 4)}
    if params.mips:
        colour = name == "texture" or name in _COLOUR_MAPS
        write_map_chain(report, name, path, img, img, lambda lv: lv,
                        kind="color" if colour else "data", params=params, depth=d,
                        srgb=colour and tag == "srgb", **write)
    else:
        report.add_write(images.write_image(path, img, depth=d, **write))
    report.figures[f"{name}_value_error_max"] = stored_value_error(path, img, filled, d,
                                                                   compression)


#: Colour maps baked as linear values, written sRGB-encoded (tagged ``srgb``) to 8- and
#: 16-bit files and as they are (tagged ``linear``) to float files.
_COLOUR_MAPS = ("id", "vertex-color")


def _id_colours(hi, report: Report, by: str, source) -> np.ndarray:
    """Each high triangle's id colour (linear, ``(F, 3)`` float32) by the name of its part
    (``by`` part; one part, the mesh's name, where the loader kept none) or of its material
    (``by`` material; a triangle without one as ``(no material)``, counted)
    (:func:`bakery.ops.transfer.id_colour`); the name -> colour table (8-bit sRGB,
    ``#rrggbb``) in the report. A high mesh ``source`` with no material, ``by``
    material, is refused (:class:`InputError`)."""
    from bakery.ops.transfer import face_id_colours, id_colour

    if by == "material":
        if not hi.materials:
            raise InputError("the high mesh has no materials to colour the id map by",
                             where=str(source),
                             hint=f"give a high mesh with materials (OBJ usemtl, glTF "
                                  f"primitive materials), or set {named('id_by')} part")
        names = [*hi.materials, "(no material)"]
        part = np.where(hi.triangle_material >= 0, hi.triangle_material, len(hi.materials))
        if (hi.triangle_material < 0).any():
            report.counts["id_triangles_without_material"] = int((hi.triangle_material < 0).sum())
    elif hi.triangle_part is None or not hi.parts:
        names, part = [hi.name], np.zeros(hi.n_faces, np.int64)
    else:
        names, part = [p.name for p in hi.parts], hi.triangle_part
    used = sorted({names[j] for j in np.unique(part)})
    report.settings["id_by"] = by
    report.settings["id_colours"] = {n: "#{:02x}{:02x}{:02x}".format(*id_colour(n)) for n in used}
    return face_id_colours(part, names)


def _load_texture(texture, hi, hi_path, report: Report):
    """The ``texture`` (on the high mesh's UVs) as float32 pixels, its values as stored
    (NaN and infinities set to 0 and counted), and the tag of its output: ``srgb`` for an
    sRGB texture (it stays sRGB-encoded), else ``data``."""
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
    report.settings["texture_channels"] = pixels.shape[-1]
    srgb = getattr(info, "colorspace", "").lower().startswith("srgb")
    return pixels, ("srgb" if srgb else "data")


def _carried_texture(pixels, hi, scene, proj) -> np.ndarray:
    """The texture ``pixels`` at each hit, bilinear and tiling; 0 where a ray missed."""
    from bakery.ops.sampling import bilinear_uv

    uv = scene.interpolate(proj.hits, hi.uvs.astype(np.float32))
    vals = bilinear_uv(pixels, uv[:, 0], uv[:, 1], "wrap").astype(np.float32)
    vals[~proj.hits.hit] = 0.0
    return vals


def _depth_fits(path: Path, depth) -> bool:
    from bakery.values import check_depth_for

    return depth is None or check_depth_for(depth, path) is None


def _match_groups(match, model, hi, low, high):
    """The bake groups of ``match`` (:mod:`bakery.ops.groups`): each low triangle's group
    (-1: its part matched no high part) and each group's high part indices; ``(None,
    None)`` without groups."""
    from bakery.ops.groups import face_groups, match_parts, parse_match

    rule = parse_match(match)
    if rule is None:
        return None, None
    for mesh, path in ((model, low), (hi, high)):
        if mesh.triangle_part is None or not mesh.parts:
            raise InputError(f"{path}: its parts are unknown here, so {named('match')} "
                             "cannot group them", hint=f"give the mesh with its UVs (an "
                             f"unwrap of the whole mesh loses its parts), or leave "
                             f"{named('match')} out")
    low_used = np.zeros(len(model.parts), bool)
    low_used[np.unique(model.triangle_part)] = True
    high_used = np.zeros(len(hi.parts), bool)
    high_used[np.unique(hi.triangle_part)] = True
    matched = match_parts(rule, model.parts, [p if high_used[j] else None
                                              for j, p in enumerate(hi.parts)])
    matched = [m if low_used[i] else [] for i, m in enumerate(matched)]
    return face_groups(model.triangle_part, matched)


def _check_some_group(model, hi, face_group, low, high) -> None:
    """Refuse bake groups none of whose low parts matched a high part, naming the parts."""
    present, first = np.unique(model.triangle_part, return_index=True)
    if (face_group[first] >= 0).any():
        return
    raise BakeError(f"no low part of {low} matched a high part of {high} "
                    f"({named('match')})",
                    hint=f"the low parts: {_listed([model.parts[i].name for i in present])}"
                         f"; the high parts: "
                         f"{_listed([hi.parts[j].name for j in np.unique(hi.triangle_part)])}")


def _group_report(report: Report, match, model, hi, face_group, group_sets, t: _Totals,
                  low, high, taken: set | None = None) -> None:
    """The bake groups, unmatched parts and texel counts (``t``: each low part's covered
    texels, the texels of unmatched parts) in the report; unmatched parts warned of. With
    ``taken`` (a UDIM bake's set of the high parts its tiles take rays from) the high parts
    this tile takes are added to it, and those no tile takes are reported once, by
    :func:`_bake_udim`."""
    from bakery.ops.groups import describe, parse_match

    present, first = np.unique(model.triangle_part, return_index=True)
    groups, unmatched = [], []
    grouped_high = set()
    for i, f in zip(present, first, strict=True):
        k = int(face_group[f])
        name = model.parts[i].name
        if k < 0:
            unmatched.append(name)
            continue
        grouped_high.update(group_sets[k])
        groups.append(f"{name} <- {', '.join(hi.parts[j].name for j in group_sets[k])}: "
                      f"{int(t.texels_of[i])} texels")
    report.settings["match"] = describe(parse_match(match))
    report.settings["bake_groups"] = groups
    report.counts.update({"bake_groups": len(groups), "unmatched_low_parts": len(unmatched),
                          "unmatched_low_texels": t.ungrouped})
    if unmatched:
        report.warnings.append(f"{low}: {len(unmatched)} low parts matched by no high part, "
                               f"left as background: {_listed(unmatched)}")
    if taken is None:
        _unmatched_high_warning(report, high, _untaken_high(hi, grouped_high))
    else:
        taken.update(grouped_high)


def _untaken_high(hi, taken: set) -> list:
    """The names of the high parts (with triangles) whose indices are not in ``taken``."""
    return [hi.parts[j].name for j in np.unique(hi.triangle_part) if int(j) not in taken]


def _unmatched_high_warning(report: Report, high, lonely: list) -> None:
    """Count and name the high parts no low part takes rays from."""
    report.counts["unmatched_high_parts"] = len(lonely)
    if lonely:
        report.warnings.append(f"{high}: {len(lonely)} high parts no low part takes rays "
                               f"from: {_listed(lonely)}")


def _listed(names: list, most: int = 12) -> str:
    """``names`` joined by commas, the first ``most`` of them and how many more."""
    more = f" and {len(names) - most} more" if len(names) > most else ""
    return ", ".join(names[:most]) + more


def _group_context(ctx: _Bake, hi, faces: np.ndarray) -> _Bake:
    """The context of one bake group: its high triangles ``faces`` (indices, ascending) as
    their own scene, with the vertices they use in their order (the high normals and
    curvature of the whole mesh)."""
    from dataclasses import replace

    from bakery.io.meshes import Mesh
    from bakery.ops.raycast import RayScene

    used = np.unique(hi.faces[faces].ravel())
    part = Mesh(hi.positions[used], np.searchsorted(used, hi.faces[faces]),
                None if hi.uvs is None else hi.uvs[used], None, hi.name)
    return replace(ctx, scene=RayScene(part.positions, part.faces), hi=part,
                   high_normals=ctx.high_normals[used],
                   curvature=None if ctx.curvature is None else ctx.curvature[used],
                   face_colour=None if ctx.face_colour is None else ctx.face_colour[faces],
                   vertex_colour=None if ctx.vertex_colour is None else ctx.vertex_colour[used],
                   face_group=None, groups=None)
