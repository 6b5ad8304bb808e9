"""Allowed values and value parsers, declared once.

The op registry, the CLI, recipes, the ops and io all take their choices and
their value rules from here. This module imports nothing heavy (no numpy, no
OpenImageIO), so ``bakery --help`` and recipe validation stay fast.

Parsers raise :class:`ValueError` with a message that says what is wrong
and what is allowed; callers turn it into the error of their context (a
usage error naming the CLI option, a recipe error with file:line:column).
"""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Literal, get_args

from bakery.errors import named

# ----------------------------------------------------------------------------- names


def closest(word, options) -> str | None:
    """The option nearest to ``word`` in spelling (:func:`difflib.get_close_matches`), or
    None when none is close."""
    import difflib

    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1)
    return close[0] if close else None


def did_you_mean(word, options) -> str | None:
    """``"did you mean 'X'?"`` for the option ``X`` nearest to ``word``, or None: the hint of
    every unknown name, key, choice and option bakery refuses."""
    close = closest(word, options)
    return f"did you mean '{close}'?" if close else None


class ValueProblem(ValueError):
    """A :class:`ValueError` of a value parser that carries a ``hint`` (a did-you-mean)."""

    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message)
        self.hint = hint


# ----------------------------------------------------------------------------- heights, normals
Kernel = Literal["central", "forward", "sobel", "scharr", "central4", "spectral"]
KERNELS: tuple[str, ...] = get_args(Kernel)
Border = Literal["clamp", "wrap"]
BORDERS: tuple[str, ...] = get_args(Border)
Green = Literal["opengl", "directx"]
GREENS: tuple[str, ...] = get_args(Green)
Channel = Literal["r", "g", "b", "a", "luminance"]
CHANNELS: tuple[str, ...] = get_args(Channel)
OnNonfinite = Literal["fill", "error"]
ON_NONFINITE: tuple[str, ...] = get_args(OnNonfinite)
Space = Literal["tangent", "object"]
SPACES: tuple[str, ...] = get_args(Space)
IfNoUvs = Literal["unwrap", "skip", "refuse"]
IF_NO_UVS: tuple[str, ...] = get_args(IfNoUvs)
#: How the bitangent is rebuilt between vertices: ``vertex`` (docs/conventions.md section
#: 4): B = w (N x T) at the corners, interpolated; ``pixel``: from the interpolated N and T.
Bitangent = Literal["vertex", "pixel"]
BITANGENTS: tuple[str, ...] = get_args(Bitangent)

# ----------------------------------------------------------------------------- environments
Longitude = Literal["unity", "gltf", "openexr", "cmft"]
LONGITUDES: tuple[str, ...] = get_args(Longitude)
Filter = Literal["auto", "bilinear", "supersample", "area"]
FILTERS: tuple[str, ...] = get_args(Filter)
Layout = Literal["faces", "hcross", "vcross", "vcross-fnz", "strip", "vstrip", "exr-parts"]
LAYOUTS: tuple[str, ...] = get_args(Layout)
#: Layouts a cube map can be read in (``auto`` guesses from the file).
READ_LAYOUTS: tuple[str, ...] = ("auto",) + LAYOUTS
ColorSpace = Literal["auto", "srgb", "linear"]
COLORSPACES: tuple[str, ...] = get_args(ColorSpace)
FACE_SUFFIXES: tuple[str, ...] = ("px", "nx", "py", "ny", "pz", "nz")

# ----------------------------------------------------------------------------- files
#: Output sample types as the CLI and recipes spell them.
DEPTH_CHOICES: tuple[str, ...] = ("8", "16", "half", "float")
#: Every accepted spelling -> the canonical sample type.
DEPTH_ALIASES = {"8": "uint8", "16": "uint16", "half": "half", "float": "float", "32": "float",
                 "uint8": "uint8", "uint16": "uint16", "float16": "half", "float32": "float"}
