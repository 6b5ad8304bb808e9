"""Mesh bakes: ``unwrap`` (xatlas UV atlases) and ``displace`` (p' = p + s (h - mid) n).

Declared in :mod:`bakery.registry.ops`; each function takes its op's
parameters object and its slots as keywords.
"""

from __future__ import annotations

from pathlib import Path

from bakery.bakes.common import load_mesh, read_height, unwrapped
from bakery.errors import InputError
from bakery.io import images
from bakery.report import Report

#: Largest UV layout picture (texels a side) ``unwrap --preview`` draws.
MAX_LAYOUT_PICTURE = 2048


def bake_unwrap(params, *, output: Path, mesh) -> Report:
    """``bakery unwrap``: a mesh with new xatlas UVs (OBJ, PLY or GLB), optionally a layout PNG."""
    from bakery.io.meshes import save_mesh
    from bakery.ops.uvlayout import uv_layout_picture

    preview = params.preview
    if preview is not None:
        images.resolve_depth(preview, None)
    report = Report.of("unwrap", params)
    result = unwrapped(load_mesh(mesh, report), params, report, mesh)
    with report.timed("write"):
        report.outputs.append(save_mesh(output, result))
        if preview is not None:
            side = min(MAX_LAYOUT_PICTURE, params.resolution or 1024)
            picture = uv_layout_picture(result.positions, result.faces, result.uvs,
                                        result.normals, side)
            report.add_write(images.write_image(preview, picture, colorspace="srgb"))
    return report


def bake_displace(params, *, output: Path, mesh, height) -> Report:
    """``bakery displace``: p' = p + scale (h(uv) - midlevel) n on the welded normals."""
    from bakery.io.meshes import Mesh, save_mesh
    from bakery.ops.displace import displace, subdivide_to_edge

    report = Report.of("displace", params)
    model = load_mesh(mesh, report)
    if model.uvs is None:
        raise InputError(f"{mesh} has no UVs to sample the height at",
                         hint="unwrap it first: bakery unwrap MESH -o MESH_uv.obj")
    hgt = read_height(height, channel=params.channel, invert=params.invert, on_nonfinite="fill",
                      report=report)
    positions, faces, uvs = model.positions, model.faces, model.uvs
    if params.subdivide is not None:
        with report.timed("subdivide"):
            positions, faces, uvs = subdivide_to_edge(positions, faces, uvs, params.subdivide)
    with report.timed("displace"):
        moved, normals, stats = displace(positions, faces, uvs, hgt, scale=params.scale,
                                         midlevel=params.midlevel, border=params.border)
    with report.timed("write"):
        report.outputs.append(save_mesh(output, Mesh(moved, faces, uvs, normals, model.name)))
    report.settings["faces_out"] = len(faces)
    report.figures.update({"offset_min": stats["offset_min"], "offset_max": stats["offset_max"]})
    return report
