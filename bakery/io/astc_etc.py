"""ASTC (LDR) and ETC2 / EAC blocks of float images, and their decoding, for KTX2 files.

The mobile and web GPU formats (none has a DXGI format, so DDS cannot hold them):

========================  ==========  ============  ================  ====================
format                    block       bytes/block   bits per texel    holds
========================  ==========  ============  ================  ====================
``astc_4x4`` (``_srgb``)  4 x 4       16            8                 RGBA in [0, 1]
``astc_6x6`` (``_srgb``)  6 x 6       16            3.56              RGBA in [0, 1]
``astc_8x8`` (``_srgb``)  8 x 8       16            2                 RGBA in [0, 1]
``etc2_rgb`` (``_srgb``)  4 x 4       8             4                 RGB in [0, 1]
``etc2_rgba`` (``_srgb``) 4 x 4       16            8                 RGBA in [0, 1]
``eac_r11``               4 x 4       8             4                 one channel (11 bits)
``eac_rg11``              4 x 4       16            8                 two channels (normal XY)
========================  ==========  ============  ================  ====================

ASTC goes through ARM's astcenc (the ``astc-encoder-py`` package, import ``astc_encoder``),
LDR profile (``LDR_SRGB`` for the ``_srgb`` formats, whose texels the caller has already
sRGB-encoded), an image in strips of block rows, one per core, each on its own thread
with its own single-threaded context (astcenc's blocks are the same at any thread count
and on any of its instruction sets; the threads end with the call). ``quality`` picks astcenc's search preset:
``fast`` -> ``FAST`` (10), ``default`` -> ``MEDIUM`` (60), ``best`` -> ``THOROUGH`` (98).
ETC2 and EAC go through etcpak (one encoding mode: ``quality`` does not change them).
Both encoders are per block and deterministic: the same texels give the same bytes.

Images whose sides are not multiples of the block are padded to whole blocks by repeating
their last row and column, as the BCn path does (:func:`bakery.io.bcn.pad_to`).

Decoding (the report's error figure, readers) goes through texture2ddecoder
(``decode_astc``, ``decode_etc2``, ``decode_etc2a8``: 8 bits a channel), except EAC,
whose 11 bits texture2ddecoder rounds to 8: bakery decodes EAC R11 / RG11 blocks itself
(:func:`_decode_eac11`), so the report's error is that of the values a GPU samples. The
tests check both against decoders that share no code with them (astcenc's own
decompressor for ASTC, a decoder written from the Khronos Data Format specification for
ETC2 / EAC).
"""

from __future__ import annotations

import numpy as np

#: format -> (bytes per block, block side in texels)
BLOCKS = {
    "astc_4x4": (16, 4), "astc_4x4_srgb": (16, 4),
    "astc_6x6": (16, 6), "astc_6x6_srgb": (16, 6),
    "astc_8x8": (16, 8), "astc_8x8_srgb": (16, 8),
    "etc2_rgb": (8, 4), "etc2_rgb_srgb": (8, 4),
    "etc2_rgba": (16, 4), "etc2_rgba_srgb": (16, 4),
    "eac_r11": (8, 4), "eac_rg11": (16, 4),
}
#: ``--quality`` -> astcenc's quality preset (its 0-100 search effort)
ASTC_QUALITY = {"fast": 10.0, "default": 60.0, "best": 98.0}