#: Which depths each writer family takes, the first being the default (OpenImageIO names).
FORMAT_DEPTHS: dict[str, tuple[str, ...]] = {
    "png": ("uint8", "uint16"),
    "openexr": ("half", "float"),
    "tiff": ("uint16", "uint8", "half", "float"),
    "hdr": ("float",),
    "jpeg": ("uint8",),
    "targa": ("uint8",),
    "bmp": ("uint8",),
    "pnm": ("uint8", "uint16", "float"),
    "webp": ("uint8",),
}
#: The common extensions and their writer family, known without OpenImageIO (validation
#: before any work); an extension not listed here is looked up in OpenImageIO when writing.
EXTENSION_FORMATS = {".png": "png", ".exr": "openexr", ".tif": "tiff", ".tiff": "tiff",
                     ".hdr": "hdr", ".jpg": "jpeg", ".jpeg": "jpeg", ".tga": "targa",
                     ".bmp": "bmp", ".ppm": "pnm", ".pgm": "pnm", ".pnm": "pnm",
                     ".webp": "webp"}
#: Lossless EXR compressions (the default is ``zip``).
EXR_LOSSLESS = ("none", "rle", "zips", "zip", "piz")
#: Lossy EXR compressions (``dwaa``/``dwab`` take an optional ``:level``).
EXR_LOSSY = ("pxr24", "b44", "b44a", "dwaa", "dwab")
#: GPU texture containers bakery writes and reads itself (bakery.io.textures): one file holds
#: a 2D texture or a cube map with its whole mip chain.
TEXTURE_EXTENSIONS = (".ktx2", ".dds")
TextureFormat = Literal["auto", "rgba8", "rgba8_srgb", "rgba16f", "rgba32f", "bc4", "bc5", "bc6h",
                        "bc7", "bc7_srgb", "astc_4x4", "astc_4x4_srgb", "astc_6x6",
                        "astc_6x6_srgb", "astc_8x8", "astc_8x8_srgb", "etc2_rgb",
                        "etc2_rgb_srgb", "etc2_rgba", "etc2_rgba_srgb", "eac_r11", "eac_rg11"]
TEXTURE_FORMATS: tuple[str, ...] = get_args(TextureFormat)
#: Formats KTX2 holds and DDS does not (no DXGI format): ASTC, ETC2, EAC.
KTX2_ONLY_FORMATS: tuple[str, ...] = tuple(f for f in TEXTURE_FORMATS
                                           if f.startswith(("astc", "etc2", "eac")))
#: The texture formats each kind of data may be stored in, the first the default.
NORMAL_TEXTURE_FORMATS = ("bc5", "rgba8", "rgba16f", "rgba32f", "eac_rg11", "astc_4x4",
                          "astc_6x6", "astc_8x8")
CUBE_TEXTURE_FORMATS = ("bc6h", "rgba16f", "rgba32f", "bc7_srgb", "rgba8_srgb", "bc7",
                        "astc_4x4_srgb", "astc_6x6_srgb", "astc_8x8_srgb", "etc2_rgb_srgb")
#: What a mip chain holds, which decides how its levels are made (:mod:`bakery.ops.mips`).
MipKind = Literal["color", "normal", "data", "roughness", "alpha-cutout"]
MIP_KINDS: tuple[str, ...] = get_args(MipKind)
#: The filters a mip level is made with, and how they read past the image's edge.
MipFilter = Literal["box", "triangle", "kaiser", "lanczos3", "mitchell"]
MIP_FILTERS: tuple[str, ...] = get_args(MipFilter)
MipWrap = Literal["clamp", "wrap", "mirror"]
MIP_WRAPS: tuple[str, ...] = get_args(MipWrap)
RoughnessMap = Literal["gltf", "filament", "unity", "unreal"]
ROUGHNESS_MAPS: tuple[str, ...] = get_args(RoughnessMap)
EncoderQuality = Literal["fast", "default", "best"]
ENCODER_QUALITIES: tuple[str, ...] = get_args(EncoderQuality)


def is_texture_container(path) -> bool:
    """Whether ``path`` names a KTX2 or DDS file."""
    return os.path.splitext(str(path))[1].lower() in TEXTURE_EXTENSIONS


def texture_format_problem(path, fmt: str, allowed: tuple, kind: str) -> str | None:
    """Why ``fmt`` cannot be written to ``path`` for ``kind`` data, or None."""
    if not is_texture_container(path):
        if fmt != "auto":
            return (f"{named('format')} {fmt} is a GPU texture format: it needs a .ktx2 or "
                    f".dds output, not {os.path.basename(str(path))}")
        return None
    if fmt != "auto" and fmt not in allowed:
        return f"{kind} are stored as {', '.join(allowed)} in KTX2 and DDS, not {fmt}"
    return None


