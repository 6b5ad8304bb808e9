"""Every operation of bakery, declared once.

Adding an op: declare it here (slots, parameters, rules, outputs and their
kinds, the ``module:function`` that runs it), write that function in
:mod:`bakery.bakes` taking the op's parameters object and each slot as a
keyword, and run ``python -m bakery.registry.docs --write`` to refresh the
generated command pages. Adding a parameter to an op: declare it here and read it
(``params.NAME``) where it is used. The CLI command and its choices, recipe
validation, ``bakery schema``, the runner's dispatch, the plan, the depfile,
the golden metric and the docs follow from the declaration.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from bakery import presets, values
from bakery.errors import named
from bakery.registry.spec import (
    REQUIRED,
    Example,
    MipFamily,
    OpSpec,
    OutputParamError,
    Param,
    Rule,
    Slot,
    choice_output,
)

# ----------------------------------------------------------------------------- shared rules


def _depth_fits(params: dict, inputs: set, output: Path) -> str | None:
    return values.check_depth_for(params.get("depth"), output)


def _compression_fits(params: dict, inputs: set, output: Path) -> str | None:
    return values.check_compression_for(params.get("compression"), output)


_MESH_EXTENSIONS = frozenset(values.MESH_WRITE_EXTENSIONS + values.MESH_READ_EXTENSIONS)


def _image_output(kind: str):
    """The output is an image file: an extension, not a mesh's; a KTX2 / DDS container only
    for ops with a ``format`` parameter (they say what the container stores)."""
    def check(params: dict, inputs: set, output: Path) -> str | None:
        suffix = output.suffix
        if not suffix:
            return f"{kind} output {output} has no extension: name it .png, .exr or .tif"
        if suffix.lower() in _MESH_EXTENSIONS:
            return f"{kind} output {output} has a mesh extension: name it .png, .exr or .tif"
        if values.is_texture_container(output) and "format" not in params:
            return (f"a {kind} is written as an image: name it .png, .exr or .tif, not "
                    f"{suffix} (GPU containers are written by normal, cubemap, ibl and brdf)")
        return None
    return Rule("output", check, error=OutputParamError)


def _mesh_output(params: dict, inputs: set, output: Path) -> str | None:
    if output.suffix.lower() not in values.MESH_WRITE_EXTENSIONS:
        return (f"unknown mesh output extension '{output.suffix}' for {output}: use one of "
                f"{', '.join(values.MESH_WRITE_EXTENSIONS)}")
    return None


def _glb_output(params: dict, inputs: set, output: Path) -> str | None:
    if output.suffix.lower() != ".glb":
        return f"tangents are written as glTF binary: name the output .glb, not {output.name}"
    return None


SPECTRAL_HINT = f"use {named('border')} wrap with the spectral kernel, or another {named('kernel')}"


def _spectral_wraps(params: dict, inputs: set, output: Path) -> str | None:
    if params["kernel"] == "spectral" and params["border"] != "wrap":
        return ("the spectral kernel treats the map as tiling: it needs "
                f"{named('border')} wrap")
    return None


def _data_output(signed: bool):
    def check(params: dict, inputs: set, output: Path) -> str | None:
        return values.data_format_problem(output, params.get("compression"), signed=signed,
                                     allow_lossy=params.get("allow_lossy", False))
    return Rule("output", check)


def texture_params(formats: tuple[str, ...], what: str) -> tuple[Param, ...]:
    """``format``, ``quality`` and ``zstd`` of an op writing ``what`` into KTX2 / DDS:
    ``formats`` are the texture formats that data may be stored as, the first the one
    ``auto`` picks."""
    return (
        Param("format", str, "auto", f"GPU texture format of a .ktx2 / .dds output (auto: "
              f"{formats[0]} for {what})", choices=("auto",) + formats),
        Param("quality", str, "default", "block encoder profile: fast, default or best "
              "(BC7 partitions, BC6H refinement; ASTC: astcenc's fast, medium or thorough "
              "preset; ETC2 / EAC: one mode)", choices=values.ENCODER_QUALITIES),
        Param("zstd", int, 0, "Zstandard supercompression level of a .ktx2 output (0: none)",
              min=0, max=22),
    )


#: The formats of an ibl specular cube in KTX2 / DDS, ``auto``'s first: RGBA16F, since
#: bakery's BC6H (one region) errs up to 10% on the small, high-contrast mips of a sunlit
#: sky (``format: bc6h`` asks for it and the report gives that error).
IBL_TEXTURE_FORMATS = ("rgba16f",) + tuple(f for f in values.CUBE_TEXTURE_FORMATS
                                           if f != "rgba16f")


def _chain_needs_exr(params: dict, inputs: set, output: Path) -> str | None:
    if params["mips_in_file"] and not params["mips"]:
        return f"goes with {named('mips')}"
    if params["mips_in_file"] and output.suffix.lower() not in (".exr", ".ktx2", ".dds"):
        return (f"a mip chain in one file needs .exr, .ktx2 or .dds, not {output.suffix} "
                "(OpenImageIO writes no mipmapped TIFF or PNG)")
    return None


def _mip_filter_needs_mips(params: dict, inputs: set, output: Path) -> str | None:
    if not params["mips"] and (params["mip_filter"] != "box" or params["mip_wrap"]):
        return f"{named('mip_filter')} and {named('mip_wrap')} go with {named('mips')}"
    return None


def _ibl_outputs(output: Path, params: dict) -> list:
    files = values.cube_files(output, params["layout"], cube_levels(params["size"], True),
                         values.parse_face_names(params["face_names"]))
    files += [Path(params[n]) for n in ("sh", "irradiance") if params.get(n)]
    if params.get("sheen"):
        files += values.cube_files(Path(params["sheen"]), params["layout"],
                                   cube_levels(params["size"], True),
                                   values.parse_face_names(params["face_names"]))
    return files


def _lut_format(params: dict, inputs: set, output: Path) -> str | None:
    if output.suffix.lower() in (".jpg", ".jpeg", ".webp", ".hdr"):
        return f"a BRDF table is data: write .exr, .png (16-bit) or .ktx2, not {output.suffix}"
    return None


def _ggx_only(params: dict, inputs: set, output: Path) -> str | None:
    if params["multiple_scattering"] and params["model"] != "ggx":
        return f"goes with {named('model')} ggx (the sheen tables have one channel)"
    return None


def _sheen_cube_path(params: dict, inputs: set, output: Path) -> str | None:
    sheen = params.get("sheen")
    if not sheen:
        return None
    if Path(sheen).suffix.lower() not in values.EXTENSION_FORMATS and \
            not values.is_texture_container(sheen):
        return f"the sheen cube is written as the specular cube is: name it .exr, .png, " \
               f".ktx2 or .dds, not {sheen}"
    if params["layout"] == "exr-parts" and Path(sheen).suffix.lower() != ".exr":
        return f"{named('layout')} exr-parts writes one multi-part EXR: name it .exr, not {sheen}"
    if values.is_texture_container(sheen) != values.is_texture_container(output):
        return ("write the sheen cube as the specular cube is written: both .ktx2 / .dds, or "
                "both images of " + named("layout"))
    return None


def _texture_fits(allowed: tuple, kind: str):
    def check(params: dict, inputs: set, output: Path) -> str | None:
        problem = values.texture_format_problem(output, params["format"], allowed, kind)
        if problem is None and params["zstd"] and output.suffix.lower() != ".ktx2":
            return f"{named('zstd')} supercompresses KTX2 files only"
        if problem is None and values.is_texture_container(output) and \
                params.get("layout", "faces") != "faces":
            return ("a .ktx2 / .dds file holds the six faces itself: leave "
                    f"{named('layout')} at faces")
        return problem
    return Rule("format", check)


#: ASTC / ETC2 / EAC into a .dds output: an output error (exit 6) naming .ktx2.
def _ktx2_only(params: dict, inputs: set, output: Path) -> str | None:
    platform = params.get("platform", "desktop")
    if params["format"] == "auto" and platform != "desktop" and \
            output.suffix.lower() == ".dds":
        return (f"{named('platform')} {platform} writes ASTC, ETC2 or EAC, which DDS cannot "
                f"hold: write {output.stem}.ktx2 (or give {named('format')})")
    return values.texture_container_problem(output, params["format"])


KTX2_ONLY = Rule("output", _ktx2_only, error=OutputParamError)


MARGIN_MODE = Param("margin_mode", str, "extend", "what fills the padding: extend (each "
                    "chart's nearest covered texel), adjacent (beside a UV seam, the chart "
                    "across the seam, mirrored over the seam edge; docs/high-to-low.md)",
                    choices=("extend", "adjacent"))


ALLOW_LOSSY = Param("allow_lossy", bool, False, "accept a lossy file (JPEG, WebP, lossy EXR "
                    "compression) for a data map; the report gives the error as written")


def _png_path(name: str):
    def check(params: dict, inputs: set, output: Path) -> str | None:
        path = params.get(name)
        if path and Path(path).suffix.lower() not in values.EXTENSION_FORMATS:
            return f"'{name}' is written as an image: name it .png or .exr, not {path}"
        if path and name == "coverage":
            return values.data_format_problem(path, None, signed=False,
                                         allow_lossy=params.get("allow_lossy", False))
        return None
    return Rule(name, check, error=OutputParamError)


IMAGE_RULES = (Rule("depth", _depth_fits), Rule("compression", _compression_fits))

# ----------------------------------------------------------------------------- shared params

DEPTH = Param("depth", str, None, "sample type of the output", choices=values.DEPTH_CHOICES,
              nullable=True, default_text="PNG 8, EXR half")
COMPRESSION = Param("compression", str, None,
                    "fast, default or small; or EXR: none, rle, zips, zip, piz (lossless), "
                    "pxr24, b44, b44a, dwaa, dwab; PNG: zlib level 0-9", nullable=True,
                    parse=values.parse_compression,
                    default_text="default: EXR zip, 8-bit RGB(A) PNG fpng, other PNG isal 3")
SCALE = Param("scale", float, 1.0, "bump scale s: n = normalize(-s dh/du, -s dh/dv, 1)",
              min=-1e30, max=1e30, unit="height units per UV unit")
MESH_PARAMS = (
    Param("if_no_uvs", str, "unwrap", "a mesh without UVs is unwrapped first (parts without "
          "UVs: on their own, into the UV tile u 1..2), skipped (parts) or refused",
          choices=values.IF_NO_UVS),
    Param("part", str, None, "use only the parts (OBJ o/g, glTF nodes) named so; a glob "
          "like wheel*", nullable=True, default_text="all"),
    Param("uv_set", int, 0, "the UV set baked to (glTF TEXCOORD_n; other formats hold one)",
          min=0, max=15),
    Param("bitangent", str, "vertex", "vertex: B = w N x T at the corners, interpolated "
          "(the conventions; Unity, Unreal, glTF viewers); pixel: from the interpolated N and "
          "T (Blender's Cycles; a Substance/Marmoset option)",
          choices=values.BITANGENTS),
)
HEIGHT_PARAMS = (
    SCALE,
    Param("per_texel_strength", float, None,
          "compatibility mode (GIMP, Unity's importer): strength per texel slope; replaces "
          "scale and depends on resolution", min=-1e30, max=1e30, nullable=True),
    Param("kernel", str, "central", "derivative kernel, each normalised to slope per texel",
          choices=values.KERNELS),
    Param("border", str, "clamp", "border rule: wrap for tiling textures; printed in the report",
          choices=values.BORDERS),
    Param("green", str, "opengl", "green sign: opengl (+Y up) or directx (-Y)",
          choices=values.GREENS, aliases=("convention",)),
    Param("channel", str, "r", "the height channel (r is the first; luminance: Rec. 709 "
          "weights of the stored values)", choices=values.CHANNELS),
    Param("invert", bool, False, "negate the height (depth maps)"),
    Param("presmooth", float, 0.0, "Gaussian sigma applied to the height first: the remedy "
          "for 8-bit banding", min=0.0, max=values.MAX_PRESMOOTH, unit="texels"),
    Param("on_nonfinite", str, "fill", "NaN/Inf heights: fill from the nearest finite texel "
          "and count, or fail (exit 4)", choices=values.ON_NONFINITE),
)
FACE_NAMES = Param("face_names", str, "px,nx,py,ny,pz,nz",
                   "names of the six faces (+X,-X,+Y,-Y,+Z,-Z) in file and part names",
                   parse=values.parse_face_names)
COLORSPACE = Param("colorspace", str, "auto", "encoding of the input: auto = sRGB for "
                   "8/16-bit files tagged sRGB", choices=values.COLORSPACES)
ENV_PARAMS = (
    Param("longitude", str, "unity", "where the lat-long's longitude starts and which way it "
          "runs", choices=values.LONGITUDES, aliases=("convention",)),
    Param("rotate", float, 0.0, "turn the environment about +Y (+X towards -Z)", min=-1e6,
          max=1e6, unit="degrees"),
    FACE_NAMES, COLORSPACE,
)
READ_LAYOUT = Param("layout", str, "auto", "layout of the cube input (faces: CUBE_px.ext ... "
                    "exist)", choices=values.READ_LAYOUTS)
MIP_FILTER = Param("mip_filter", str, "box", "filter making each mip level from the one "
                   "above: box (exact footprint mean), triangle, kaiser, lanczos3, mitchell "
                   "(docs/mips.md)", choices=values.MIP_FILTERS)
MIP_WRAP = Param("mip_wrap", str, None, "how the mip filter reads past the edge: clamp, wrap "
                 "(tiling), mirror", choices=values.MIP_WRAPS, nullable=True,
                 default_text="clamp")

PRESET = Param("preset", str, None, "engine whose conventions set the defaults (green sign, "
               "packed layout, GPU format, docs/packing.md); options given explicitly win",
               choices=values.PRESETS, nullable=True, default_text="none")
PLATFORM = Param("platform", str, "desktop", "where a .ktx2 / .dds output runs: picks the "
                 "format auto writes (desktop BC, mobile ASTC / ETC2-EAC, web ETC2-EAC)",
                 choices=values.PLATFORMS)


UDIM_TILES = Param("udim_tiles", str, None, "UDIM tiles to bake, e.g. 1001,1002 (in a "
                   "recipe also a list, [1001, 1002]): every image output holds `<UDIM>` "
                   "(`normal.<UDIM>.png`) and one image is baked per tile (tile 1001 + "
                   "floor(u) + 10 floor(v), a triangle in the tile of its UV centroid, its UVs "
                   "shifted into the unit square); a triangle in a tile not listed, or a listed "
                   "tile with no triangle, is refused", nullable=True,
                   default_text="one image, no tiles", parse=values.parse_udim_tiles,
                   sequence=int)


def _udim_rule(tiled, single=None) -> Rule:
    """The rule of :data:`UDIM_TILES`: with ``udim_tiles`` every file of ``tiled(params,
    output)`` (what -> path: the op's images) holds ``<UDIM>``, without it none does; the
    files of ``single(params)`` (parameter -> path or None: one file for every tile) never
    hold it."""
    def check(params: dict, inputs: set, output: Path) -> str | None:
        token = values.UDIM_TOKEN
        files = tiled(params, output)
        marked = [what for what, path in files.items() if token in str(path)]
        if params["udim_tiles"] is None:
            if marked:
                return (f"{marked[0]} {files[marked[0]]} holds {token}: list the tiles it "
                        f"stands for in {named('udim_tiles')} (e.g. 1001,1002)")
            return None
        plain = [what for what in files if what not in marked]
        if plain:
            path = files[plain[0]]
            return (f"{plain[0]} {path} needs {token} in its name, as every image is baked "
                    f"once per tile (e.g. {path.stem}.{token}{path.suffix})")
        for name, path in (single(params) if single else {}).items():
            if path and token in str(path):
                return f"{named(name)} is one file for every tile: it takes no {token}"
        return None
    return Rule("udim_tiles", check, labelled=True)


def _udim_files(paths: list, params: dict) -> list:
    """``paths``, each holding the ``<UDIM>`` token given once per tile of ``udim_tiles``
    (tile by tile, in the order of ``paths``)."""
    if not params.get("udim_tiles"):
        return list(paths)
    tiles = values.parse_udim_tiles(params["udim_tiles"])
    return [values.udim_path(path, tile) if values.UDIM_TOKEN in str(path) else Path(path)
            for path in paths for tile in tiles]


# ----------------------------------------------------------------------------- outputs


def _normal_outputs(output: Path, params: dict) -> list:
    if values.is_texture_container(output) or params.get("mips_in_file"):
        return [output]                  # one KTX2 / DDS file holds the whole chain
    return [output] + ([MipFamily(output)] if params.get("mips") else [])


def _map_chain_exr(files) -> str | None:
    """With ``mips_in_file`` every map file that holds a chain must be an EXR."""
    for what, path in files:
        if path.suffix.lower() != ".exr":
            return (f"a mip chain in one file needs .exr, not {path.suffix} ({what}; "
                    "OpenImageIO writes no mipmapped TIFF or PNG)")
    return None


def _object_chain_exr(params: dict, inputs: set, output: Path) -> str | None:
    if params["mips_in_file"] and not params["mips"]:
        return f"goes with {named('mips')}"
    return _map_chain_exr([("the normal map", output)]) if params["mips_in_file"] else None


def _object_normal_outputs(output: Path, params: dict) -> list:
    chain = params.get("mips") and not params.get("mips_in_file")
    maps = _udim_files([output], params)
    return maps + ([MipFamily(path) for path in maps] if chain else []) + (
        _udim_files([Path(params["coverage"])], params) if params.get("coverage") else [])


OBJECT_NORMAL_UDIM = _udim_rule(
    lambda params, output: {"output": output, **({"coverage": Path(params["coverage"])}
                                                 if params["coverage"] else {})})


def _udim_outputs(output: Path, params: dict) -> list:
    return _udim_files([output], params)


#: The mip parameters of ``normal`` in both spaces (one declaration: one command).
NORMAL_MIP_PARAMS = (
    Param("mips", bool, False, "also write OUT_mip1.ext ... down to 1x1 (level i: "
          "max(1, N >> i) per side), each level filtered from the one above (mip_filter; "
          "box: the average of its footprint) and renormalised; object space: from the "
          "padded map"),
    Param("mips_in_file", bool, False, "with mips: the whole chain in OUT itself, a "
          "tiled mipmapped EXR (a tangent-space KTX2 or DDS output always holds it)"),
    MIP_FILTER, dataclasses.replace(MIP_WRAP, default_text="tangent space: wrap with "
                                    "border wrap, else clamp; object space: clamp"),
)
#: The parameters of an op whose maps may also be written with their mip chains (each
#: made by :func:`bakery.ops.mips.mip_chain` from the padded level 0, as the kind of data
#: its map holds).
MAP_MIP_PARAMS = (
    Param("mips", bool, False, "also write each map's mip chain, MAP_mip1.ext ... down to "
          "1x1 (level i: max(1, N >> i) per side), made from the padded map as the data it "
          "holds (normals renormalised, sRGB colour in linear light; the ray-fail map: level 0 "
          "only; docs/mips.md)"),
    Param("mips_in_file", bool, False, "with mips: each chain in its map file itself, a "
          "tiled mipmapped EXR"),
    MIP_FILTER, MIP_WRAP,
)


def _with_extra(*names: str):
    def outputs(output: Path, params: dict) -> list:
        return [output] + [Path(params[n]) for n in names if params.get(n)]
    return outputs


def cube_levels(size: int, mips: bool) -> int:
    """Mip levels of a cube with faces of ``size``: down to 1x1 (``N >> i``) when mips."""
    from bakery.ops.mips import level_count

    return level_count(size, size) if mips else 1


def _cube_outputs(output: Path, params: dict) -> list:
    return values.cube_files(output, params["layout"], cube_levels(params["size"], params["mips"]),
                        values.parse_face_names(params["face_names"]))


def _parts_need_exr(params: dict, inputs: set, output: Path) -> str | None:
    if params["layout"] == "exr-parts" and output.suffix.lower() != ".exr":
        return (f"{named('layout')} exr-parts writes one multi-part EXR: name the output "
                f".exr, not {output}")
    return None


def _even_width(params: dict, inputs: set, output: Path) -> str | None:
    if params["width"] is not None and params["width"] % 2:
        return ("must be even (a lat-long image is twice as wide as high), not "
                f"{params['width']}")
    return None


def _samples_need_supersample(params: dict, inputs: set, output: Path) -> str | None:
    if params["samples"] is not None and params["filter"] in ("bilinear", "area"):
        return (f"{named('samples')} applies to {named('filter')} supersample (or auto), not "
                f"{params['filter']}")
    return None


def _one_normal_source(params: dict, inputs: set, output: Path) -> str | None:
    if "height" in inputs and "tangent_map" in inputs:
        return "give a height map or a tangent-space map, not both"
    return None


#: The maps ``transfer`` bakes (``map``, and ``NAME_output`` for more), in the order they are
#: baked and reported, with the kind of data each holds.
TRANSFER_MAPS: dict[str, str] = {
    "normal": "normal", "object-normal": "object-normal", "ao": "data",
    "bent-normal": "normal", "thickness": "data", "curvature": "signed", "height": "signed",
    "position": "signed", "texture": "colour", "ray-fail": "data", "id": "colour",
    "vertex-color": "colour", "cavity": "data"}
#: Sub-sample counts ``transfer`` takes (``samples``): the squares up to 64.
TRANSFER_SAMPLES = tuple(k * k for k in range(1, 9))
#: How ``transfer`` pushes the low mesh out into a cage (``cage_normals``).
CAGE_NORMALS = ("averaged", "split")
#: Kinds stored with a sign (EXR raw; integer files through a documented range).
SIGNED_KINDS = ("normal", "object-normal", "signed")


def _transfer_param(m: str) -> str:
    return choice_output(m)


def _transfer_outputs(output: Path, params: dict) -> list:
    chains = [] if params.get("mips_in_file") else [
        MipFamily(path) for path in _udim_files(_transfer_chain_files(output, params), params)]
    return _udim_files([output] + [Path(params[_transfer_param(m)]) for m in TRANSFER_MAPS
                                   if params.get(_transfer_param(m))], params) + chains + (
        [Path(params["cage_out"])] if params.get("cage_out") else [])


def _transfer_chain_files(output: Path, params: dict) -> list:
    """The map files that get a mip chain with ``mips``: all but the ray-fail map (codes,
    written as level 0 only)."""
    if not params.get("mips"):
        return []
    return [path for m, path in _transfer_files(params, output).items() if m != "ray-fail"]


def _transfer_chain_exr(params: dict, inputs: set, output: Path) -> str | None:
    if params["mips_in_file"] and not params["mips"]:
        return f"goes with {named('mips')}"
    if not params["mips_in_file"]:
        return None
    return _map_chain_exr([(f"map '{m}'", path) for m, path in
                           _transfer_files(params, output).items() if m != "ray-fail"])


def _transfer_files(params: dict, output: Path) -> dict:
    files = {params["map"]: output}
    files.update({m: Path(params[_transfer_param(m)]) for m in TRANSFER_MAPS
                  if params.get(_transfer_param(m))})
    return files


def _transfer_extensions(params: dict, inputs: set, output: Path) -> str | None:
    for m, path in _transfer_files(params, output).items():
        if not path.suffix or path.suffix.lower() in _MESH_EXTENSIONS:
            return f"map '{m}' output {path} needs an image extension (.png, .exr, .tif)"
        if values.is_texture_container(path):
            return f"map '{m}': write .png, .exr or .tif, not {path.suffix}"
    return None


def _transfer_maps(params: dict, inputs: set, output: Path) -> str | None:
    if params.get(_transfer_param(params["map"])):
        return (f"map '{params['map']}' goes to the output already: leave "
                f"{named(_transfer_param(params['map']))} out (or choose another "
                f"{named('map')})")
    if "cage" in inputs and params["cage_offset"] is not None:
        return f"give a {named('cage')} mesh or {named('cage_offset')}, not both"
    wants_texture = params["map"] == "texture" or params.get("texture_output")
    if wants_texture and "texture" not in inputs:
        return ("the texture map carries a texture of the high mesh over: give it with "
                f"{named('texture')}")
    if "texture" in inputs and not wants_texture:
        return f"{named('texture')} goes with the texture map ({named('map')} texture)"
    for m, path in _transfer_files(params, output).items():
        problem = values.data_format_problem(path, params.get("compression"),
                                        signed=TRANSFER_MAPS[m] in SIGNED_KINDS,
                                        allow_lossy=params.get("allow_lossy", False))
        if problem:
            return f"map '{m}': {problem}"
    return None


def _transfer_samples(params: dict, inputs: set, output: Path) -> str | None:
    if params["samples"] not in TRANSFER_SAMPLES:
        return (f"{params['samples']} is not a square; take one of "
                f"{', '.join(map(str, TRANSFER_SAMPLES))}")
    return None


def _transfer_cage_normals(params: dict, inputs: set, output: Path) -> str | None:
    if params["cage_normals"] is not None and params["cage_offset"] is None:
        return f"shapes the cage of {named('cage_offset')}: give both"
    return None


TRANSFER_UDIM = _udim_rule(
    lambda params, output: {f"map '{m}' output": path
                            for m, path in _transfer_files(params, output).items()},
    lambda params: {"cage_out": params["cage_out"]})


def _transfer_cage_out(params: dict, inputs: set, output: Path) -> str | None:
    if params["cage_out"] and "cage" not in inputs and params["cage_offset"] is None:
        return (f"writes the cage the rays start from: give {named('cage_offset')} (or a "
                f"{named('cage')} mesh)")
    return None


def _transfer_match(value) -> None:
    from bakery.ops.groups import parse_match

    parse_match(value)


def _transfer_cage_file(params: dict, inputs: set, output: Path) -> str | None:
    if params["cage_out"] and Path(params["cage_out"]).suffix.lower() not in (".obj", ".ply"):
        return f"needs a mesh extension (.obj, .ply), not {params['cage_out']}"
    return None


def _mips_outputs(output: Path, params: dict) -> list:
    if values.is_texture_container(output) or params.get("mips_in_file"):
        return [output]                  # one KTX2 / DDS / tiled EXR holds the whole chain
    return [output, MipFamily(output)]


def _mips_cutoff(params: dict, inputs: set, output: Path) -> str | None:
    if params["alpha_cutoff"] is not None and params["kind"] not in ("auto", "alpha-cutout"):
        return f"goes with {named('kind')} alpha-cutout, not {params['kind']}"
    return None


def _mips_roughness(params: dict, inputs: set, output: Path) -> str | None:
    if "roughness_from" in inputs and params["kind"] not in ("auto", "roughness"):
        return f"goes with {named('kind')} roughness, not {params['kind']}"
    return None


def _mips_one_file(params: dict, inputs: set, output: Path) -> str | None:
    if params["mips_in_file"] and output.suffix.lower() not in (".exr", ".ktx2", ".dds"):
        return (f"a mip chain in one file needs .exr, .ktx2 or .dds, not {output.suffix} "
                "(OpenImageIO writes no mipmapped TIFF or PNG)")
    return None


#: The formats a ``mips`` chain may be stored in (which fits which kind: docs/mips.md).
MIPS_TEXTURE_FORMATS = ("bc7_srgb",) + tuple(f for f in values.TEXTURE_FORMATS
                                             if f not in ("auto", "bc7_srgb"))


#: What ``pack``'s channel slots and map slots are for.
_PACK_SLOT_HELP = {
    "r": "red channel: FILE[:CHANNEL][:invert] or a constant in 0..1",
    "g": "green channel: FILE[:CHANNEL][:invert] or a constant in 0..1",
    "b": "blue channel: FILE[:CHANNEL][:invert] or a constant in 0..1",
    "a": "alpha channel: FILE[:CHANNEL][:invert] or a constant in 0..1",
    "occlusion": "ambient-occlusion map for the preset's occlusion channel (default 1)",
    "roughness": "roughness map for the preset's roughness (Unity: smoothness = 1 - "
                 "roughness) channel (default 1)",
    "metallic": "metallic map for the preset's metallic channel (default 0)",
    "detail": "detail mask for the unity preset's B channel (default 1)",
}
def _pack_roughness_from(params: dict, inputs: set, output: Path) -> str | None:
    if "roughness_from" not in inputs:
        return None
    if not params["mips"]:
        return f"widens the roughness of the mip levels: give {named('mips')}"
    if params["preset"] is None:
        return (f"widens the preset's roughness channel: give {named('preset')} (and "
                f"{named('roughness')})")
    return None


PACK_TEXTURE_FORMATS = ("bc7", "rgba8", "bc7_srgb", "rgba8_srgb", "bc4", "bc5") + tuple(
    f for f in values.KTX2_ONLY_FORMATS)


def _pack_sources(params: dict, inputs: set) -> dict:
    return {s: params[f"{s}_pick"] for s in _PACK_SLOT_HELP
            if s in inputs or params[f"{s}_pick"] is not None}


def _pack_slot(slot: str):
    """A channel or map slot of ``pack`` given sensibly: a file or a constant (not both, a
    channel only of a file), a map only with a preset whose layout has it."""
    def check(params: dict, inputs: set, output: Path) -> str | None:
        pick, preset = params[f"{slot}_pick"], params["preset"]
        if slot not in inputs and pick is None:
            return None
        constant = values.parse_pick(pick or "")[2]
        if slot in inputs and constant is not None:
            return (f"give a file or a constant, not both ({named(slot + '_pick')} is "
                    f"{pick})")
        if slot not in inputs and constant is None:
            return f"{named(slot + '_pick')} {pick} picks a channel of a file: give the file"
        if slot in presets.ROLES and preset is None:
            return f"a map of an engine layout: set {named('preset')}"
        if slot in presets.ROLES and slot not in {r for r, _ in presets.LAYOUTS[preset]}:
            return f"the {preset} preset packs no {slot} map: leave it out"
        return None
    return Rule(slot, check, labelled=True)


def _pack_something(params: dict, inputs: set, output: Path) -> str | None:
    if not _pack_sources(params, inputs) and params["preset"] is None:
        return (f"nothing to pack: give channels ({named('r')} FILE[:CHANNEL], "
                f"{named('g')} 0.5, ...) or a {named('preset')} with its maps")
    return None


def _size_needs_resize(params: dict, inputs: set, output: Path) -> str | None:
    if params["resize"] is None and params["size"] is not None:
        return f"resizes the inputs: set {named('resize')} nearest, bilinear or box"
    return None


def _pack_count(params: dict, inputs: set) -> int:
    return len(presets.pack_layout(params["preset"], _pack_sources(params, inputs)))


def _pack_format_holds(params: dict, inputs: set, output: Path) -> str | None:
    stored = presets.FORMAT_CHANNELS.get(params["format"], 4)
    count = _pack_count(params, inputs) if values.is_texture_container(output) else 0
    if count > stored:
        return (f"{params['format']} stores {stored} channel(s) and the packed map has "
                f"{count}: choose another {named('format')} (auto picks one)")
    return None


# ----------------------------------------------------------------------------- the ops

OPS: dict[str, OpSpec] = {op.name: op for op in (
    OpSpec(
        "normal", "height map -> tangent-space normal map",
        slots=(Slot("height", "image", help="height map"),),
        params=HEIGHT_PARAMS + (
            Param("xy", bool, False, "store X and Y only (engines rebuild Z); PNG cannot hold "
                  "two colour channels, so B is 0 there"),
            *NORMAL_MIP_PARAMS, DEPTH, COMPRESSION, ALLOW_LOSSY,
            *texture_params(values.NORMAL_TEXTURE_FORMATS, "normal maps"), PRESET, PLATFORM),
        rules=(Rule("kernel", _spectral_wraps, SPECTRAL_HINT), _image_output("normal map"), _data_output(True),
               _texture_fits(values.NORMAL_TEXTURE_FORMATS, "normal maps"), KTX2_ONLY,
               Rule("mips_in_file", _chain_needs_exr, labelled=True),
               Rule("mip_filter", _mip_filter_needs_mips)) + IMAGE_RULES,
        implied=presets.implied_green,
        outputs=_normal_outputs, kind="normal", run="bakery.bakes.normals:bake_normal",
        output_help="normal map: .png unsigned (n+1)/2, .exr signed, .tif, ...",
        command="normal", mode=("space", "tangent"),
        examples=(
            Example('bakery normal recipes/demo/height.png -o out/normal.png --scale 0.05 '
                    '--border wrap',
                    'A tangent-space normal map of the tiling height as an 8-bit PNG storing (n + '
                    '1) / 2, green up (OpenGL).'),
            Example('bakery normal recipes/demo/height.png -o out/normal_directx.png --scale '
                    '0.05 --border wrap --green directx',
                    "The same map with DirectX's green sign (-Y), as Unreal and DirectX engines "
                    'expect.'),
            Example('bakery normal recipes/demo/height.png -o out/normal.ktx2 --scale 0.05 '
                    '--border wrap --format bc5 --mips',
                    'A BC5 (two-channel) KTX2 texture holding the whole mip chain in the one '
                    'file.'),
            Example('bakery normal recipes/demo/height.png -o out/normal.exr --scale 0.05 '
                    '--border wrap --presmooth 1 --mips',
                    'A signed half-float EXR, smoothed by 1 texel against banding, and its mips '
                    'out/normal_mip1.exr ... down to 1 x 1.'))),
    OpSpec(
        "mips", "any texture -> its mip chain, made for what it holds (colour, normals, data, "
                "roughness, alpha cutout)",
        slots=(Slot("image", "image", help="texture: PNG, EXR, TIFF, JPEG, or a KTX2 / DDS "
                    "bakery reads"),
               Slot("roughness_from", "image", required=False, positional=False,
                    help="normal map (same size) whose variance widens the roughness")),
        params=(
            Param("kind", str, "auto", "what the texture holds; auto decides from the file "
                  "(name, tags, content: docs/mips.md) and the report says why",
                  choices=("auto",) + values.MIP_KINDS),
            MIP_FILTER, MIP_WRAP,
            Param("alpha_cutoff", float, None, "alpha-test cutoff whose coverage every level "
                  "keeps", min=0.001, max=1.0, nullable=True,
                  default_text="0.5 with kind alpha-cutout"),
            Param("alpha_weighted", bool, False, "filter the colour weighted by alpha (colour "
                  "times alpha filtered, divided by the filtered alpha: NVTT's transparency "
                  "mode), so transparent texels' colour does not bleed into visible ones; "
                  "colour and alpha-cutout images with alpha"),
            Param("colorspace", str, "auto", "encoding of a colour input: auto = sRGB for "
                  "files tagged sRGB and untagged 8/16-bit files", choices=values.COLORSPACES),
            Param("levels", int, 0, "levels written, level 0 included (0: down to 1x1)",
                  min=0, max=32),
            Param("mips_in_file", bool, False, "the whole chain in OUT itself, a tiled "
                  "mipmapped EXR (KTX2 and DDS outputs always hold it)"),
            DEPTH, COMPRESSION,
            Param("allow_lossy", bool, False, "accept a lossy file (JPEG, WebP, lossy EXR "
                  "compression) for a chain of normals, data, roughness or alpha cutout "
                  "(colour chains may be lossy); the report gives each level's error as "
                  "written"),
            *texture_params(MIPS_TEXTURE_FORMATS, "sRGB colour on the desktop (bc5 "
                            "normals, bc4 one channel, rgba16f float, bc7 other; the "
                            "platform's otherwise)"), PLATFORM),
        rules=(Rule("alpha_cutoff", _mips_cutoff, labelled=True),
               Rule("roughness_from", _mips_roughness, labelled=True),
               Rule("mips_in_file", _mips_one_file, labelled=True), _image_output("mip chain"),
               _texture_fits(MIPS_TEXTURE_FORMATS, "mip chains"), KTX2_ONLY) + IMAGE_RULES,
        outputs=_mips_outputs,
        kind=lambda params: {"normal": "normal", "color": "colour",
                             "alpha-cutout": "colour"}.get(params.get("kind"), "data"),
        run="bakery.bakes.mips:bake_mips",
        output_help="level 0 (.png, .exr, .tif) and OUT_mip1.ext ...; .ktx2 / .dds: one file",
        command="mips",
        examples=(
            Example('bakery mips out/normal.png -o out/normal_kaiser.png --mip-filter kaiser '
                    '--mip-wrap wrap',
                    "The mips of `bakery normal`'s first example (a normal map by its content), "
                    'Kaiser-filtered as tiling and renormalised: out/normal_kaiser_mip1.png ... '
                    '1 x 1.'),
            Example('bakery mips recipes/demo/height.png -o out/height_mips.ktx2 --mip-filter '
                    'lanczos3 --mip-wrap wrap',
                    'The 16-bit height (one channel: data) and its Lanczos-3 mips in one BC4 '
                    'KTX2.'),
            Example('bakery mips out/preview.png -o out/preview_mips.ktx2 --format rgba8_srgb',
                    "The sRGB picture of `bakery preview`'s first example and its mips, "
                    'averaged in linear light, in one RGBA8 sRGB KTX2.'))),
    OpSpec(
        "normal_object", "object-space normal map through a mesh's tangent frames",
        slots=(Slot("height", "image", required=False,
                    help="height map (else --tangent-map, else the mesh's own normals); with "
                    "--udim-tiles one map for every tile, or `NAME.<UDIM>.ext` one per tile",
                    udim="may"),
               Slot("mesh", "mesh", positional=False,
                    help="mesh (OBJ, PLY, glTF/GLB, STL, OFF)"),
               Slot("tangent_map", "image", required=False, positional=False,
                    help="convert this tangent-space normal map instead of a height (with "
                    "--udim-tiles as the height)", udim="may")),
        params=HEIGHT_PARAMS + (
            Param("size", int, None, "bake size", min=1, max=values.MAX_SIDE, unit="texels",
                  nullable=True, default_text="the input map's, else 1024"),
            Param("padding", int, 8, "edge padding around charts (-1: fill all background)",
                  min=-1, max=4096, unit="texels"),
            MARGIN_MODE,
            Param("axes", str, "x,y,z", "the mesh axes stored as R,G,B, e.g. x,z,-y",
                  parse=values.parse_axes),
            Param("supersample", int, 1, "K x K samples per texel", min=1, max=8),
            *MESH_PARAMS,
            Param("coverage", str, None, "also write the coverage mask (1 = covered texel) "
                  "to this image", nullable=True, writes=True, kind="data"),
            UDIM_TILES, *NORMAL_MIP_PARAMS, DEPTH, COMPRESSION, ALLOW_LOSSY),
        rules=(Rule("tangent_map", _one_normal_source), OBJECT_NORMAL_UDIM,
               Rule("kernel", _spectral_wraps, SPECTRAL_HINT), _image_output("normal map"), _data_output(True),
               _png_path("coverage"), Rule("mips_in_file", _object_chain_exr, labelled=True),
               Rule("mip_filter", _mip_filter_needs_mips)) + IMAGE_RULES,
        outputs=_object_normal_outputs, kind="object-normal", run="bakery.bakes.normals:bake_object_normal",
        output_help="normal map: .png unsigned (n+1)/2, .exr signed, .tif, ...",
        command="normal", mode=("space", "object"),
        examples=(
            Example('bakery normal --space object recipes/demo/height.png --mesh '
                    'recipes/demo/pebble.obj -o out/pebble_object.png --scale 0.05 --size 128',
                    'A 128 x 128 object-space normal map of the pebble bumped by the height, (n + '
                    '1) / 2 in a PNG.'),
            Example('bakery normal --space object --mesh recipes/demo/pebble.obj -o '
                    'out/pebble_object_zup.exr --size 64 --axes x,z,-y --coverage '
                    'out/pebble_coverage.png',
                    "The pebble's own normals in Z-up axes (R, G, B = x, z, -y) as a signed EXR, "
                    'and the mask of the texels its UVs cover.'))),
    OpSpec(
        "object_to_tangent", "object-space normal map -> tangent-space map for a mesh",
        slots=(Slot("object_map", "image", help="object-space normal map in the mesh's UVs "
                    "(with --udim-tiles: `NAME.<UDIM>.ext`, one map per tile)", udim="must"),
               Slot("mesh", "mesh", positional=False,
                    help="mesh (OBJ, PLY, glTF/GLB, STL, OFF)")),
        params=(
            Param("axes", str, "x,y,z", "the mesh axes the map stores as R,G,B, e.g. x,z,-y",
                  parse=values.parse_axes),
            Param("green", str, "opengl", "green sign of the output: opengl (+Y up) or "
                  "directx (-Y)", choices=values.GREENS, aliases=("convention",)),
            Param("padding", int, 8, "edge padding around charts (-1: fill all background)",
                  min=-1, max=4096, unit="texels"),
            *MESH_PARAMS, UDIM_TILES, DEPTH, COMPRESSION, ALLOW_LOSSY),
        rules=(_image_output("normal map"), _data_output(True),
               _udim_rule(lambda params, output: {"output": output})) + IMAGE_RULES,
        outputs=_udim_outputs, kind="normal", run="bakery.bakes.normals:bake_object_to_tangent",
        output_help="tangent-space normal map (the object map's size)",
        command="object-to-tangent",
        examples=(
            Example('bakery object-to-tangent out/pebble_object.png --mesh '
                    'recipes/demo/pebble.obj -o out/pebble_tangent.png',
                    'The tangent-space map (MikkTSpace frames) of the object-space map baked by '
                    "`bakery normal --space object`'s first example."),
            Example('bakery object-to-tangent out/pebble_object.png --mesh '
                    'recipes/demo/pebble.obj -o out/pebble_tangent_directx.png --green '
                    'directx --padding 4',
                    "The same with DirectX's green sign (-Y) and 4 texels of padding around the "
                    'charts.'))),
    OpSpec(
        "tangents", "the mesh as GLB with its MikkTSpace tangents (glTF TANGENT)",
        slots=(Slot("mesh", "mesh", help="mesh (OBJ, PLY, glTF/GLB, STL, OFF)"),),
        params=MESH_PARAMS[:3],
        rules=(Rule("output", _glb_output, error=OutputParamError),),
        kind="mesh", run="bakery.bakes.normals:bake_tangents",
        output_help="mesh with tangents (.glb)", command="tangents",
        examples=(
            Example('bakery tangents recipes/demo/pebble.obj -o out/pebble.glb',
                    'The pebble as glTF binary with its MikkTSpace tangents (TANGENT), as a '
                    'viewer or engine reads them.'),
            Example('bakery tangents out/pebble_uv.obj -o out/pebble_uv.glb',
                    "The same for the pebble unwrapped by `bakery unwrap`'s first example."))),
    OpSpec(
        "unwrap", "UV atlas with xatlas",
        slots=(Slot("mesh", "mesh", help="mesh to unwrap"),),
        params=(
            Param("resolution", int, 1024, "atlas size; UVs are expressed in exactly this size",
                  min=0, max=values.MAX_SIDE, unit="texels"),
            Param("padding", int, 2, "texels between charts", min=0, max=values.MAX_CHART_PADDING,
                  unit="texels"),
            Param("texels_per_unit", float, 0.0, "texel density in the mesh's unit box "
                  "(0: fit the resolution)", min=0.0, max=1e9),
            Param("rotate", bool, True, "rotate charts for a tighter pack"),
            Param("brute_force", bool, False, "slower, tighter packing"),
            Param("max_chart_area", float, 0.0, "largest chart area in the unit box "
                  "(0: no limit)", min=0.0, max=1e9),
            Param("block_align", bool, False, "align charts to 4x4 texel blocks"),
            Param("timeout", float, 600.0, "time xatlas may run (in a child process)",
                  min=0.001, max=1e6, unit="seconds"),
            Param("preview", str, None, "also write a PNG picture of the UV layout",
                  nullable=True, writes=True, kind="colour")),
        rules=(Rule("output", _mesh_output, error=OutputParamError), _png_path("preview")),
        outputs=_with_extra("preview"), kind="mesh", run="bakery.bakes.meshes:bake_unwrap",
        output_help="unwrapped mesh (.obj, .ply, .glb)", command="unwrap",
        examples=(
            Example('bakery unwrap recipes/demo/pebble.obj -o out/pebble_uv.obj --resolution '
                    '128 --preview out/pebble_uv.png',
                    'The pebble with a new xatlas UV atlas packed for a 128 x 128 map, and a PNG '
                    'picture of the layout.'),
            Example('bakery unwrap recipes/demo/pebble.obj -o out/pebble_uv_blocks.glb '
                    '--resolution 64 --padding 4 --block-align',
                    'A 64 x 64 atlas as glTF binary, charts 4 texels apart and aligned to the 4 x '
                    '4 blocks of compressed textures.'))),
    OpSpec(
        "displace", "p' = p + s (h - midlevel) n along the welded normals",
        slots=(Slot("mesh", "mesh", help="mesh with UVs"),
               Slot("height", "image", help="height map")),
        params=(
            Param("scale", float, REQUIRED, "s in p' = p + s (h - midlevel) n", min=-1e30,
                  max=1e30, unit="mesh units per height unit"),
            Param("midlevel", float, 0.0, "the height that does not move", min=-1e30, max=1e30),
            Param("subdivide", float, None, "first split triangles until no edge is longer "
                  "than this", min=1e-12, max=1e30, unit="mesh units", nullable=True),
            Param("border", str, "clamp", "how the height is sampled beyond its border",
                  choices=values.BORDERS),
            Param("channel", str, "r", "the height channel", choices=values.CHANNELS),
            Param("invert", bool, False, "negate the height")),
        rules=(Rule("output", _mesh_output, error=OutputParamError),),
        kind="mesh", run="bakery.bakes.meshes:bake_displace",
        output_help="displaced mesh (.obj, .ply, .glb)", command="displace",
        examples=(
            Example('bakery displace recipes/demo/pebble.obj recipes/demo/height.png -o '
                    'out/pebble_displaced.obj --scale 0.05 --midlevel 0.5',
                    'The pebble with each vertex moved 0.05 (h - 0.5) along its normal, as OBJ.'),
            Example('bakery displace recipes/demo/pebble.obj recipes/demo/height.png -o '
                    'out/pebble_displaced.ply --scale 0.05 --midlevel 0.5 --subdivide 0.1 '
                    '--border wrap',
                    'The same after splitting triangles to edges of at most 0.1, sampling the '
                    'height as tiling, as PLY.'))),
    OpSpec(
        "cubemap", "lat-long panorama -> cube map",
        slots=(Slot("latlong", "image", help="lat-long (equirectangular) panorama, 2:1",
                    aliases=("equirect",)),),
        params=(
            Param("size", int, REQUIRED, "face size N", min=1, max=values.MAX_SIDE, unit="texels"),
            Param("layout", str, "faces", "faces: OUT_px.ext ... OUT_nz.ext; crosses, strips, "
                  "or one multi-part EXR", choices=values.LAYOUTS),
            Param("filter", str, "auto", "auto picks by the source/face size ratio and says "
                  "which", choices=values.FILTERS),
            Param("samples", int, None, "samples per axis for filter supersample", min=1,
                  max=values.MAX_CUBE_SAMPLES, nullable=True, default_text="from the ratio, or 4"),
            Param("mips", bool, False, "also write the mip chain (solid-angle weighted)"),
            Param("depth", str, None, "PNG 8/16 (sRGB), EXR half/float (linear)",
                  choices=values.DEPTH_CHOICES, nullable=True, default_text="PNG 8, EXR half"),
            COMPRESSION, *texture_params(values.CUBE_TEXTURE_FORMATS, "cube maps"))
        + ENV_PARAMS,
        rules=(Rule("layout", _parts_need_exr), Rule("samples", _samples_need_supersample),
               _image_output("cube map"), _texture_fits(values.CUBE_TEXTURE_FORMATS, "cube maps"),
               KTX2_ONLY)
        + IMAGE_RULES,
        outputs=_cube_outputs, kind="radiance", run="bakery.bakes.environment:bake_cubemap",
        output_help="cube map; with layout faces, OUT_px.ext ... OUT_nz.ext",
        command="cubemap",
        examples=(
            Example('bakery cubemap recipes/demo/sky.exr -o out/sky.exr --size 64',
                    'Six 64 x 64 faces out/sky_px.exr ... out/sky_nz.exr in linear half float.'),
            Example('bakery cubemap recipes/demo/sky.exr -o out/sky_cross.exr --size 64 '
                    '--layout hcross',
                    'The cube as one horizontal-cross EXR.'),
            Example('bakery cubemap recipes/demo/sky.exr -o out/sky_cube.ktx2 --size 64 '
                    '--mips --format bc6h',
                    'A BC6H cube-map KTX2 holding the six faces and their mip chain.'),
            Example('bakery cubemap recipes/demo/sky.exr -o out/sky_gltf.png --size 32 '
                    '--layout vcross --longitude gltf',
                    "A vertical-cross sRGB PNG, reading the panorama with glTF's longitude."))),
    OpSpec(
        "latlong", "cube map -> lat-long panorama",
        slots=(Slot("cube", "cube", help="cube map in any layout"),),
        params=(
            READ_LAYOUT,
            Param("width", int, None, "output width", min=2, max=4 * values.MAX_SIDE, unit="texels",
                  nullable=True, default_text="4 x face size"),
            Param("samples", int, 2, "samples per axis in each output texel", min=1,
                  max=values.MAX_LATLONG_SAMPLES),
            DEPTH, COMPRESSION) + ENV_PARAMS,
        rules=(Rule("width", _even_width, labelled=True), _image_output("lat-long")) + IMAGE_RULES,
        kind="radiance", run="bakery.bakes.environment:bake_latlong",
        output_help="lat-long image (.exr linear, .png sRGB)", aliases=("equirect",),
        examples=(
            Example('bakery latlong out/sky_cross.exr -o out/sky_latlong.exr',
                    'The 256 x 128 panorama (4 x the face size) back from the cross of `bakery '
                    "cubemap`'s second example."),
            Example('bakery latlong out/sky.exr --layout faces -o out/sky_latlong.png --width '
                    '128 --samples 1',
                    "A 128 x 64 sRGB PNG from the six faces of `bakery cubemap`'s first example, "
                    'one sample per texel.'))),
    OpSpec(
        "preview", "mirror sphere under a cube map (r = 2 (v.n) n - v)",
        slots=(Slot("cube", "cube", help="cube map in any layout"),
               Slot("normal_map", "image", required=False, positional=False,
                    help="tangent-space normal map to bump the sphere with")),
        params=(
            READ_LAYOUT,
            Param("size", int, 512, "image size", min=values.MIN_PREVIEW, max=values.MAX_PREVIEW,
                  unit="texels"),
            Param("green", str, "opengl", "green sign of the normal map",
                  choices=values.GREENS, aliases=("normal_convention",)),
            Param("tiles", int, 4, "repeats of the normal map around the sphere", min=1, max=64),
            Param("exposure", float, 0.0, "exposure", min=-64.0, max=64.0, unit="EV stops"),
            FACE_NAMES, COLORSPACE),
        rules=(_image_output("preview"),),
        kind="colour", run="bakery.bakes.environment:bake_preview",
        output_help="image (.png tone-mapped sRGB, .exr linear radiance)", command="preview",
        examples=(
            Example('bakery preview out/sky_cross.exr -o out/preview.png --size 128',
                    'A 128 x 128 picture of a mirror sphere lit by the cross of `bakery '
                    "cubemap`'s second example, tone-mapped to sRGB."),
            Example('bakery preview out/sky_cross.exr --normal-map out/normal.png -o '
                    'out/preview_bumped.png --size 128 --tiles 2 --exposure -1',
                    "The sphere bumped by the normal map of `bakery normal`'s first example, "
                    'repeated twice around it, one stop darker.'))),
    OpSpec(
        "ibl", "prefiltered specular cube map (GGX), SH and irradiance for image-based lighting",
        slots=(Slot("source", "image", help="lat-long panorama (2:1) or a cube map in any "
                    "layout bakery reads"),),
        params=(
            Param("size", int, REQUIRED, "face size N of the specular cube (mips to 1x1)",
                  min=1, max=values.MAX_SIDE, unit="texels"),
            Param("roughness_map", str, "gltf", "roughness of each mip: gltf r = m/(n-1), "
                  "filament, unity, unreal; written into the metadata", choices=values.ROUGHNESS_MAPS),
            Param("samples", int, 1024, "GGX samples per texel (filtered importance sampling)",
                  min=1, max=65536),
            Param("check", int, 8, "directions per mip checked against the brute-force "
                  "reference (0: none); their error is in the report", min=0, max=100000),
            Param("source_size", int, None, "face size the source is filtered at", min=1,
                  max=values.MAX_SIDE, unit="texels", nullable=True,
                  default_text="a lat-long's width / 4, a cube's own"),
            Param("source_layout", str, "auto", "auto (2:1 is lat-long, else a cube), latlong, "
                  "or a cube layout", choices=("latlong",) + values.READ_LAYOUTS),
            Param("layout", str, "faces", "output layout, as for cubemap", choices=values.LAYOUTS),
            Param("sh", str, None, "also write the order-2 spherical harmonics (radiance and "
                  "irradiance) to this JSON file", nullable=True, writes=True, kind="json"),
            Param("irradiance", str, None, "also write the irradiance cube E/pi (a cross, or "
                  "KTX2/DDS faces) to this image", nullable=True, writes=True,
                  kind="radiance"),
            Param("irradiance_size", int, 16, "face size of the irradiance cube", min=1,
                  max=1024, unit="texels"),
            Param("sheen", str, None, "also write the Charlie-prefiltered sheen cube "
                  "(KHR_materials_sheen; its mips, layout and format as the specular cube's) "
                  "to this file", nullable=True, writes=True, kind="radiance"),
            Param("depth", str, None, "PNG 8/16 (sRGB), EXR half/float (linear)",
                  choices=values.DEPTH_CHOICES, nullable=True, default_text="PNG 8, EXR half"),
            COMPRESSION, *texture_params(IBL_TEXTURE_FORMATS, "specular cubes"))
        + ENV_PARAMS,
        rules=(Rule("layout", _parts_need_exr), _image_output("cube map"),
               _texture_fits(values.CUBE_TEXTURE_FORMATS, "cube maps"), KTX2_ONLY,
               Rule("sheen", _sheen_cube_path, error=OutputParamError)) + IMAGE_RULES,
        outputs=_ibl_outputs, kind="radiance", run="bakery.bakes.ibl:bake_ibl",
        output_help="specular cube map with its mips; .ktx2 / .dds: one file",
        command="ibl",
        examples=(
            Example('bakery ibl recipes/demo/sky.exr -o out/sky_specular.ktx2 --size 32 '
                    '--samples 64 --check 4 --sh out/sky_sh.json --irradiance '
                    'out/sky_irradiance.exr',
                    'A GGX-prefiltered specular cube with its mips in one KTX2, its spherical '
                    'harmonics as JSON and an irradiance cross EXR.'),
            Example('bakery ibl recipes/demo/sky.exr -o out/sky_specular.exr --size 32 '
                    '--samples 64 --check 4 --layout hcross --roughness-map filament',
                    'The specular mips as horizontal-cross EXRs, their roughness spaced as '
                    'Filament expects.'),
            Example('bakery ibl recipes/demo/sky.exr -o out/sky_specular.ktx2 --size 16 '
                    '--samples 64 --check 2 --sheen out/sky_sheen.ktx2',
                    'The specular cube and the Charlie-prefiltered sheen cube of '
                    'KHR_materials_sheen, each with its mips in one KTX2.'))),
    OpSpec(
        "transfer", "maps baked from a high mesh onto a low mesh's UVs by ray casting "
                    "(normals, AO, bent normals, thickness, curvature, height, position)",
        slots=(Slot("low", "mesh", help="low mesh with UVs (the maps' target)"),
               Slot("high", "mesh", help="high mesh (the detail)"),
               Slot("cage", "mesh", required=False, positional=False,
                    help="cage mesh: the low mesh with its vertices pushed out"),
               Slot("texture", "image", required=False, positional=False,
                    help="a texture on the high mesh's UVs, carried over by the texture map")),
        params=(
            Param("map", str, "normal", "the map written to --output; more with --map "
                  "NAME=FILE (or NAME_output: in a recipe), sharing the rays",
                  choices=tuple(TRANSFER_MAPS)),
            *(Param(_transfer_param(m), str, None, f"also write the {m} map to this file",
                    nullable=True, writes=True, kind=kind) for m, kind in TRANSFER_MAPS.items()),
            Param("size", int, 1024, "map size", min=1, max=values.MAX_SIDE, unit="texels"),
            Param("id_by", str, "part", "what the id map gives a colour each (hashed from its "
                  "name): part (OBJ o/g, glTF node primitives) or material (OBJ usemtl, glTF "
                  "primitive materials; a high mesh without materials is refused)",
                  choices=("part", "material")),
            Param("max_front", float, None, "how far outside the low surface rays look",
                  min=0.0, max=1e30, unit="mesh units", nullable=True,
                  default_text="2% of the low mesh's diagonal"),
            Param("max_rear", float, None, "how far inside the low surface rays look",
                  min=0.0, max=1e30, unit="mesh units", nullable=True,
                  default_text="2% of the low mesh's diagonal"),
            Param("cage_offset", float, None, "cast from a cage: the low mesh pushed out "
                  "along its normals by this distance", min=0.0, max=1e30,
                  unit="mesh units", nullable=True),
            Param("cage_normals", str, None, "the normals the cage is pushed out along: "
                  "averaged (one per position: the angle-weighted sum of the face normals "
                  "around it, so hard edges leave no gap in the cage; xNormal's averaged "
                  "projection) or split (the low mesh's own vertex normals, split at hard "
                  "edges)", choices=CAGE_NORMALS, nullable=True, default_text="averaged"),
            Param("cage_out", str, None, "also write the cage mesh the rays start from to "
                  "this file (.obj, .ply)", nullable=True, writes=True, kind="mesh"),
            Param("samples", int, 1, "sub-samples per texel, on a grid of sqrt(N) x "
                  "sqrt(N) cell centres, each cast and the texel their filter (box: "
                  "normals averaged and renormalised, data averaged): 1, 4, 9, 16 (any "
                  "square up to 64)", min=1, max=64),
            Param("ignore_backfaces", bool, True, "rays pass through high faces facing away "
                  "from the low surface"),
            Param("ao_rays", int, 64, "hemisphere rays per texel for AO and bent normals",
                  min=1, max=4096),
            Param("ao_distance", float, None, "how far AO rays look for occluders", min=1e-30,
                  max=1e30, unit="mesh units", nullable=True,
                  default_text="10% of the high mesh's diagonal"),
            Param("thickness_rays", int, 32, "rays into the inside per texel for thickness",
                  min=1, max=4096),
            Param("thickness_distance", float, None, "how far thickness rays look (the "
                  "map's 1)", min=1e-30, max=1e30, unit="mesh units", nullable=True,
                  default_text="50% of the high mesh's diagonal"),
            Param("curvature_range", float, None, "curvature stored as 1 (0 as 0.5) in "
                  "integer files", min=1e-30, max=1e30, unit="1 / mesh unit", nullable=True,
                  default_text="the largest |curvature| baked"),
            Param("cavity_scale", float, None, "the cavity map: clamp(0.5 + 0.5 * "
                  "cavity_scale * k, 0, 1) of the high surface's mean curvature k (1/R on a "
                  "sphere of radius R, convex positive): flat 0.5, convex edges white, concave "
                  "creases dark, a radius of curvature of cavity_scale reaching 1 or 0",
                  min=1e-30, max=1e30, unit="mesh units", nullable=True,
                  default_text="1% of the high mesh's diagonal"),
            Param("seam_threshold", float, 10.0, "texel pairs across UV seams whose normals "
                  "differ more than this are counted", min=0.0, max=180.0, unit="degrees"),
            Param("padding", int, 16, "texels each chart is grown by (-1: fill the "
                  "background)", min=-1, max=4096, unit="texels"),
            MARGIN_MODE,
            Param("axes", str, "x,y,z", "mesh axes stored as R,G,B in object-space maps",
                  parse=values.parse_axes),
            Param("green", str, "opengl", "green sign of tangent-space maps",
                  choices=values.GREENS, aliases=("convention",)),
            Param("bitangent", str, "pixel", "pixel: B = w N x T from the interpolated N and "
                  "T (Blender's Cycles, Substance, Marmoset bakers); vertex: interpolated from "
                  "the corners", choices=values.BITANGENTS),
            *MESH_PARAMS[:3],
            Param("match", str, None, "bake groups: each low part takes its rays from its "
                  "own high parts, matched by part name: suffix:LOW,HIGH (body_low <- "
                  "body_high, body_high.001, body_high_2; suffix alone: suffix:_low,_high), "
                  "name (the same name in both meshes), none (every part against the whole "
                  "high mesh); in a recipe also a mapping, low part -> high glob(s)",
                  nullable=True, default_text="none", parse=_transfer_match, mapping=True),
            Param("seed", int, 0, "shifts the hemisphere ray patterns (same seed, same "
                  "bytes)", min=0, max=1 << 30),
            Param("depth", str, None, "sample type of every map", choices=values.DEPTH_CHOICES,
                  nullable=True, default_text="PNG 8, EXR half"),
            UDIM_TILES,
            *MAP_MIP_PARAMS, COMPRESSION, ALLOW_LOSSY, PRESET),
        rules=(Rule("output", _transfer_extensions, error=OutputParamError),
               TRANSFER_UDIM,
               Rule("map", _transfer_maps),
               Rule("mips_in_file", _transfer_chain_exr, labelled=True),
               Rule("mip_filter", _mip_filter_needs_mips),
               Rule("samples", _transfer_samples, labelled=True),
               Rule("cage_normals", _transfer_cage_normals, labelled=True),
               Rule("cage_out", _transfer_cage_out, labelled=True),
               Rule("cage_out", _transfer_cage_file, error=OutputParamError, labelled=True)
               ) + IMAGE_RULES,
        implied=presets.implied_green,
        outputs=_transfer_outputs, kind=lambda params: TRANSFER_MAPS[params["map"]],
        run="bakery.bakes.transfer:bake_transfer",
        output_help="the --map map (.png, .exr, .tif)", command="transfer",
        examples=(
            Example('bakery transfer recipes/demo/pebble.obj recipes/demo/pebble_high.ply -o '
                    'out/pebble_normal.png --size 64',
                    "A 64 x 64 tangent-space normal map of the high pebble's detail on the low "
                    "pebble's UVs."),
            Example('bakery transfer recipes/demo/pebble.obj recipes/demo/pebble_high.ply -o '
                    'out/pebble_normal.png --map ao=out/pebble_ao.png --map '
                    'curvature=out/pebble_curvature.exr --size 64 --ao-rays 16',
                    'The normal map, an ambient-occlusion PNG and a signed curvature EXR, all '
                    'from one set of rays.'),
            Example('bakery transfer recipes/demo/pebble.obj recipes/demo/pebble_high.ply '
                    '--map ao -o out/pebble_ao_cage.png --size 64 --ao-rays 16 --cage-offset '
                    '0.02',
                    'Only the ambient occlusion, cast from a cage 0.02 outside the low pebble.'))),
    OpSpec(
        "brdf", "split-sum BRDF table (GGX, Smith height-correlated) or sheen table (Charlie) "
                "for image-based lighting",
        slots=(),
        params=(
            Param("size", int, 128, "table size", min=2, max=4096, unit="texels"),
            Param("samples", int, 1024, "importance samples per texel", min=16, max=1 << 20),
            Param("model", str, "ggx", "which table: ggx, the split sum (A, B); charlie, "
                  "the sheen cube's scale (the glTF Sample Viewer's lut_charlie, blue); "
                  "sheen-e, the sheen albedo E (its lut_sheen_E, red)",
                  choices=("ggx", "charlie", "sheen-e")),
            Param("multiple_scattering", bool, False, "store (B, A + B) for Filament's "
                  "energy compensation instead of (A, B)"),
            Param("origin", str, "bottom", "where roughness 0 is: bottom row (v up, "
                  "docs/conventions.md) or top row (glTF's texture origin: the glTF Sample "
                  "Viewer's tables)", choices=("bottom", "top")),
            Param("depth", str, None, "EXR half/float, PNG 16", choices=values.DEPTH_CHOICES,
                  nullable=True, default_text="EXR half, PNG 16"),
            COMPRESSION,
            Param("format", str, "auto", "texture format of a .ktx2/.dds table (rgba16f)",
                  choices=("auto", "rgba16f", "rgba32f"))),
        rules=(_image_output("BRDF table"), Rule("output", _lut_format),
               Rule("multiple_scattering", _ggx_only)) + IMAGE_RULES,
        kind="data", run="bakery.bakes.ibl:bake_brdf",
        output_help="2-channel table (sheen: 3, one used): .exr, .png (16-bit), .ktx2/.dds",
        command="brdf",
        examples=(
            Example('bakery brdf -o out/brdf.exr --size 32 --samples 64',
                    'A 32 x 32 split-sum table (A, B) in a half-float EXR.'),
            Example('bakery brdf -o out/brdf_ms.png --size 64 --samples 128 '
                    '--multiple-scattering',
                    "A 16-bit PNG table of (B, A + B) for Filament's multiple-scattering "
                    'compensation.'),
            Example('bakery brdf -o out/brdf.ktx2 --size 32 --samples 64',
                    'The table as an RGBA16F KTX2 texture.'),
            Example('bakery brdf --model charlie -o out/lut_charlie.png --size 32 --samples '
                    '256 --origin top',
                    "The sheen table of KHR_materials_sheen in the blue channel of a 16-bit "
                    "PNG, roughness 0 in the top row as the glTF Sample Viewer's lut_charlie "
                    'reads it.'))),
    OpSpec(
        "pack", "channels of files and constants packed into one image (ORM, mask maps)",
        slots=tuple(Slot(name, "image", required=False, positional=False, help=text,
                         pick=f"{name}_pick") for name, text in _PACK_SLOT_HELP.items())
        + (Slot("roughness_from", "image", required=False, positional=False,
                help="tangent-space normal map whose spread the roughness channel's mips "
                     "take in (specular anti-aliasing, docs/roughness.md)"),),
        params=(
            PRESET, PLATFORM,
            *(Param(f"{name}_pick", str, None, f"the channel of {named(name)}'s file read "
                    "(r, g, b, a or 0-3; :invert takes 1 - v), or a constant in 0..1 in its "
                    f"place; {named(name)} FILE:CHANNEL[:invert] and {named(name)} 0.5 set it",
                    nullable=True, parse=values.parse_pick,
                    default_text="a one-channel file as stored")
              for name in _PACK_SLOT_HELP),
            Param("colour", bool, False, "R, G and B hold an sRGB colour (base colour + a mask "
                  "in A): sRGB-encoded in integer files and in sRGB GPU formats, filtered in "
                  "linear light; else every channel is linear data"),
            Param("colorspace", str, "linear", "inputs of data channels: linear (as stored, "
                  "whatever a PNG's tag), srgb (decoded to linear), auto (decoded when an "
                  "8/16-bit file is tagged sRGB, as OpenImageIO tags every PNG)",
                  choices=values.COLORSPACES),
            Param("resize", str, None, "inputs of different sizes are resized to the largest "
                  "(or to size) with this filter; without it they are refused",
                  choices=values.RESIZES, nullable=True, default_text="refuse"),
            Param("size", str, None, "output size WxH (with resize)", nullable=True,
                  parse=values.parse_size, default_text="the inputs'"),
            Param("mips", bool, False, "also write the mip chain, each channel filtered as "
                  "its map (roughness, colour, data): OUT_mip1.ext ... beside an image, inside "
                  "a .ktx2 / .dds"),
            MIP_FILTER, MIP_WRAP, DEPTH, COMPRESSION, ALLOW_LOSSY,
            *texture_params(PACK_TEXTURE_FORMATS, "packed maps (the platform's)")),
        rules=tuple(_pack_slot(name) for name in _PACK_SLOT_HELP) + (
               Rule("preset", _pack_something), Rule("size", _size_needs_resize, labelled=True),
               Rule("mip_filter", _mip_filter_needs_mips),
               Rule("roughness_from", _pack_roughness_from),
               _image_output("packed map"), _data_output(False),
               _texture_fits(PACK_TEXTURE_FORMATS, "packed maps"), KTX2_ONLY,
               Rule("format", _pack_format_holds))
        + IMAGE_RULES,
        outputs=_normal_outputs, kind="data", run="bakery.bakes.pack:bake_pack",
        output_help="packed map: .png 8/16-bit, .exr, .tif, .ktx2 / .dds", command="pack",
        examples=(
            Example('bakery pack --preset gltf --occlusion recipes/demo/height.png '
                    '--roughness recipes/demo/height.png:invert -o out/orm.png',
                    'A glTF occlusion-roughness-metallic PNG: R the height as occlusion, G its '
                    'inverse as roughness, B metallic 0.'),
            Example('bakery pack --r recipes/demo/height.png --g 0.5 --b 0 --a '
                    'recipes/demo/height.png:invert -o out/packed.png',
                    'Four channels from a file, two constants and the file inverted.'),
            Example('bakery pack --preset unity --metallic 0 --occlusion '
                    'recipes/demo/height.png --roughness 0.4 -o out/mask.ktx2 --mips',
                    "A Unity HDRP mask map (smoothness 0.6 in A) as a BC7 KTX2 with its mip "
                    "chain."))),
)}


#: Older op names -> the ops' names now (accepted with a deprecation warning).
OLD_OP_NAMES: dict[str, str] = {alias: op.name for op in OPS.values() for alias in op.aliases}


def commands() -> dict[str, list[OpSpec]]:
    """CLI command -> the ops it runs (several when a mode option chooses among them)."""
    out: dict[str, list[OpSpec]] = {}
    for op in OPS.values():
        out.setdefault(op.command or op.name, []).append(op)
    return out
