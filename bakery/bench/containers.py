"""Benchmark of the GPU containers: each block format and encoder profile, its error and
its time, per mip level, against the uncompressed container measured in the same run.

* normal map (an analytic sine field's normals, size^2, full chain): BC5 fast / default /
  best against RGBA8 (the uncompressed baseline, also (n + 1) / 2 in 8 bits); error in
  degrees of the decoded blocks (Z rebuilt) against the float normals;
* HDR cube map (an analytic sky with a sun, faces of size / 4, full chain): BC6H fast /
  default / best against RGBA16F; relative error over texels above 1e-3 and PSNR;
* LDR colour (that cube's sRGB encoding): BC7 sRGB fast / default / best against RGBA8 sRGB;
  PSNR in the encoded values;
* KTX2 Zstandard supercompression: sizes and time at levels 3 and 19.

Time is the encode plus the file's bytes (what ``bakery`` spends beyond the bake); sizes
are the KTX2 files'.
"""

from __future__ import annotations

import time

import numpy as np

from bakery.bench.common import axes_plot, write_json


def _normals(size: int):
    from bakery.ops.normals import height_to_normals, normal_mips
    from bakery.registry import OPS

    t = (np.arange(size) + 0.5) / size
    h = 0.02 * np.sin(2 * np.pi * 3 * t)[None, :] * np.cos(2 * np.pi * 2 * t)[:, None]
    normals, _ = height_to_normals(h.astype(np.float32), OPS["normal"].parameters(scale=1.0,
                                                                       border="wrap"))
    return [normals] + normal_mips(normals)