def texture_container_problem(path, fmt: str) -> str | None:
    """Why the container ``path`` cannot hold ``fmt`` (DDS has no ASTC / ETC2 / EAC), or
    None."""
    if fmt in KTX2_ONLY_FORMATS and os.path.splitext(str(path))[1].lower() == ".dds":
        return (f"DDS has no DXGI format for {fmt} (ASTC, ETC2 and EAC are KTX2 only): "
                f"write {os.path.splitext(os.path.basename(str(path)))[0]}.ktx2")
    return None


#: Formats that change every value they store (JPEG and WebP: blocks of frequencies).
LOSSY_FORMATS = ("jpeg", "webp")


def data_format_problem(path, compression, *, signed: bool, allow_lossy: bool) -> str | None:
    """Why the file ``path`` cannot hold a data map (normals, masks), or None.

    Radiance HDR stores no negative values (signed maps lose every negative component);
    JPEG, WebP and lossy EXR compressions change every texel and are refused unless
    ``allow_lossy`` (the report then gives the error of the file as written).
    """
    ext = os.path.splitext(str(path))[1].lower()
    fmt = EXTENSION_FORMATS.get(ext)
    if fmt == "hdr" and signed:
        return (f"{ext} (Radiance HDR) stores no negative values and this map is signed: "
                "write .exr (signed float) or .png (unsigned, (n + 1) / 2)")
    lossy_exr = fmt == "openexr" and compression is not None and \
        str(compression).split(":")[0].lower() in EXR_LOSSY
    if (fmt in LOSSY_FORMATS or lossy_exr) and not allow_lossy:
        what = f"EXR compression {compression}" if lossy_exr else f"{ext} ({fmt})"
        return (f"{what} is lossy and changes every texel of a data map (JPEG about 50 "
                "degrees on normal maps): write .png, .tif or .exr with a lossless "
                f"compression, or set {named('allow_lossy')} to accept it (the report gives "
                "the error of the file as written)")
    return None
DEFAULT_EXR_COMPRESSION = "zip"
MESH_WRITE_EXTENSIONS = (".obj", ".ply", ".glb")
MESH_READ_EXTENSIONS = (".obj", ".ply", ".gltf", ".glb", ".stl", ".off")

AXES = ("x", "y", "z", "-x", "-y", "-z")

# ----------------------------------------------------------------------------- file names
# The names of the files one output becomes (mip levels, cube faces), declared once: io writes
# them, the registry lists them before any work, recipes check them against each other.

_MIP_NAME = re.compile(r"^(?P<stem>.+)_mip(?P<level>[1-9][0-9]*)(?P<ext>\.[^.]*)?$")


def mip_path(path, level: int) -> Path:
    """The file of mip ``level`` beside ``path``: ``{stem}_mip{level}{ext}`` (level 0: path)."""
    path = Path(path)
    return path if level == 0 else path.with_name(f"{path.stem}_mip{level}{path.suffix}")


def mip_base(path) -> Path | None:
    """The level-0 file whose mip level ``path`` is named as (None for other names)."""
    path = Path(path)
    m = _MIP_NAME.match(path.name)
    return path.with_name(m.group("stem") + (m.group("ext") or "")) if m else None


#: The token of a file name that stands for a UDIM tile number (``normal.<UDIM>.png``).
UDIM_TOKEN = "<UDIM>"


def udim_tile(u_tile: int, v_tile: int) -> int:
    """The UDIM number of the unit UV square whose lower-left corner is (``u_tile``,
    ``v_tile``): ``1001 + u_tile + 10 * v_tile`` (u_tile 0..9, v_tile 0 or more)."""
    return 1001 + u_tile + 10 * v_tile


def udim_offset(tile: int) -> tuple[int, int]:
    """The lower-left UV corner (u, v) of UDIM ``tile`` (1001 -> (0, 0), 1012 -> (1, 1))."""
    return (tile - 1001) % 10, (tile - 1001) // 10


def udim_path(path, tile: int) -> Path:
    """``path`` with its :data:`UDIM_TOKEN` replaced by the tile number ``tile``."""
    return Path(str(path).replace(UDIM_TOKEN, str(tile)))


