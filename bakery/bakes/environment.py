"""Environment bakes: ``cubemap`` (lat-long -> cube), ``equirect`` (cube -> lat-long),
``preview`` (a mirror sphere under a cube map).

Declared in :mod:`bakery.registry.ops`. Filtering happens in linear light:
sRGB sources (8/16-bit files tagged sRGB, or ``colorspace srgb``) are
decoded first, and integer outputs are encoded back to sRGB; float outputs
are linear.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bakery.bakes.common import encode_for, read_cube_linear, read_environment, read_normal_map
from bakery.io import images
from bakery.ops import cube as cm
from bakery.report import Report


def bake_cubemap(*, output: Path, equirect, size, layout, filter, samples, mips, depth,
                 compression, convention, rotate, face_names, colorspace) -> Report:
    """``bakery cubemap``: a lat-long panorama to a cube map file (or files)."""
    from bakery.io import cubes
    from bakery.values import parse_face_names

    names = parse_face_names(face_names)
    for p in cubes.output_paths(output, layout, 1, names):
        images.resolve_depth(p, depth)
    report = Report("cubemap")
    pixels = read_environment(equirect, colorspace, report)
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
        encoded, tag, depth = encode_for(output, depth, levels)
        for r in cubes.write_cube(output, encoded, layout, depth=depth, compression=compression,
                                  colorspace=tag, face_names=names):
            report.add_write(r)
    report.settings.update({"size": size, "convention": convention, "rotate": rotate,
                            "filter": ran["filter"], "samples": ran["samples"],
                            "layout": layout, "mips": len(levels), "depth": depth,
                            "output_encoding": tag})
    if ran["filter"] == "area":
        report.settings["area_reduce"] = ran["area_reduce"]
    return report


def bake_equirect(*, output: Path, cube, layout, width, samples, depth, compression,
                  convention, rotate, face_names, colorspace) -> Report:
    """``bakery equirect``: a cube map (any layout) back to a lat-long image.

    ``width`` defaults to 4 x the face size; each texel averages ``samples x
    samples`` seamless bilinear taps weighted by solid angle.
    """

    images.resolve_depth(output, depth)
    report = Report("equirect")
    faces = read_cube_linear(cube, layout, face_names, colorspace, report)
    width = width or 4 * faces.shape[1]
    with report.timed("equirect"):
        img = cm.cube_to_equirect(faces, width, convention=convention, rotate=rotate,
                                      samples=samples)
    with report.timed("write"):
        (encoded,), tag, depth = encode_for(output, depth, [img])
        report.add_write(images.write_image(output, encoded, depth=depth,
                                            compression=compression, colorspace=tag))
    report.settings.update({"width": width, "convention": convention, "rotate": rotate,
                            "samples": samples, "depth": depth, "output_encoding": tag})
    return report


def bake_preview(*, output: Path, cube, normal_map, layout, size, normal_convention, tiles,
                 exposure, face_names, colorspace) -> Report:
    """``bakery preview``: a mirror sphere under a cube map, tone-mapped to an sRGB image.

    Radiance is scaled by ``2 ** exposure``, clipped to [0, 1] and sRGB-encoded
    (for 8/16-bit outputs; float outputs keep linear radiance). With a
    tangent-space normal map (decoded as every normal map is, green sign
    ``normal_convention``) the sphere is bumped by it.
    """

    depth = images.resolve_depth(output, None)
    report = Report("preview")
    faces = read_cube_linear(cube, layout, face_names, colorspace, report)
    bumps = None
    if normal_map is not None:
        bumps = read_normal_map(normal_map, green="opengl", report=report)
    with report.timed("render"):
        img = cm.render_preview(faces, size, normal_map=bumps, green=normal_convention,
                                    tiles=tiles)
        img *= np.float32(2.0 ** exposure)
    with report.timed("write"):
        (encoded,), tag, depth = encode_for(output, depth, [img])
        report.add_write(images.write_image(output, encoded, depth=depth, colorspace=tag))
    report.settings.update({"size": size, "exposure": exposure, "tiles": tiles,
                            "normal_map": str(normal_map) if normal_map else None})
    return report
