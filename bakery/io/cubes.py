"""Cube maps on disk, in every layout bakery writes and reads.

Layouts (faces in the order +X, -X, +Y, -Y, +Z, -Z; each face stored top-down
as the face table orients it, docs/conventions.md section 6):

* ``faces``: six files ``{stem}_{face}{ext}``, face names ``px nx py ny pz nz``
  by default (configurable).
* ``hcross`` (4 x 3 faces), ``vcross`` (3 x 4), ``vcross-fnz`` (3 x 4 with -Z
  turned 180 degrees), ``strip`` (6 x 1), ``vstrip`` (1 x 6): one image,
  arranged as DirectXTex's texassemble h-cross, v-cross, v-cross-fnz, h-strip
  and v-strip; empty cells are black.
* ``exr-parts``: one EXR file with six parts named by the face names.

Mip levels go to ``{stem}_mip{i}`` files (``{stem}_{face}_mip{i}`` for
``faces``; parts ``{face}_mip{i}`` for ``exr-parts``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from bakery import values
from bakery.errors import BakeError, InputError, UsageError, named
from bakery.io import images
from bakery.ops import cube
from bakery.validate import check_choice

DEFAULT_FACE_NAMES = cube.FACE_SUFFIXES


def parse_face_names(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """Six distinct face names (:func:`bakery.values.parse_face_names`), or UsageError."""
    try:
        return values.parse_face_names(text)
    except ValueError as exc:
        raise UsageError(str(exc), hint=f"use {named('face_names')} px,nx,py,ny,pz,nz or similar") from None


face_path = values.face_path
level_path = values.mip_path


def output_paths(path: str | os.PathLike, layout: str, levels: int = 1,
                 face_names: Sequence[str] = DEFAULT_FACE_NAMES) -> list[Path]:
    """Every file a cube write will produce (for checks before any work is done)."""
    return values.cube_files(path, layout, levels, face_names)


def write_cube_texture(path: str | os.PathLike, levels: list[np.ndarray], fmt: str, *,
                       quality: str = "default", zstd_level: int | None = None):
    """Write cube mip levels (each ``(6, N, N, C)``, already encoded for ``fmt``) as one
    KTX2 or DDS file: six faces, every level. Returns the :class:`Texture` written."""
    from bakery.io.textures import encode_texture

    tex = encode_texture(fmt, [list(faces) for faces in levels], quality=quality)
    images.write_texture(path, tex, zstd_level=zstd_level)
    return tex


def write_cube(path: str | os.PathLike, levels: list[np.ndarray], layout: str, *,
               depth: str | None = None, compression: str | None = None,
               colorspace: images.ColorTag = "linear",
               face_names: Sequence[str] = DEFAULT_FACE_NAMES,
               attributes: dict | None = None) -> list[images.WriteReport]:
    """Write cube mip levels (each ``(6, N, N, C)``, already encoded) in ``layout``;
    ``attributes`` (string metadata) go into every file's header."""
    check_choice("layout", layout, cube.LAYOUTS)
    path = Path(path)
    for p in output_paths(path, layout, len(levels), face_names):
        images.resolve_depth(p, depth)  # refuse a bad extension or depth before writing any
    reports = []
    if layout == "exr-parts":
        parts = [(nm if lv == 0 else f"{nm}_mip{lv}", faces[i])
                 for lv, faces in enumerate(levels) for i, nm in enumerate(face_names)]
        reports.append(images.write_parts(path, parts, depth=depth, compression=compression,
                                          colorspace=colorspace, attributes=attributes))
        return reports
    for lv, faces in enumerate(levels):
        if layout == "faces":
            for i in range(6):
                reports.append(write_face(path, i, faces[i], level=lv, depth=depth,
                                          compression=compression, colorspace=colorspace,
                                          face_names=face_names, attributes=attributes))
        else:
            reports.append(images.write_image(level_path(path, lv), cube.assemble(faces, layout),
                                              depth=depth, compression=compression,
                                              colorspace=colorspace, attributes=attributes))
    return reports