def parse_udim_tiles(text) -> list[int]:
    """``"1001,1002"`` or a sequence of whole numbers (a recipe's ``[1001, 1002]``) -> the
    UDIM tiles, sorted, each once; a tile is 1001 to 9999 (u tile 0..9 is its last digit
    minus one, 0 standing for 10). A sequence holds integers only (not text, not booleans)."""
    if isinstance(text, str):
        parts = text.split(",")
    else:
        parts = list(text)
        bad = [p for p in parts if not isinstance(p, int) or isinstance(p, bool)]
        if bad:
            raise ValueError(f"must list UDIM tile numbers (1001, 1002, ...), not {bad[0]!r}")
    tiles = []
    for part in parts:
        try:
            tile = int(str(part).strip())
        except ValueError:
            raise ValueError(f"must list UDIM tile numbers (1001, 1002, ...), not {text!r}"
                             ) from None
        if not 1001 <= tile <= 9999:
            raise ValueError(f"UDIM tile {tile} is out of range [1001, 9999]")
        tiles.append(tile)
    if not tiles:
        raise ValueError("must list at least one UDIM tile")
    return sorted(set(tiles))


def face_path(path, face: str, level: int = 0) -> Path:
    """The file of cube face ``face`` (and mip ``level``) of ``path``: ``{stem}_{face}{ext}``."""
    path = Path(path)
    return mip_path(path.with_name(f"{path.stem}_{face}{path.suffix}"), level)


def cube_files(path, layout: str, levels: int, face_names=FACE_SUFFIXES) -> list[Path]:
    """Every file a cube write of ``levels`` mip levels produces in ``layout``, in write order
    (a KTX2 or DDS file holds the six faces and every level)."""
    if is_texture_container(path):
        return [Path(path)]
    if layout == "faces":
        return [face_path(path, nm, lv) for lv in range(levels) for nm in face_names]
    if layout == "exr-parts":
        return [Path(path)]
    return [mip_path(path, lv) for lv in range(levels)]

# ----------------------------------------------------------------------------- limits
# Bounds that both the registry (CLI, recipes) and the ops (direct Python callers) enforce,
# declared here once.
#: Largest cube face, bake or atlas side (texels): 6 x 16384^2 float32 RGB is 19 GB.
MAX_SIDE = 16384
#: Largest Gaussian presmooth sigma (texels).
MAX_PRESMOOTH = 256.0
#: Samples per axis: lat-long -> cube supersampling, and cube -> lat-long.
MAX_CUBE_SAMPLES = 32
MAX_LATLONG_SAMPLES = 16
#: Preview image side (texels).
MIN_PREVIEW, MAX_PREVIEW = 8, 8192
#: Texels between UV charts.
MAX_CHART_PADDING = 64


def parse_face_names(text) -> tuple[str, ...]:
    """Six distinct, non-empty face names from ``"px,nx,py,ny,pz,nz"`` or a sequence."""
    if text is None:
        return FACE_SUFFIXES
    names = tuple(n.strip() for n in (text.split(",") if isinstance(text, str) else text))
    if len(names) != 6 or len(set(names)) != 6 or not all(names):
        raise ValueError(f"must be six distinct face names, not {text!r} "
                         "(for example px,nx,py,ny,pz,nz or right,left,up,down,front,back)")
    bad = [n for n in names if "/" in n or os.sep in n or "\0" in n]
    if bad:
        raise ValueError(f"face names cannot contain path separators: {bad}")
    return names


def parse_axes(text) -> tuple[str, str, str]:
    """``"x,z,-y"`` or a sequence -> a swizzle naming each axis once (with an optional -)."""
    parts = tuple(p.strip().lower() for p in (text.split(",") if isinstance(text, str) else text))
    if len(parts) != 3 or any(p not in AXES for p in parts) or \
            len({p.lstrip("-") for p in parts}) != 3:
        raise ValueError(f"must name the axes x, y and z once each (with optional -), not {text!r} "
                         "(for example x,y,z, the default, or x,z,-y)")
    return parts  # type: ignore[return-value]


