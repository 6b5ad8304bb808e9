"""Golden comparisons for ``expect:`` entries, with metrics suited to each kind of output.

==========  ========================================================  =====================
metric      what is compared                                          tolerances (defaults)
==========  ========================================================  =====================
angle       normal maps (PNG decoded 2c - 1, EXR signed): the angle   ``max_deg`` (0.5),
            between normals, over texels the golden covers            ``mean_deg`` (none)
ldr         8/16-bit images: per-texel max absolute difference on     ``max_abs`` (1/255),
            the 0-1 scale; ``max_percent`` of texels may exceed it    ``max_percent`` (0)
hdr         float images: ``|log(1 + a) - log(1 + b)|`` (negative     ``max_log`` (1e-3),
            values clamped to 0) per channel                          ``max_percent`` (0)
mesh        meshes: vertex count, face count, largest vertex and      ``max_distance`` (1e-6
            UV distance; glTF TANGENTs (largest angle, signs) when    x diagonal), 1e-6 UV,
            the golden stores them                                    ``max_tangent_deg`` (0.01)
==========  ========================================================  =====================

The default metric follows the op (normal maps: angle) and the file (mesh
extensions: mesh; float images: hdr; else ldr). On failure a difference
image (white = worst) is written for image metrics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

MESH_EXTS = (".obj", ".ply", ".glb", ".gltf", ".stl", ".off")
METRICS = ("angle", "ldr", "hdr", "mesh")


@dataclass
class Comparison:
    ok: bool
    metric: str
    figures: dict = field(default_factory=dict)
    message: str = ""
    diff: np.ndarray | None = None


def default_metric(op: str, path: Path, info=None) -> str:
    if path.suffix.lower() in MESH_EXTS:
        return "mesh"
    if op in ("normal", "normal_object"):
        return "angle"
    if info is not None and not info.is_integer:
        return "hdr"
    return "ldr"


def compare(output: Path, expect: dict, op: str) -> Comparison:
    """Compare ``output`` with ``expect['golden']`` under the entry's metric and tolerances."""
    golden = Path(expect["golden"])
    if not golden.exists():
        return Comparison(False, expect.get("metric", "?"),
                          message=f"golden {golden} does not exist (run with --update-goldens)")
    if not output.exists():
        return Comparison(False, expect.get("metric", "?"),
                          message=f"output {output} was not written")
    if output.suffix.lower() in MESH_EXTS:
        return _compare_meshes(output, golden, expect)
    from bakery.io import images

    a, info = images.read_image(output)
    b, ginfo = images.read_image(golden)
    metric = expect.get("metric") or default_metric(op, output, info)
    if metric not in METRICS:
        return Comparison(False, metric, message=f"unknown metric '{metric}'; use {METRICS}")
    if a.shape != b.shape:
        return Comparison(False, metric, message=f"size {a.shape} differs from the golden's "
                          f"{b.shape}")
    if metric == "angle":
        return _angle(a, info, b, ginfo, expect)
    if metric == "hdr":
        d = np.abs(np.log1p(np.maximum(a, 0)) - np.log1p(np.maximum(b, 0))).max(axis=-1)
        tol = float(expect.get("max_log", 1e-3))
    else:
        d = np.abs(a - b).max(axis=-1)
        tol = float(expect.get("max_abs", 1.0 / 255 + 1e-6))
    return _judge(metric, d, tol, float(expect.get("max_percent", 0.0)))


def _judge(metric, d, tol, max_percent) -> Comparison:
    over = d > tol
    percent = 100.0 * float(over.mean())
    ok = percent <= max_percent
    figures = {"max": float(d.max()), "percent_over": percent, "tolerance": tol}
    msg = "" if ok else (f"{percent:.3f}% of texels differ by more than {tol:g} "
                         f"(allowed {max_percent:g}%); worst {d.max():.4g}")
    return Comparison(ok, metric, figures, msg, None if ok else d / max(float(d.max()), 1e-30))