def _sky(face: int):
    from bakery.ops.cube import cube_mips, latlong_to_cube

    w = 4 * face
    x = (np.arange(w) + 0.5) / w
    y = (np.arange(w // 2) + 0.5) / (w // 2)
    u, v = np.meshgrid(x, y)
    sky = np.stack([0.3 + 0.7 * v, 0.5 + 0.5 * v, 1.0 + 0.0 * v], -1) * (0.2 + v[..., None])
    sun = 2000.0 * np.exp(-(((u - 0.3) / 0.01) ** 2 + ((v - 0.7) / 0.02) ** 2))
    env = (sky + sun[..., None]).astype(np.float32)
    faces, _ = latlong_to_cube(env, face, longitude="unity", rotate=0.0,
                               filter="auto", samples=None)
    return [faces] + cube_mips(faces)


def _timed(fn):
    start = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - start


def _normal_rows(levels, say) -> list:
    from bakery.io.textures import decode_texture, encode_texture, ktx2_bytes
    from bakery.ops.normals import reconstruct_z
    from bakery.ops.quantise import decode_unsigned, encode_unsigned
    from bakery.ops.vectors import unit_angle_deg, unit_vectors

    rows = []
    for fmt, quality in (("rgba8", "default"), ("bc5", "fast"), ("bc5", "default"),
                         ("bc5", "best")):
        stored = [[encode_unsigned(lv[..., :2] if fmt == "bc5" else lv)] for lv in levels]
        tex, seconds = _timed(lambda s=stored, f=fmt, q=quality:
                              encode_texture(f, s, quality=q))
        data, write_s = _timed(lambda t=tex: ktx2_bytes(t))
        per_level = []
        for level, (back,) in zip(levels, decode_texture(tex), strict=True):
            xy = decode_unsigned(back[..., :2])
            got = reconstruct_z(xy) if fmt == "bc5" else unit_vectors(
                decode_unsigned(back[..., :3]))
            ang = unit_angle_deg(level.reshape(-1, 3), got.reshape(-1, 3))
            per_level.append((float(ang.mean()), float(ang.max())))
        rows.append({"kind": "normal map", "format": fmt, "quality": quality,
                     "seconds": seconds + write_s, "bytes": len(data),
                     "mean_deg": per_level[0][0], "max_deg": per_level[0][1],
                     "mips_max_deg": max(m for _, m in per_level[1:]) if len(per_level) > 1
                     else per_level[0][1], "levels": per_level})
        say(f"normal {fmt} {quality}: {rows[-1]['seconds']:.3f}s, "
            f"{rows[-1]['mean_deg']:.3f} deg mean")
    return rows


def _hdr_rows(levels, say) -> list:
    from bakery.bakes.figures import hdr_error
    from bakery.io.textures import decode_texture, encode_texture, ktx2_bytes

    rows = []
    for fmt, quality in (("rgba16f", "default"), ("bc6h", "fast"), ("bc6h", "default"),
                         ("bc6h", "best")):
        stored = [list(lv) for lv in levels]
        tex, seconds = _timed(lambda s=stored, f=fmt, q=quality:
                              encode_texture(f, s, quality=q))
        data, write_s = _timed(lambda t=tex: ktx2_bytes(t))
        per_level = []
        for level, faces in zip(levels, decode_texture(tex), strict=True):
            back = np.stack([f[..., :3] for f in faces])
            per_level.append(hdr_error(level[..., :3], back))
        rows.append({"kind": "HDR cube", "format": fmt, "quality": quality,
                     "seconds": seconds + write_s, "bytes": len(data),
                     "relative_error_mean": per_level[0]["relative_error_mean"],
                     "relative_error_p99": per_level[0]["relative_error_p99"],
                     "psnr_db": per_level[0]["psnr_db"],
                     "mips_worst_relative_mean": max(p["relative_error_mean"]
                                                     for p in per_level[1:]),
                     "levels": per_level})
        say(f"cube {fmt} {quality}: {rows[-1]['seconds']:.3f}s, "
            f"{rows[-1]['relative_error_mean']:.4f} relative")
    return rows


def _ldr_rows(levels, say) -> list:
    from bakery.io.textures import decode_texture, encode_texture, ktx2_bytes
    from bakery.ops.color import linear_to_srgb

    encoded = [np.stack([linear_to_srgb(f) for f in lv]) for lv in levels]
    rows = []
    for fmt, quality in (("rgba8_srgb", "default"), ("bc7_srgb", "fast"),
                         ("bc7_srgb", "default"), ("bc7_srgb", "best")):
        tex, seconds = _timed(lambda f=fmt, q=quality:
                              encode_texture(f, [list(lv) for lv in encoded], quality=q))
        data, write_s = _timed(lambda t=tex: ktx2_bytes(t))
        faces = np.stack([f[..., :3] for f in decode_texture(tex)[0]])
        ref = np.round(np.clip(encoded[0][..., :3], 0, 1) * 255) / 255
        mse = float(np.mean((faces - encoded[0][..., :3]) ** 2))
        mse_ref = float(np.mean((ref - encoded[0][..., :3]) ** 2))
        rows.append({"kind": "LDR colour", "format": fmt, "quality": quality,
                     "seconds": seconds + write_s, "bytes": len(data),
                     "psnr_db": 10 * np.log10(1.0 / max(mse, 1e-20)),
                     "psnr_8bit_db": 10 * np.log10(1.0 / max(mse_ref, 1e-20))})
        say(f"ldr {fmt} {quality}: {rows[-1]['seconds']:.3f}s, {rows[-1]['psnr_db']:.1f} dB")
    return rows


def _zstd_rows(levels, say) -> list:
    from bakery.io.textures import encode_texture, ktx2_bytes

    tex = encode_texture("rgba16f", [list(lv) for lv in levels])
    rows = []
    for level in (None, 3, 19):
        data, seconds = _timed(lambda z=level: ktx2_bytes(tex, zstd_level=z))
        rows.append({"zstd": level or 0, "bytes": len(data), "seconds": seconds})
        say(f"zstd {level}: {len(data)} bytes, {seconds:.3f}s")
    return rows


def run(size: int = 1024, repeat: int = 1, progress=None) -> dict:
    """``size``: the normal map's side; the cube's faces are ``size / 4``."""
    say = progress or (lambda _m: None)
    normals = _normals(size)
    sky = _sky(max(4, size // 4))
    return {"benchmark": "containers", "size": size, "repeat": repeat,
            "normal": _normal_rows(normals, say), "hdr": _hdr_rows(sky, say),
            "ldr": _ldr_rows(sky, say), "zstd": _zstd_rows(sky, say)}


#: per table: its title, and the error columns (heading, key, format)
_TABLES = (
    ("normal", "normal map", (("mean deg", "mean_deg", ".3f"), ("max deg", "max_deg", ".2f"),
                              ("mips max", "mips_max_deg", ".2f"))),
    ("hdr", "HDR cube", (("rel mean", "relative_error_mean", ".4f"),
                         ("rel p99", "relative_error_p99", ".4f"), ("PSNR dB", "psnr_db", ".1f"))),
    ("ldr", "LDR colour", (("PSNR dB", "psnr_db", ".1f"),)),
)


def render(result: dict) -> str:
    lines = [(f"containers benchmark: {result['size']}^2 normal map, "
              f"{result['size'] // 4}^2 cube faces, whole mip chains; ratio = time / the "
              "uncompressed format's in the same run")]
    for key, title, columns in _TABLES:
        rows = result[key]
        base = rows[0]["seconds"]
        lines.append(f"{title:<12} {'format':<11} {'quality':<8} {'time s':>7} {'ratio':>6} "
                     f"{'KB':>7} " + " ".join(f"{head:>9}" for head, _, _ in columns))
        for r in rows:
            lines.append(f"{'':<12} {r['format']:<11} {r['quality']:<8} {r['seconds']:>7.3f} "
                         f"{r['seconds'] / base:>6.2f} {r['bytes'] / 1024:>7.0f} "
                         + " ".join(f"{r[field]:>9{fmt}}" for _, field, fmt in columns))
    lines.append("zstd (RGBA16F cube): " + ", ".join(
        f"level {r['zstd']}: {r['bytes'] / 1024:.0f} KB in {r['seconds']:.3f}s"
        for r in result["zstd"]))
    return "\n".join(lines)


def plot(result: dict, path: str) -> bool:
    def draw(ax):
        for r in result["normal"]:
            y = max(r["mean_deg"], 1e-4)
            ax.scatter(r["seconds"], y)
            ax.annotate(f"{r['format']} {r['quality']}", (r["seconds"], y), fontsize=6)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("encode + file (s)")
        ax.set_ylabel("normal map mean error (deg)")
    return axes_plot(path, draw, (6, 4))


__all__ = ["plot", "render", "run", "write_json"]