#: Compression by intent, for PNG and EXR alike (see :data:`COMPRESSION_PROFILES`).
COMPRESSION_KEYWORDS = ("fast", "default", "small")
#: keyword -> (PNG: (encoder of 8-bit RGB / RGBA, deflate of other PNGs, its level), EXR:
#: compression). 8-bit RGB(A) PNG ``fast``/``default``: fpng (about 9x faster than zlib
#: level 6, files about 1.3-5x larger). Other PNGs: bakery's encoder with ISA-L's deflate
#: (``isal``, levels 0-3; level 3 about the size of zlib 6 at a twentieth of the time)
#: or zlib. EXR ``fast``: zips (scanline zip, same size as zip on a 4096^2 normal map,
#: 1.3x faster); ``small``: zip at level 9.
COMPRESSION_PROFILES = {"fast": (("fpng", "isal", 1), "zips"),
                        "default": (("fpng", "isal", 3), "zip"),
                        "small": (("zlib", "zlib", 9), "zip:9")}


def parse_compression(text) -> str:
    """``fast``, ``default`` or ``small``; an EXR compression name (``zip``, ``dwaa:45``, ...)
    or a PNG zlib level ``0``-``9``.

    Which applies depends on the output file: see :func:`check_compression_for`.
    """
    value = str(text).strip().lower()
    if value in COMPRESSION_KEYWORDS or re.fullmatch(r"[0-9]", value):
        return value
    name, _, level = value.partition(":")
    if name not in EXR_LOSSLESS + EXR_LOSSY or (level and not re.fullmatch(r"\d+", level)):
        raise ValueProblem(f"unknown compression '{text}': use fast, default or small, a PNG "
                           f"zlib level 0 to 9, or an EXR compression "
                           f"({', '.join(EXR_LOSSLESS)} lossless; "
                           f"{', '.join(EXR_LOSSY)} lossy)",
                           hint=did_you_mean(name, COMPRESSION_KEYWORDS + EXR_LOSSLESS +
                                             EXR_LOSSY))
    return value


def check_compression_for(compression: str | None, path) -> str | None:
    """Why ``compression`` cannot be used for the file ``path`` (None when it can)."""
    if compression is None:
        return None
    fmt = EXTENSION_FORMATS.get(os.path.splitext(str(path))[1].lower())
    if str(compression) in COMPRESSION_KEYWORDS and fmt in ("png", "openexr", None):
        return None
    level = re.fullmatch(r"[0-9]", str(compression)) is not None
    if fmt == "png" and not level:
        return (f"PNG compression must be fast, default, small or a zlib level 0 to 9, not "
                f"'{compression}' (fast and default use fpng for 8-bit RGB(A), small zlib 9)")
    if fmt == "openexr" and level:
        return (f"EXR compression '{compression}' is a PNG zlib level; use one of "
                f"{', '.join(EXR_LOSSLESS + EXR_LOSSY)}")
    if fmt not in ("png", "openexr", None):
        return f"compression applies to EXR and PNG files only, not {path}"
    return None


def canonical_depth(depth) -> str:
    """``8``, ``16``, ``half``, ``float`` (or an alias) -> ``uint8``/``uint16``/``half``/``float``."""
    canon = DEPTH_ALIASES.get(str(depth).lower())
    if canon is None:
        raise ValueError(f"unknown depth '{depth}': use one of {', '.join(DEPTH_CHOICES)}")
    return canon


def check_depth_for(depth, path) -> str | None:
    """Why an image file ``path`` cannot store ``depth`` (None when it can, or is unknown)."""
    if depth is None:
        return None
    if is_texture_container(path):
        return (f"{os.path.splitext(str(path))[1]} files store what {named('format')} says: "
                "leave the depth out")
    fmt = EXTENSION_FORMATS.get(os.path.splitext(str(path))[1].lower())
    if fmt is None:
        return None
    allowed = FORMAT_DEPTHS[fmt]
    if canonical_depth(depth) not in allowed:
        return (f"{os.path.splitext(str(path))[1]} files cannot store depth '{depth}': use "
                f"{' or '.join(a.replace('uint', '') for a in allowed)}, or another extension")
    return None

# ----------------------------------------------------------------------------- channel picks
#: The channel of an input a pick reads: a letter or an index.
PICK_CHANNELS = {"r": 0, "g": 1, "b": 2, "a": 3, "0": 0, "1": 1, "2": 2, "3": 3}
#: The word of a pick that takes ``1 - v``.
PICK_INVERT = "invert"


