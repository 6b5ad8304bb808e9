"""ASTC, ETC2 and EAC in KTX2, checked by code that is not bakery's: the file layout parsed
field by field (test_io_textures.parse_ktx2), the descriptor against the KTX 2.0 / KDF 1.3
tables written out here, the blocks decoded by astcenc's own decompressor (ASTC) and by a
decoder written from the specification (tests/etc_reference.py, ETC2 / EAC), and, where the
Khronos ``ktx`` tool is installed (on PATH, or named by BAKERY_KTX), ``ktx validate``."""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess

import etc_reference
import numpy as np
import pytest
from test_io_textures import parse_ktx2

from bakery.io import images
from bakery.ops.normals import reconstruct_z
from bakery.ops.quantise import decode_unsigned
from bakery.ops.vectors import unit_angle_deg

#: format -> (vkFormat, colour model, block side, bytes per block, samples as
#: (bitOffset, bitLength, channelType)): VkFormat numbers from the Vulkan registry, models
#: and channels from KDF 1.3 (ETC2 161: red 0, green 1, colour 2, alpha 15; ASTC 162: 0)
SPEC = {
    "astc_4x4": (157, 162, 4, 16, [(0, 127, 0)]),
    "astc_4x4_srgb": (158, 162, 4, 16, [(0, 127, 0)]),
    "astc_6x6": (165, 162, 6, 16, [(0, 127, 0)]),
    "astc_6x6_srgb": (166, 162, 6, 16, [(0, 127, 0)]),
    "astc_8x8": (171, 162, 8, 16, [(0, 127, 0)]),
    "astc_8x8_srgb": (172, 162, 8, 16, [(0, 127, 0)]),
    "etc2_rgb": (147, 161, 4, 8, [(0, 63, 2)]),
    "etc2_rgb_srgb": (148, 161, 4, 8, [(0, 63, 2)]),
    "etc2_rgba": (151, 161, 4, 16, [(0, 63, 15), (64, 63, 2)]),
    "etc2_rgba_srgb": (152, 161, 4, 16, [(0, 63, 15 | 0x10), (64, 63, 2)]),   # alpha linear
    "eac_r11": (153, 161, 4, 8, [(0, 63, 0)]),
    "eac_rg11": (155, 161, 4, 16, [(0, 63, 0), (64, 63, 1)]),
}
CHANNELS = {"eac_r11": 1, "eac_rg11": 2, "etc2_rgb": 3, "etc2_rgb_srgb": 3}
W, H = 21, 13                          # a multiple of no block side


def _chain(w=W, h=H) -> list:
    """A smooth RGBA field of ``w`` x ``h`` and its mip chain down to 1 x 1."""
    from bakery.ops.mips import downsample

    y, x = np.mgrid[0:h, 0:w] + 0.5
    chain = [np.stack([0.5 + 0.4 * np.sin(x / 3.0), 0.5 + 0.4 * np.cos(y / 4.0),
                       0.3 + 0.02 * x + 0.01 * y, 0.8 - 0.02 * x], -1).astype(np.float32)]
    while chain[-1].shape[:2] != (1, 1):
        chain.append(downsample(chain[-1]))
    return chain


def decode_independently(blob: bytes, fmt: str, w: int, h: int) -> np.ndarray:
    """float64 ``(h, w, C)`` stored values: astcenc's decompressor for ASTC, the reference
    decoder for ETC2 / EAC."""
    if not fmt.startswith("astc"):
        return etc_reference.decode(blob, fmt, w, h)
    from astc_encoder import ASTCConfig, ASTCContext, ASTCImage, ASTCProfile, ASTCSwizzle, ASTCType

    side = SPEC[fmt][2]
    pw, ph = side * math.ceil(w / side), side * math.ceil(h / side)
    profile = ASTCProfile.LDR_SRGB if fmt.endswith("_srgb") else ASTCProfile.LDR
    context = ASTCContext(ASTCConfig(profile, side, side, 1, 60.0), 1)
    out = context.decompress(blob, ASTCImage(ASTCType.U8, pw, ph, 1), ASTCSwizzle())
    return np.frombuffer(out.data, np.uint8).reshape(ph, pw, 4)[:h, :w] / 255.0


