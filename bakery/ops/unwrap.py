"""UV atlases with xatlas, run in a child process.

xatlas 0.0.11 can crash the interpreter (segmentation fault) on some meshes
and can take minutes on large ones, so :func:`unwrap` runs it in a child
process (:mod:`bakery.contain`, in any process: the CLI, a ``-j`` worker, a
Dask worker) with a timeout: a crash or a timeout becomes a :class:`BakeError`
naming the mesh, and the parent carries on.

The mesh is moved and scaled into the unit box first (xatlas's charting
depends on scale); ``texels_per_unit`` therefore counts texels per unit of
that box. xatlas treats ``resolution`` as a target (its atlas can come out
larger); bakery expresses the UVs in exactly ``resolution x resolution``
texels, shrinking the layout uniformly when needed (the report gives the
effective padding).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from bakery.contain import run_contained
from bakery.errors import BakeError, named
from bakery.ops.meshgeom import normalise_to_unit_box


@dataclass
class UnwrapResult:
    """The unwrapped mesh arrays and xatlas's statistics."""

    vertex_map: np.ndarray   # (V',) index of the source vertex of each new vertex
    faces: np.ndarray        # (F, 3)
    uvs: np.ndarray          # (V', 2), v up, in [0, 1]
    stats: dict


def xatlas_run(positions: np.ndarray, faces: np.ndarray, options: dict) -> dict:
    import xatlas

    atlas = xatlas.Atlas()
    atlas.add_mesh(positions.astype(np.float32), faces.astype(np.uint32))
    chart = xatlas.ChartOptions()
    if options["max_chart_area"]:
        chart.max_chart_area = float(options["max_chart_area"])
    pack = xatlas.PackOptions()
    pack.padding = int(options["padding"])
    if options["resolution"]:
        pack.resolution = int(options["resolution"])
    if options["texels_per_unit"]:
        pack.texels_per_unit = float(options["texels_per_unit"])
    pack.rotate_charts = bool(options["rotate"])
    pack.bruteForce = bool(options["brute_force"])
    pack.blockAlign = bool(options["block_align"])
    start = time.perf_counter()
    atlas.generate(chart, pack)
    seconds = time.perf_counter() - start
    if atlas.atlas_count < 1 or atlas.chart_count < 1:
        raise ValueError("xatlas made no chart: no face of the mesh has an area to unwrap")
    vmap, idx, uvs = atlas[0]
    return {"vmap": np.asarray(vmap, np.int64), "faces": np.asarray(idx, np.int64),
            "uvs": np.asarray(uvs, np.float64), "width": int(atlas.width),
            "height": int(atlas.height), "charts": int(atlas.chart_count),
            "atlases": int(atlas.atlas_count), "utilization": float(atlas.utilization),
            "xatlas_s": seconds}


def unwrap(positions: np.ndarray, faces: np.ndarray, params=None, *, name: str = "mesh",
           in_process: bool = False) -> UnwrapResult:
    """Chart and pack a UV atlas for the triangle mesh (positions ``(V, 3)``, faces ``(F, 3)``).

    ``params`` are the ``unwrap`` op's parameters (validated by the registry; None: its
    defaults): ``resolution`` (atlas side in texels; 0 lets xatlas choose), ``padding``
    (texels between charts), ``texels_per_unit`` (texel density in the unit box; 0: from
    the resolution), ``rotate``, ``brute_force``, ``max_chart_area`` (unit-box units^2; 0:
    no limit), ``block_align`` (charts on 4x4 blocks) and ``timeout`` (seconds xatlas may
    run)."""
    if params is None:
        from bakery.registry import OPS

        params = OPS["unwrap"].parameters()
    if len(faces) == 0:
        raise BakeError(f"{name}: no triangles to unwrap")
    unit, _, _ = normalise_to_unit_box(np.asarray(positions, np.float64))
    opts = {"resolution": params.resolution, "padding": params.padding,
            "texels_per_unit": params.texels_per_unit, "rotate": params.rotate,
            "brute_force": params.brute_force, "max_chart_area": params.max_chart_area,
            "block_align": params.block_align}    # to xatlas, in the child process
    start = time.perf_counter()
    if in_process:
        out = xatlas_run(unit, np.asarray(faces), opts)
    else:
        out = run_contained(xatlas_run, (unit, np.asarray(faces), opts), params.timeout,
                            f"unwrapping {name}", tool="xatlas",
                            crash_hint="the mesh may have degenerate or non-manifold geometry "
                                       "xatlas cannot chart; repair it, or give it UVs",
                            timeout_hint=f"raise {named('timeout')}, or simplify the mesh "
                                         "first")
    total = time.perf_counter() - start
    uvs = out["uvs"]              # the child's own array: scaled in place
    w, h = out["width"], out["height"]
    res = params.resolution
    fit = 1.0
    if res and w and h:
        # xatlas treats the resolution as a target: express UVs in exactly res x res texels,
        # shrinking the layout uniformly when xatlas packed into a larger atlas
        side = max(w, h, res)
        fit = res / side
        uvs[:, 0] *= w / side
        uvs[:, 1] *= h / side
    stats = {"charts": out["charts"], "atlases": out["atlases"],
             "utilization": out["utilization"] * (w * h) / (max(w, h, res) ** 2 if res else w * h),
             "xatlas_atlas_size": f"{w}x{h}", "atlas_size": f"{res}x{res}" if res else f"{w}x{h}",
             "padding_texels": params.padding * fit,
             "xatlas_s": out["xatlas_s"], "unwrap_s": total}
    stats.update(uv_stretch(unit[out["vmap"]], out["faces"], uvs))
    return UnwrapResult(out["vmap"], out["faces"], uvs, stats)


def uv_stretch(positions: np.ndarray, faces: np.ndarray, uvs: np.ndarray) -> dict:
    """Area stretch of a UV layout: per face, the ratio of its share of UV area to its
    share of 3D area, reported as the area-weighted mean and the max of max(r, 1/r)."""
    p = positions[faces]
    a3 = np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    t = uvs[faces]
    e1, e2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    a2 = np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    ok = (a3 > 0) & (a2 > 0)
    if not ok.any():
        return {"stretch_mean": None, "stretch_max": None}
    r = (a2[ok] / a2[ok].sum()) / (a3[ok] / a3[ok].sum())
    s = np.maximum(r, 1.0 / r)
    return {"stretch_mean": float((s * a3[ok]).sum() / a3[ok].sum()), "stretch_max": float(s.max())}