def _angle(a, info, b, ginfo, expect) -> Comparison:
    from bakery.ops.normals import reconstruct_z
    from bakery.ops.quantise import decode_unsigned
    from bakery.ops.vectors import angle_deg

    def normals(px, image_info):
        n = decode_unsigned(px[..., :3]) if image_info.is_integer else px[..., :3]
        return reconstruct_z(n[..., :2]) if n.shape[-1] == 2 else n   # X/Y maps (BC5)

    na, nb = normals(a, info), normals(b, ginfo)
    valid = np.linalg.norm(nb, axis=-1) > 0.5
    if not valid.any():
        return Comparison(False, "angle", message="the golden holds no normals")
    ang = np.zeros(valid.shape, np.float32)
    ang[valid] = angle_deg(na[valid], nb[valid])
    max_deg, mean = float(ang[valid].max()), float(ang[valid].mean())
    tol = float(expect.get("max_deg", 0.5))
    ok = max_deg <= tol and ("mean_deg" not in expect or mean <= float(expect["mean_deg"]))
    msg = "" if ok else f"normals differ by up to {max_deg:.3f} deg (mean {mean:.4f}); " \
                        f"allowed {tol:g} deg" + (f", mean {expect['mean_deg']:g}"
                                                  if "mean_deg" in expect else "")
    return Comparison(ok, "angle", {"max_deg": max_deg, "mean_deg": mean}, msg,
                      None if ok else ang / max(max_deg, 1e-30))


def _compare_meshes(output: Path, golden: Path, expect: dict) -> Comparison:
    from bakery.io.meshes import load_mesh
    from bakery.ops.meshgeom import bbox_diagonal

    a, b = load_mesh(output), load_mesh(golden)
    if (a.n_vertices, a.n_faces) != (b.n_vertices, b.n_faces):
        return Comparison(False, "mesh", message=f"{a.n_vertices} vertices / {a.n_faces} faces, "
                          f"the golden has {b.n_vertices} / {b.n_faces}")
    dist = float(np.linalg.norm(a.positions - b.positions, axis=1).max())
    tol = float(expect.get("max_distance", 1e-6 * bbox_diagonal(b.positions)))
    uv = 0.0
    if (a.uvs is None) != (b.uvs is None):
        return Comparison(False, "mesh", message="one mesh has UVs and the other not")
    if a.uvs is not None:
        uv = float(np.abs(a.uvs - b.uvs).max())
    uv_tol = float(expect.get("max_uv_distance", 1e-6))
    ok = dist <= tol and uv <= uv_tol
    msg = "" if ok else f"vertices move up to {dist:.3g} (allowed {tol:.3g}), UVs up to " \
                        f"{uv:.3g} (allowed {uv_tol:g})"
    figures = {"max_distance": dist, "max_uv_distance": uv}
    tangent = _compare_tangents(output, golden, expect)
    if tangent is not None:
        t_ok, t_figures, t_msg = tangent
        figures.update(t_figures)
        ok = ok and t_ok
        msg = "; ".join(m for m in (msg, t_msg) if m)
    return Comparison(ok, "mesh", figures, msg)


def _compare_tangents(output: Path, golden: Path, expect: dict):
    """glTF TANGENTs of two meshes: the largest angle and the signs that differ; None when
    the golden stores none."""
    if golden.suffix.lower() not in (".glb", ".gltf"):
        return None
    from bakery.io.gltf import read_tangents

    b = read_tangents(golden)
    if b is None:
        return None
    a = read_tangents(output) if output.suffix.lower() in (".glb", ".gltf") else None
    if a is None or len(a) != len(b):
        return False, {}, "the golden stores tangents and the output does not (or fewer)"
    cos = np.einsum("ij,ij->i", a[:, :3], b[:, :3]) / np.maximum(
        np.linalg.norm(a[:, :3], axis=1) * np.linalg.norm(b[:, :3], axis=1), 1e-30)
    deg = float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max()) if len(a) else 0.0
    signs = int((np.sign(a[:, 3]) != np.sign(b[:, 3])).sum())
    tol = float(expect.get("max_tangent_deg", 0.01))
    ok = deg <= tol and signs == 0
    msg = "" if ok else (f"tangents turn up to {deg:.3g} deg (allowed {tol:g}), "
                         f"{signs} signs differ")
    return ok, {"max_tangent_deg": deg, "tangent_signs_differ": signs}, msg


def write_diff(path: Path, diff: np.ndarray) -> str:
    """A grey difference image (white = the worst texel) as PNG."""
    from bakery.io import images

    images.write_image(path, np.clip(diff, 0, 1).astype(np.float32), colorspace="data")
    return str(path)