def check_layout(data: bytes, fmt: str, w: int, h: int, faces: int, levels: int) -> dict:
    vk, model, side, nbytes, samples = SPEC[fmt]
    k = parse_ktx2(data)
    assert (k["vkFormat"], k["typeSize"], k["pixelWidth"], k["pixelHeight"]) == (vk, 1, w, h)
    assert (k["pixelDepth"], k["layerCount"], k["faceCount"], k["levelCount"]) == \
        (0, 0, faces, levels)
    end = k["kvdByteOffset"] + k["kvdByteLength"]
    for level in range(levels - 1, -1, -1):
        e = k["levels"][level]
        lw, lh = max(1, w >> level), max(1, h >> level)
        assert e["byteOffset"] % math.lcm(nbytes, 4) == 0 and e["byteOffset"] >= end
        assert e["byteLength"] == faces * math.ceil(lw / side) * math.ceil(lh / side) * nbytes
        end = e["byteOffset"] + e["byteLength"]
    assert end == len(data)
    d = k["dfd"]
    assert d["totalSize"] == k["dfdByteLength"] == 28 + 16 * len(samples)
    assert (d["vendorId"], d["descriptorType"], d["versionNumber"]) == (0, 0, 2)
    assert (d["colorModel"], d["colorPrimaries"], d["flags"]) == (model, 1, 0)
    assert d["transferFunction"] == (2 if fmt.endswith("_srgb") else 1)
    assert d["texelBlockDimension"] == (side - 1, side - 1, 0, 0)
    assert d["bytesPlane"] == (nbytes, 0, 0, 0, 0, 0, 0, 0)
    assert [(s["bitOffset"], s["bitLength"], s["channelType"]) for s in d["samples"]] == samples
    assert all((s["lower"], s["upper"]) == (0, 0xFFFFFFFF) for s in d["samples"])
    return k


@pytest.mark.parametrize("fmt", list(SPEC))
def test_new_formats_are_written_as_the_specifications_say_and_decode_independently(
        tmp_path, fmt):
    from bakery.io.textures import decode_texture, encode_texture

    chain = _chain()
    tex = encode_texture(fmt, [[lv] for lv in chain])
    out = tmp_path / "t.ktx2"
    images.write_texture(out, tex)
    data = out.read_bytes()
    k = check_layout(data, fmt, W, H, 1, len(chain))
    back = images.read_texture(out)
    assert (back.format, back.width, back.height, back.levels) == (fmt, W, H, tex.levels)
    c = CHANNELS.get(fmt, 4)
    # bakery's decoding against the independent decoders: ETC2 (texture2ddecoder) and EAC
    # (bakery's own, 11 bits) the same values, ASTC within one step of 8 bits (astcenc
    # decodes through fp16, texture2ddecoder in 8 bits)
    tolerance = 1e-6 if fmt.startswith(("etc", "eac")) else 1 / 255 + 1e-6
    for level, (ours,) in enumerate(decode_texture(back)):
        e = k["levels"][level]
        lw, lh = max(1, W >> level), max(1, H >> level)
        theirs = decode_independently(data[e["byteOffset"]:e["byteOffset"] + e["byteLength"]],
                                      fmt, lw, lh)
        assert ours.shape == (lh, lw, c)
        assert float(np.abs(ours - theirs[..., :c]).max()) <= tolerance, (fmt, level)
        # RMS error against the float texels, measured (level 0, worst level): astc_4x4
        # 0.010, 0.037; astc_6x6 0.014, 0.073; astc_8x8 0.025, 0.086; etc2 0.048, 0.16
        # (chroma that changes inside a 4 x 4 block); eac 0.007, 0.014
        rms = float(np.sqrt(np.mean((theirs[..., :c] - chain[level][..., :c]) ** 2)))
        first, worst = {"astc_4": (0.015, 0.055), "astc_6": (0.021, 0.11),
                        "astc_8": (0.037, 0.13), "etc2_r": (0.07, 0.24),
                        "eac_r1": (0.01, 0.021), "eac_rg": (0.01, 0.021)}[fmt[:6]]
        assert rms < (first if level == 0 else worst), (fmt, level, rms)
    assert encode_texture(fmt, [[lv] for lv in chain]).levels == tex.levels   # same bytes


@pytest.fixture
def height(tmp_path):
    y, x = np.mgrid[0:64, 0:64] / 64.0
    path = tmp_path / "h.exr"
    images.write_image(path, (0.01 * np.sin(6 * x) * np.cos(5 * y)).astype(np.float32)[..., None],
                       depth="float")
    return path