def encode(image: np.ndarray, fmt: str, quality: str = "default",
           contexts: dict | None = None) -> bytes:
    """The blocks of ``image`` ``(H, W, C)`` float32 in ``fmt``, row of blocks by row.

    Values are clipped to [0, 1] and rounded to 8 bits (sRGB encoding is the caller's);
    ``eac_r11`` reads channel 0, ``eac_rg11`` channels 0 and 1, ETC2 RGB(A), ASTC RGBA
    (a missing alpha is 1). ``contexts``: a dict the caller keeps for the images of one
    texture, so astcenc builds its tables once per format and quality."""
    from bakery.io.bcn import pad_to, rgba8

    if fmt not in BLOCKS:
        raise ValueError(f"unknown block format {fmt}")
    nbytes, side = BLOCKS[fmt]
    padded = pad_to(np.asarray(image, np.float32), side)
    h, w = padded.shape[:2]
    rgba = rgba8(padded)
    if fmt.startswith("astc"):
        return _encode_astc(rgba, side, fmt.endswith("_srgb"), quality,
                            {} if contexts is None else contexts)
    import etcpak

    data = rgba.tobytes()
    n = (w // 4) * (h // 4) * nbytes
    if fmt.startswith("etc2_rgba"):
        return etcpak.compress_etc2_rgba(data, w, h)
    if fmt.startswith("etc2_rgb"):
        return etcpak.compress_etc2_rgb(data, w, h)
    if fmt == "eac_rg11":
        return etcpak.compress_eac_rg(data, w, h)
    # etcpak returns a buffer of 16 bytes a block for EAC R11 and fills the first 8 a block
    return bytes(etcpak.compress_eac_r(data, w, h)[:n])


def _encode_astc(rgba: np.ndarray, side: int, srgb: bool, quality: str,
                 contexts: dict) -> bytes:
    """The ASTC blocks of ``rgba`` (whole blocks): strips of whole block rows, one per core,
    each encoded on its own thread by its own single-threaded astcenc context (astcenc
    lets go of the GIL while it works), joined in order; a block's bytes depend only on
    its texels, so they are those of the whole image encoded at once."""
    import astc_encoder

    from bakery.ops.parallel import default_threads, run_blocks

    h, w = rgba.shape[:2]
    rows = h // side
    strips = max(1, min(default_threads(), rows))
    bounds = [side * (rows * k // strips) for k in range(strips + 1)]
    for k in range(strips):
        key = (side, srgb, quality, k)
        if key not in contexts:
            profile = (astc_encoder.ASTCProfile.LDR_SRGB if srgb
                       else astc_encoder.ASTCProfile.LDR)
            config = astc_encoder.ASTCConfig(profile, side, side, 1, ASTC_QUALITY[quality])
            contexts[key] = astc_encoder.ASTCContext(config, 1)
    out: list = [b""] * strips

    def strip(k: int) -> None:
        part = np.ascontiguousarray(rgba[bounds[k]:bounds[k + 1]])
        image = astc_encoder.ASTCImage(astc_encoder.ASTCType.U8, w, len(part), 1,
                                       part.tobytes())
        out[k] = bytes(contexts[(side, srgb, quality, k)].compress(
            image, astc_encoder.ASTCSwizzle()))

    run_blocks(strip, range(strips))
    return b"".join(out)


def decode(data: bytes, fmt: str, width: int, height: int) -> np.ndarray:
    """float32 ``(height, width, C)`` texels of ``fmt`` blocks in [0, 1]: ``eac_r11`` 1
    channel, ``eac_rg11`` 2, ``etc2_rgb`` 3, ``etc2_rgba`` and ASTC 4 (the stored values;
    sRGB decoding is the caller's)."""
    import texture2ddecoder

    nbytes, side = BLOCKS[fmt]
    bw, bh = -(-width // side), -(-height // side)
    need = bw * bh * nbytes
    if len(data) < need:
        raise ValueError(f"{fmt} data of {len(data)} bytes, {need} needed")
    pw, ph = side * bw, side * bh
    data = bytes(data[:need])
    if fmt.startswith("eac"):
        words = np.frombuffer(data, ">u8").reshape(bh, bw, -1)
        return np.stack([_decode_eac11(words[..., k]) for k in range(words.shape[-1])],
                        axis=-1)[:height, :width]
    if fmt.startswith("astc"):
        raw, order = texture2ddecoder.decode_astc(data, pw, ph, side, side), [2, 1, 0, 3]
    elif fmt.startswith("etc2_rgba"):
        raw, order = texture2ddecoder.decode_etc2a8(data, pw, ph), [2, 1, 0, 3]
    else:
        raw, order = texture2ddecoder.decode_etc2(data, pw, ph), [2, 1, 0]
    texels = np.frombuffer(raw, np.uint8).reshape(ph, pw, 4)[:height, :width, order]
    return texels.astype(np.float32) / np.float32(255.0)



#: EAC's modifier tables (KDF 1.3, "ETC2 alpha / EAC" table)
_EAC_TABLES = np.array([
    [-3, -6, -9, -15, 2, 5, 8, 14], [-3, -7, -10, -13, 2, 6, 9, 12],
    [-2, -5, -8, -13, 1, 4, 7, 12], [-2, -4, -6, -13, 1, 3, 5, 12],
    [-3, -6, -8, -12, 2, 5, 7, 11], [-3, -7, -9, -11, 2, 6, 8, 10],
    [-4, -7, -8, -11, 3, 6, 7, 10], [-3, -5, -8, -11, 2, 4, 7, 10],
    [-2, -6, -8, -10, 1, 5, 7, 9], [-2, -5, -8, -10, 1, 4, 7, 9],
    [-2, -4, -8, -10, 1, 3, 7, 9], [-2, -5, -7, -10, 1, 4, 6, 9],
    [-3, -4, -7, -10, 2, 3, 6, 9], [-1, -2, -3, -10, 0, 1, 2, 9],
    [-4, -6, -8, -9, 3, 5, 7, 8], [-3, -5, -7, -9, 2, 4, 6, 8]], np.int64)


def _decode_eac11(words: np.ndarray) -> np.ndarray:
    """Unsigned EAC R11 blocks (``(bh, bw)`` big-endian 64-bit words) as float32
    ``(4 bh, 4 bw)`` texels over 2047: base * 8 + 4 + modifier * multiplier * 8 (the
    modifier alone when the multiplier is 0), clamped to [0, 2047]; texel i of a block's
    indices is at column i // 4, row i % 4. texture2ddecoder rounds EAC to 8 bits; the
    report measures the 11 bits a GPU samples."""
    words = words.astype(np.uint64)
    base = (words >> np.uint64(56)).astype(np.int64)
    mult = ((words >> np.uint64(52)) & np.uint64(15)).astype(np.int64)
    table = ((words >> np.uint64(48)) & np.uint64(15)).astype(np.int64)
    shifts = np.uint64(45) - np.uint64(3) * np.arange(16, dtype=np.uint64)
    index = ((words[..., None] >> shifts) & np.uint64(7)).astype(np.int64)
    modifier = np.take_along_axis(_EAC_TABLES[table], index, axis=-1)
    scale = np.where(mult == 0, 1, mult * 8)[..., None]
    value = np.clip(base[..., None] * 8 + 4 + modifier * scale, 0, 2047)
    bh, bw = words.shape
    texels = value.reshape(bh, bw, 4, 4).transpose(0, 3, 1, 2)       # (by, y, bx, x)
    return (texels.reshape(4 * bh, 4 * bw) / np.float32(2047.0)).astype(np.float32)
