"""Per-format figures of the GPU block formats for a benchmark table (``bakery bench``).

:func:`format_rows` encodes one RGBA image in each format through
:func:`bakery.io.textures.encode_texture` (one level: what a bake spends per image; ASTC
on every core, in strips of block rows), takes the best time of ``repeat`` runs (the machine is shared: the best run is
the one least disturbed), writes the KTX2 bytes, reads them back and decodes them
(:func:`bakery.io.textures.decode_texture`), and gives the PSNR of the decoded texels
against the input (peak 1, over the channels the format holds; for the ``_srgb`` formats
the input is taken as the encoded values, as stored). Where ARM's ``astcenc`` command
is found (``BAKERY_ASTCENC``, else ``astcenc-avx2``, ``astcenc-sse4.1``, ``astcenc`` on
PATH), the ASTC formats also get its time (the whole command: start, PNG read, encode
at the same preset on as many threads, ``-j N``) and the PSNR of its blocks on the same image;
without it those fields are None.
"""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

#: ``--quality`` -> astcenc's command-line preset (the presets :mod:`bakery.io.astc_etc` uses)
ASTCENC_PRESETS = {"fast": "-fast", "default": "-medium", "best": "-thorough"}


def astcenc_command() -> str | None:
    """The astcenc executable to compare with, or None."""
    named = os.environ.get("BAKERY_ASTCENC")
    if named:
        return named if os.access(named, os.X_OK) else None
    for name in ("astcenc-avx2", "astcenc-sse4.1", "astcenc"):
        found = shutil.which(name)
        if found:
            return found
    return None


def psnr(decoded: np.ndarray, exact: np.ndarray) -> float:
    """PSNR (dB, peak 1) of ``decoded`` against ``exact`` over their common channels."""
    c = min(decoded.shape[-1], exact.shape[-1])
    mse = float(np.mean((decoded[..., :c].astype(np.float64) - exact[..., :c]) ** 2))
    return math.inf if mse == 0 else 10.0 * math.log10(1.0 / mse)


def _best(fn, repeat: int):
    best, out = math.inf, None
    for _ in range(max(1, repeat)):
        start = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - start)
    return out, best


def format_rows(image: np.ndarray, formats: list[str], repeat: int = 3,
                quality: str = "default") -> list[dict]:
    """One row per format: ``format``, ``bits_per_texel``, ``bytes`` (level 0's blocks),
    ``encode_s`` (best of ``repeat``), ``psnr_db`` (of the KTX2 file, decoded) and, for ASTC,
    ``astcenc_s`` / ``astcenc_psnr_db`` (None without the astcenc command).

    ``image``: ``(H, W, 4)`` float32 in [0, 1]."""
    from bakery.io.textures import FORMATS, decode_texture, encode_texture, ktx2_bytes, read_ktx2

    image = np.clip(np.asarray(image, np.float32), 0.0, 1.0)
    exact = np.round(image * 255.0) / 255.0            # the 8 bits every encoder is given
    tool = astcenc_command()
    rows = []
    for fmt in formats:
        _, _, block_bytes, side, _ = FORMATS[fmt]
        tex, elapsed = _best(lambda f=fmt: encode_texture(f, [[image]], quality=quality),
                             repeat)
        back = decode_texture(read_ktx2(ktx2_bytes(tex)))[0][0]
        row = {"format": fmt, "bits_per_texel": 8.0 * block_bytes / (side * side),
               "bytes": len(tex.levels[0][0]), "encode_s": elapsed,
               "psnr_db": psnr(back, exact), "quality": quality}
        if fmt.startswith("astc"):
            row["astcenc_s"], row["astcenc_psnr_db"] = (None, None) if tool is None else \
                _astcenc_row(tool, image, fmt, side, quality, repeat, exact)
        rows.append(row)
    return rows


def _astcenc_row(tool: str, image: np.ndarray, fmt: str, side: int, quality: str,
                 repeat: int, exact: np.ndarray) -> tuple[float, float]:
    """astcenc's time (best of ``repeat``, the whole command) and the PSNR of its blocks,
    decoded by astcenc's own decompressor (the ``astc_encoder`` package)."""
    from bakery.io import images
    from bakery.ops.parallel import default_threads

    h, w = image.shape[:2]
    with tempfile.TemporaryDirectory(prefix="bakery-astcenc-") as folder:
        src, out = Path(folder) / "in.png", Path(folder) / "out.astc"
        images.write_image(src, np.round(image * 255.0).astype(np.uint8), depth="8")
        mode = "-cs" if fmt.endswith("_srgb") else "-cl"
        command = [tool, mode, str(src), str(out), f"{side}x{side}",
                   ASTCENC_PRESETS[quality], "-j", str(default_threads()), "-silent"]
        _, elapsed = _best(lambda: subprocess.run(command, check=True, capture_output=True,
                                                  timeout=600), repeat)
        blocks = out.read_bytes()[16:]                 # the .astc header is 16 bytes
    from astc_encoder import ASTCConfig, ASTCContext, ASTCImage, ASTCProfile, ASTCSwizzle, ASTCType

    profile = ASTCProfile.LDR_SRGB if fmt.endswith("_srgb") else ASTCProfile.LDR
    context = ASTCContext(ASTCConfig(profile, side, side, 1, 60.0), 1)
    decoded = context.decompress(blocks, ASTCImage(ASTCType.U8, w, h, 1), ASTCSwizzle())
    texels = np.frombuffer(decoded.data, np.uint8).reshape(h, w, 4) / 255.0
    return elapsed, psnr(texels, exact)