@pytest.mark.parametrize("fmt", ["eac_rg11", "astc_4x4"])
def test_normal_maps_in_eac_and_astc_decode_independently_to_the_reported_error(
        tmp_path, run_cli, height, fmt):
    out = tmp_path / "n.ktx2"
    res = run_cli("normal", height, "-o", out, "--format", fmt, "--mips", "--report",
                  tmp_path / "r.json")
    assert res.code == 0, res.err
    assert run_cli("normal", height, "-o", tmp_path / "exact.exr", "--mips", "--depth",
                   "float").code == 0
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["settings"]["format"] == fmt and len(report["levels"]) == 7
    data = out.read_bytes()
    k = check_layout(data, fmt, 64, 64, 1, 7)
    for level, e in enumerate(k["levels"]):
        side = max(1, 64 >> level)
        stored = decode_independently(data[e["byteOffset"]:e["byteOffset"] + e["byteLength"]],
                                      fmt, side, side).astype(np.float32)
        if fmt == "eac_rg11":                          # X, Y as (n + 1) / 2, Z rebuilt
            back = reconstruct_z(decode_unsigned(stored))
        else:                                          # (n + 1) / 2 in RGB
            n = decode_unsigned(stored[..., :3])
            back = n / np.linalg.norm(n, axis=-1, keepdims=True)
        exact, _ = images.read_image(tmp_path / ("exact.exr" if level == 0 else
                                                 f"exact_mip{level}.exr"))
        ang = unit_angle_deg(exact.reshape(-1, 3), back.reshape(-1, 3))
        row = report["levels"][level]
        # the same error as the report's (ASTC: astcenc's and texture2ddecoder's decodings
        # differ by one step of 8 bits at most)
        slack = 0.01 if fmt == "eac_rg11" else 0.1
        assert abs(float(ang.max()) - row["error_max_deg"]) < slack, (level, ang.max(), row)
        assert abs(float(ang.mean()) - row["error_mean_deg"]) < slack / 2, (level, row)
    assert report["levels"][0]["error_mean_deg"] < {"eac_rg11": 0.5, "astc_4x4": 1.0}[fmt]


def test_an_astc_srgb_cube_map_decodes_independently_to_the_reported_psnr(tmp_path, run_cli):
    u, v = np.meshgrid(np.linspace(0, 1, 64), np.linspace(0, 1, 32))
    sky = tmp_path / "sky.exr"
    field = 0.45 + 0.4 * np.sin(9 * u) * np.cos(7 * v)
    images.write_image(sky, field[..., None].astype(np.float32) *
                       np.array([1.0, 0.7, 0.4], np.float32), depth="float")
    out = tmp_path / "c.ktx2"
    res = run_cli("cubemap", sky, "-o", out, "--size", "16", "--mips", "--format",
                  "astc_4x4_srgb", "--report", tmp_path / "r.json")
    assert res.code == 0, res.err
    assert run_cli("cubemap", sky, "-o", tmp_path / "f.exr", "--size", "16", "--layout",
                   "exr-parts", "--depth", "float").code == 0
    report = json.loads((tmp_path / "r.json").read_text())
    assert report["settings"]["format"] == "astc_4x4_srgb" and len(report["levels"]) == 5
    data = out.read_bytes()
    k = check_layout(data, "astc_4x4_srgb", 16, 16, 6, 5)
    e = k["levels"][0]
    blob = data[e["byteOffset"]:e["byteOffset"] + e["byteLength"]]
    face_bytes = 16 * 16
    stored = np.stack([decode_independently(blob[i * face_bytes:(i + 1) * face_bytes],
                                            "astc_4x4_srgb", 16, 16)[..., :3]
                       for i in range(6)])
    linear = np.where(stored <= 0.04045, stored / 12.92, ((stored + 0.055) / 1.055) ** 2.4)
    exact = np.stack([images.read_image(tmp_path / "f.exr", subimage=i)[0][..., :3]
                      for i in range(6)])
    psnr = 10 * math.log10(float(exact.max()) ** 2 / float(np.mean((linear - exact) ** 2)))
    # texture2ddecoder (the report's) and astcenc decode 5% of these sRGB values one step
    # of 8 bits apart: 0.17 dB at 52 dB
    assert abs(psnr - report["levels"][0]["psnr_db"]) < 0.3, (psnr, report["levels"][0])
    assert psnr > 30.0


@pytest.mark.parametrize("command, fmt", [("normal", "eac_rg11"), ("normal", "astc_8x8"),
                                          ("cubemap", "astc_4x4_srgb"),
                                          ("cubemap", "etc2_rgb_srgb")])
def test_dds_outputs_refuse_the_ktx2_only_formats_with_exit_6(tmp_path, run_cli, height,
                                                              command, fmt):
    out = tmp_path / "x.dds"
    res = run_cli(command, height, "-o", out, "--format", fmt,
                  *(["--size", "8"] if command == "cubemap" else []))
    assert res.code == 6, res.err
    assert fmt in res.err and "x.ktx2" in res.err and "DDS" in res.err, res.err
    assert not out.exists()