def write_face(path: str | os.PathLike, index: int, face: np.ndarray, *, level: int = 0,
               depth: str | None = None, compression: str | None = None,
               colorspace: images.ColorTag = "linear",
               face_names: Sequence[str] = DEFAULT_FACE_NAMES,
               attributes: dict | None = None) -> images.WriteReport:
    """Write face ``index`` ``(N, N, C)`` (already encoded) of mip ``level`` of a cube in the
    ``faces`` layout, as its own file ``{stem}_{face}{ext}``: a caller can write each face
    as it is made."""
    return images.write_image(face_path(Path(path), face_names[index], level), face,
                              depth=depth, compression=compression, colorspace=colorspace,
                              attributes=attributes)


def _read_cube_texture(path: Path) -> tuple[np.ndarray, images.ImageInfo, list[str]]:
    """The six faces of level 0 of a KTX2 or DDS cube map, RGB float32 (sRGB formats as
    stored: the caller decodes them as it does sRGB-tagged files)."""
    from bakery.io.textures import Texture, decode_texture

    tex = images.read_texture(path)
    if tex.faces != 6:
        raise InputError(f"{path} is a 2D texture, not a cube map (it has {tex.faces} face)",
                         hint="give a KTX2 or DDS cube map (six faces)")
    faces = decode_texture(Texture(tex.format, tex.width, tex.height, 6, tex.levels[:1]))[0]
    faces = np.stack([f[..., :3] for f in faces])
    return faces, images.read_info(path), [str(path)]


def read_cube(path: str | os.PathLike, layout: str = "auto",
              face_names: Sequence[str] = DEFAULT_FACE_NAMES
              ) -> tuple[np.ndarray, images.ImageInfo, list[str]]:
    """Six faces ``(6, N, N, C)`` float32 as stored, the first file's info, and the files read.

    ``layout`` ``auto``: an EXR with six or more parts is ``exr-parts``; a path
    that does not exist but whose ``{stem}_{face}`` files do is ``faces``;
    otherwise the aspect ratio picks the cross or strip (3:4 reads as vcross).
    """
    path = Path(path)
    if layout not in cube.LAYOUTS + ("auto",):
        raise UsageError(f"unknown layout '{layout}'",
                         hint=f"use auto or one of {', '.join(cube.LAYOUTS)}")
    if values.is_texture_container(path):
        return _read_cube_texture(path)
    if layout == "auto":
        if not path.exists() and face_path(path, face_names[0]).exists():
            layout = "faces"
        else:
            info = images.read_info(path)
            layout = "exr-parts" if info.subimages >= 6 else "single"
    if layout == "faces":
        faces, infos, files = [], [], []
        for nm in face_names:
            px, info = images.read_image(face_path(path, nm))
            faces.append(px)
            infos.append(info)
            files.append(str(face_path(path, nm)))
        shapes = {f.shape for f in faces}
        if len(shapes) != 1 or faces[0].shape[0] != faces[0].shape[1]:
            raise InputError(f"the six faces of {path} must be square and of one size; "
                             f"they are {sorted(shapes)}")
        return np.stack(faces), infos[0], files
    if layout == "exr-parts":
        parts = dict(images.read_subimages(path))
        missing = [nm for nm in face_names if nm not in parts]
        if missing:
            raise InputError(f"{path} has no part(s) named {', '.join(missing)} "
                             f"(it has {', '.join(parts)})", hint=f"check {named('face_names')}")
        faces = [parts[nm] for nm in face_names]
        if len({f.shape for f in faces}) != 1:
            raise InputError(f"the six parts of {path} differ in size")
        return np.stack(faces), images.read_info(path), [str(path)]
    px, info = images.read_image(path)
    try:
        layout = cube.detect_layout(px.shape[0], px.shape[1]) if layout == "single" else layout
        return cube.split(px, layout), info, [str(path)]
    except BakeError as exc:
        raise InputError(f"{path}: {exc.message}", hint=exc.hint) from None