def split_pick(value) -> tuple[str | None, str | None]:
    """A channel slot's value (:attr:`bakery.registry.spec.Slot.pick`) split into its
    source and its pick: ``SOURCE[:CHANNEL][:invert]`` -> ``(SOURCE, "CHANNEL:invert")``
    (the pick None when neither is written), a number (constant) -> ``(None, "0.5")``.

    The channel and ``invert`` are peeled off the right end only, so a source may hold
    ``:`` itself; a source that reads as a number is a constant (``0.5:invert`` is 0.5
    inverted). ``ValueError`` for an empty source."""
    if isinstance(value, bool):
        raise ValueError(f"must be a file (or input) or a number, not {value!r}")  # noqa: TRY004
    if isinstance(value, (int, float)):
        return None, str(float(value))
    parts = str(value).split(":")
    pick: list[str] = []
    if len(parts) > 1 and parts[-1].lower() == PICK_INVERT:
        pick.insert(0, PICK_INVERT)
        parts.pop()
    if len(parts) > 1 and parts[-1].lower() in PICK_CHANNELS:
        pick.insert(0, parts.pop().lower())
    source = ":".join(parts)
    if not source.strip():
        raise ValueError(f"{value!r} names no file: write FILE[:CHANNEL][:invert] or a "
                         "number in 0..1")
    try:
        number = float(source)
    except ValueError:
        return source, ":".join(pick) or None
    if pick and pick[0] != PICK_INVERT:
        raise ValueError(f"{value!r}: a constant has no channel")
    return None, str(number) + (":" + PICK_INVERT if pick else "")


def parse_pick(text) -> tuple[int | None, bool, float | None]:
    """A pick (the text :func:`split_pick` gives) -> ``(channel, invert, constant)``:
    ``"g:invert"`` -> ``(1, True, None)``, ``"invert"`` -> ``(None, True, None)`` (a
    one-channel source), ``"0.25"`` -> ``(None, False, 0.25)``; a constant is in 0..1
    (``invert`` already applied: ``"0.25:invert"`` -> 0.75). ``ValueError``."""
    parts = [p.strip().lower() for p in str(text).split(":")] if str(text).strip() else []
    invert = bool(parts) and parts[-1] == PICK_INVERT
    if invert:
        parts.pop()
    if len(parts) > 1:
        raise ValueError(f"'{text}' is not CHANNEL[:invert] (r, g, b, a or 0-3) or a number")
    if not parts:
        return None, invert, None
    if parts[0] in PICK_CHANNELS:
        return PICK_CHANNELS[parts[0]], invert, None
    try:
        number = float(parts[0])
    except ValueError:
        raise ValueProblem(f"'{text}' is not a channel (r, g, b, a or 0-3) or a number",
                           hint=did_you_mean(parts[0], PICK_CHANNELS)) from None
    if not 0.0 <= number <= 1.0:
        raise ValueError(f"constant {number:g} is out of range [0, 1]")
    return None, False, 1.0 - number if invert else number


# ----------------------------------------------------------------------------- engine presets
#: Engines whose conventions a preset sets (bakery.presets holds the table).
Preset = Literal["gltf", "unity", "unreal", "godot"]
PRESETS: tuple[str, ...] = get_args(Preset)
#: Where a KTX2 / DDS output runs, which picks its default GPU format (bakery.presets).
Platform = Literal["desktop", "mobile", "web"]
PLATFORMS: tuple[str, ...] = get_args(Platform)
#: How inputs of different sizes are brought to one size (pack).
Resize = Literal["nearest", "bilinear", "box"]
RESIZES: tuple[str, ...] = get_args(Resize)


def parse_size(text) -> tuple[int, int]:
    """``"WxH"`` (or ``"N"`` for N x N) -> ``(W, H)``, each in 1..:data:`MAX_SIDE`."""
    m = re.fullmatch(r"\s*(\d+)\s*(?:[xX]\s*(\d+))?\s*", str(text))
    if not m:
        raise ValueError(f"'{text}' is not WxH (for example 512x512) or N")
    w, h = int(m.group(1)), int(m.group(2) or m.group(1))
    if not (1 <= w <= MAX_SIDE and 1 <= h <= MAX_SIDE):
        raise ValueError(f"{w}x{h} is out of range: each side is 1 to {MAX_SIDE}")
    return w, h