def test_the_dds_writer_refuses_the_ktx2_only_formats():
    from bakery.io.textures import TextureError, dds_bytes, encode_texture

    tex = encode_texture("etc2_rgb", [[np.zeros((4, 4, 3), np.float32)]])
    with pytest.raises(TextureError, match="etc2_rgb.*ktx2"):
        dds_bytes(tex)


def _ktx_tool() -> str | None:
    tool = os.environ.get("BAKERY_KTX") or shutil.which("ktx")
    return tool if tool and os.access(tool, os.X_OK) else None


@pytest.mark.skipif(_ktx_tool() is None, reason="no Khronos ktx tool (PATH or BAKERY_KTX)")
@pytest.mark.parametrize("fmt", list(SPEC) + ["bc5", "bc7_srgb", "rgba8", "rgba16f", "bc6h"])
def test_ktx_validate_passes_every_format(tmp_path, fmt):
    from bakery.io.textures import encode_texture

    cube = fmt in ("astc_4x4_srgb", "etc2_rgb_srgb", "bc6h")
    chain = _chain(8, 8) if cube else _chain(20, 12)
    out = tmp_path / "t.ktx2"
    images.write_texture(out, encode_texture(fmt, [[lv] * (6 if cube else 1) for lv in chain]),
                         zstd_level=5 if fmt in ("astc_6x6", "eac_rg11") else None)
    res = subprocess.run([_ktx_tool(), "validate", "--warnings-as-errors", str(out)],
                         capture_output=True, text=True, check=False, timeout=120)
    assert res.returncode == 0 and not res.stdout.strip(), res.stdout + res.stderr


def test_the_benchmark_rows_give_each_formats_time_and_the_psnr_of_its_file(monkeypatch):
    from bakery.bench.gpu_formats import format_rows

    monkeypatch.setenv("BAKERY_ASTCENC", "/nonexistent/astcenc")
    image = _chain(16, 16)[0]
    rows = format_rows(image, ["astc_6x6", "eac_rg11", "rgba8"], repeat=1)
    assert [r["format"] for r in rows] == ["astc_6x6", "eac_rg11", "rgba8"]
    assert [r["bits_per_texel"] for r in rows] == [pytest.approx(128 / 36), 8.0, 32.0]
    assert rows[0]["astcenc_s"] is None and "astcenc_s" not in rows[1]
    assert rows[2]["psnr_db"] == math.inf and 25 < rows[0]["psnr_db"] < rows[1]["psnr_db"]
    assert all(r["encode_s"] > 0 for r in rows)


@pytest.mark.parametrize("args", [
    ["normal", "{h}", "-o", "{t}/n.ktx2", "--format", "astc_6x6", "--quality", "best", "--mips"],
    ["normal", "{h}", "-o", "{t}/n.ktx2", "--format", "eac_rg11", "--zstd", "9"],
    ["cubemap", "{s}", "-o", "{t}/c.ktx2", "--size", "8", "--format", "astc_8x8_srgb",
     "--quality", "fast", "--mips"],
])
def test_the_new_formats_rerun_to_the_same_bytes(tmp_path, run_cli, height, args):
    sky = tmp_path / "sky.exr"
    images.write_image(sky, np.full((16, 32, 3), 0.5, np.float32), depth="float")
    args = [a.format(h=height, s=sky, t=tmp_path) for a in args]
    out = tmp_path / args[args.index("-o") + 1]
    assert run_cli(*args).code == 0
    first = out.read_bytes()
    assert run_cli(*args).code == 0
    assert out.read_bytes() == first


@pytest.mark.parametrize("side", [4, 6])
def test_astc_in_strips_on_threads_is_the_whole_image_encoded_at_once(monkeypatch, side):
    """The strips of block rows, each on its own thread and context, join into the blocks
    of one astcenc call on the whole image."""
    astc_encoder = pytest.importorskip("astc_encoder")
    from bakery.io import astc_etc
    from bakery.ops import parallel

    rng = np.random.default_rng(3)
    rgba = (rng.random((side * 7, side * 5, 4)) * 255).astype(np.uint8)
    config = astc_encoder.ASTCConfig(astc_encoder.ASTCProfile.LDR, side, side, 1, 10.0)
    whole = bytes(astc_encoder.ASTCContext(config, 1).compress(
        astc_encoder.ASTCImage(astc_encoder.ASTCType.U8, side * 5, side * 7, 1, rgba.tobytes()),
        astc_encoder.ASTCSwizzle()))
    monkeypatch.setattr(parallel, "default_threads", lambda: 3)
    assert astc_etc._encode_astc(rgba, side, False, "fast", {}) == whole
