"""Benchmark of the tangent frames: speed, agreement with the reference and Blender, a
fresh-process object-space bake, the OBJ reader.

* frames: MikkTSpace on a ~300k-corner UV sphere against bakery's previous simplified
  frames (kept here as the baseline: corners grouped by vertex index and handedness,
  3D-angle weights), same run; and the angle between the two.
* agreement: per corner, against the compiled reference (``BAKERY_MIKKTSPACE_LIB``,
  bit-identical corners) and Blender (``BAKERY_BPY_PYTHON``, mean and max degrees, sign
  agreement, bakery given the corner normals Blender used), on the shared assets
  (``BAKERY_ASSETS``; meshes without UVs get spherical UVs, per vertex, quads kept) and
  analytic meshes; each oracle is skipped, and said so, when absent.
* fresh process: ``bakery normal --space object`` at 2048^2 on a 100k-triangle OBJ run
  as a user runs it (a subprocess), its report's parts (read, frames, raster, bake,
  write) and the wall time of the whole command.
* OBJ reader: bakery's reader (quads kept) against trimesh's loader on that file.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bakery.bench.common import axes_plot, median_time, write_json
from bakery.bench.mesh import ASSETS, uv_sphere


def previous_frames(positions, faces, uvs, normals):
    """bakery's frames before MikkTSpace (the baseline): per-face dP/du, corners grouped by
    vertex index and handedness, weighted by the 3D corner angle, Gram-Schmidt."""
    p = positions[faces]
    t = uvs[faces]
    e1, e2 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    d1, d2 = t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]
    det = d1[:, 0] * d2[:, 1] - d2[:, 0] * d1[:, 1]
    ok = np.abs(det) > 1e-14
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    dpdu = (e1 * d2[:, 1:2] - e2 * d1[:, 1:2]) * inv[:, None]
    dpdv = (e2 * d1[:, 0:1] - e1 * d2[:, 0:1]) * inv[:, None]
    fn = np.cross(e1, e2)
    sign = np.where(np.einsum("ij,ij->i", np.cross(dpdu, dpdv), fn) < 0, -1.0, 1.0)
    angles = np.zeros(faces.shape)
    for k in range(3):
        a = p[:, (k + 1) % 3] - p[:, k]
        b = p[:, (k + 2) % 3] - p[:, k]
        cos = np.einsum("ij,ij->i", a, b) / np.maximum(
            np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-30)
        angles[:, k] = np.arccos(np.clip(cos, -1, 1))
    group = 2 * faces + (sign[:, None] < 0)
    acc = np.zeros((2 * len(positions), 3))
    vn = normals[faces]
    for k in range(3):
        n_k = vn[:, k]
        tk = dpdu - n_k * np.einsum("ij,ij->i", dpdu, n_k)[:, None]
        length = np.linalg.norm(tk, axis=1)
        good = ok & (length > 0)
        tk[good] /= length[good, None]
        tk[~good] = 0.0
        np.add.at(acc, group[:, k], tk * angles[:, k:k + 1])
    tangent = acc[group].reshape(-1, 3)
    tangent -= vn.reshape(-1, 3) * np.einsum("ij,ij->i", tangent, vn.reshape(-1, 3))[:, None]
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-30)
    return tangent.reshape(faces.shape + (3,)), np.repeat(sign[:, None], 3, axis=1)


def _angle(a, b):
    a = a / np.maximum(np.linalg.norm(a, axis=-1, keepdims=True), 1e-30)
    b = b / np.maximum(np.linalg.norm(b, axis=-1, keepdims=True), 1e-30)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1),
                                 np.einsum("...i,...i->...", a, b)))


def _bench_frames(repeat: int, sphere, say) -> dict:
    from bakery.ops.tangents import compile_kernels, compute_tangents

    compile_kernels()
    p, f, uv, n = uv_sphere(*sphere)
    ours = median_time(lambda: compute_tangents(p, f, uv, n), repeat)
    before = median_time(lambda: previous_frames(p, f, uv, n), repeat)
    new = compute_tangents(p, f, uv, n)
    old_t, old_s = previous_frames(p, f, uv, n)
    deg = _angle(new.tangent, old_t)
    say(f"frames, {3 * len(f):,} corners: {ours:.3f}s vs previous {before:.3f}s "
        f"({ours / before:.2f}x)")
    return {"corners": 3 * len(f), "mikktspace_s": ours, "previous_s": before,
            "ratio": ours / before, "vs_previous_mean_deg": float(deg.mean()),
            "vs_previous_max_deg": float(deg.max()),
            "sign_agreement_previous": float((new.sign == old_s).mean())}


def _spherical_uvs(positions):
    c = positions - positions.mean(axis=0)
    r = np.maximum(np.linalg.norm(c, axis=1), 1e-12)
    u = 0.5 + np.arctan2(c[:, 0], c[:, 2]) / (2 * np.pi)
    v = 0.5 + np.arcsin(np.clip(c[:, 1] / r, -1, 1)) / np.pi
    return np.stack([u, v], 1)


def _meshes() -> list:
    """(name, positions, uvs, normals, polygons) to compare on."""
    from bakery.io.meshes import load_mesh
    from bakery.ops.meshgeom import vertex_normals
    from bakery.ops.tangents import as_polygons

    out = []
    for name in ("spot.obj", "fuze.obj", "Duck.glb", "suzanne.obj", "teapot.obj",
                 "fandisk.obj", "stanford-bunny.obj"):
        path = ASSETS / name
        if not path.exists():
            continue
        m = load_mesh(path)
        uvs = m.uvs if m.uvs is not None else _spherical_uvs(m.positions)
        n = m.normals if m.normals is not None else vertex_normals(m.positions, m.faces)
        polys = m.polygons if m.polygons is not None else as_polygons(m.faces)
        label = name if m.uvs is not None else f"{name} (spherical UVs)"
        out.append((label, m.positions, uvs, n, polys))
    p, f, uv, n = uv_sphere(64, 32)
    out.append(("uv sphere 64x32", p, uv, n, as_polygons(f)))
    # a torus of quads, and the same written with one vertex per corner
    k, j = np.meshgrid(np.arange(25), np.arange(13))
    a, b = 2 * np.pi * k / 24, 2 * np.pi * j / 12
    normal = np.stack([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)], -1)
    pos = (np.stack([np.cos(a), np.sin(a), 0 * a], -1) + 0.35 * normal).reshape(-1, 3)
    uv = np.stack([k / 24, j / 12], -1).reshape(-1, 2)
    s = (j[:-1, :-1] * 25 + k[:-1, :-1]).ravel()
    quads = np.stack([s, s + 1, s + 26, s + 25], 1)
    out.append(("torus quads", pos, uv, normal.reshape(-1, 3), quads))
    corner = quads.ravel()
    out.append(("torus, UV per corner", pos[corner], uv[corner],
                normal.reshape(-1, 3)[corner], np.arange(corner.size).reshape(-1, 4)))
    return out


def _bench_agreement(say) -> dict:
    from bakery.bench.blender import blender_python, compare_with_blender

    result = {"reference": None, "blender": None, "meshes": []}
    ref_lib = _reference_library()
    python = blender_python()
    result["reference"] = bool(ref_lib)
    result["blender"] = python
    if not ref_lib:
        say("reference: skipped (set BAKERY_MIKKTSPACE_LIB to a compiled mikktspace.c)")
    if not python:
        say("Blender: skipped (pip install bpy in its own venv, set BAKERY_BPY_PYTHON)")
    for name, p, uv, n, polys in _meshes():
        row = {"mesh": name, "polygons": len(polys),
               "quads": int((polys[:, 3] >= 0).sum())}
        if ref_lib:
            row["reference_bit_identical"] = _reference_agreement(ref_lib, p, uv, n, polys)
        if python:
            res = compare_with_blender(python, p, uv, n, polys)
            row.update({"corners": res["corners"], "blender_mean_deg": res["mean_deg"],
                        "blender_max_deg": res["max_deg"],
                        "blender_sign_agreement": res["sign_agreement"],
                        "blender_version": res["blender"]})
        say(f"agreement {name}: {row}")
        result["meshes"].append(row)
    return result


def _reference_library():
    path = os.environ.get("BAKERY_MIKKTSPACE_LIB")
    if not path or not Path(path).exists():
        return None
    tests = Path(__file__).resolve().parents[2] / "tests"
    sys.path.insert(0, str(tests))
    try:
        import mikk_reference
    except ImportError:
        return None
    finally:
        sys.path.remove(str(tests))
    return mikk_reference


def _reference_agreement(ref, p, uv, n, polys) -> float:
    from bakery.ops.tangents import mikktspace

    ours = mikktspace(p, n, uv, polys)
    t, s = ref.reference_tangents(ref.library(), p, n, uv, polys)
    used = np.ones(polys.shape, bool)
    used[:, 3] = polys[:, 3] >= 0
    same = ((ours.tangent[used].view(np.uint32) == t[used].view(np.uint32)).all(axis=1)
            & (ours.sign[used] == s[used]))
    return float(same.mean())


def _bench_fresh(size: int, repeat: int, sphere, say) -> dict:
    """The object-space bake as a user runs it, in a new process each time."""
    from bakery.io import images
    from bakery.io.meshes import Mesh, save_mesh

    p, f, uv, n = uv_sphere(*sphere)
    with tempfile.TemporaryDirectory(prefix="bakery-bench-") as tmp:
        mesh = Path(tmp, "sphere.obj")
        save_mesh(mesh, Mesh(p, f, uv, n))
        t = (np.arange(size) + 0.5) / size
        h = (0.002 * np.sin(12 * np.pi * t))[None, :] * np.ones((size, 1))
        images.write_image(Path(tmp, "h.exr"), h.astype(np.float32)[..., None])
        cmd = [sys.executable, "-m", "bakery", "normal", "--space", "object", "--mesh",
               str(mesh), str(Path(tmp, "h.exr")), "--border", "wrap", "-o",
               str(Path(tmp, "o.png")), "--report", str(Path(tmp, "r.json")), "-q"]
        walls, reports = [], []
        for _ in range(max(1, repeat) + 1):          # the first run may fill numba's cache
            start = time.perf_counter()
            subprocess.run(cmd, check=True)
            walls.append(time.perf_counter() - start)
            reports.append(json.loads(Path(tmp, "r.json").read_text()))
        timings = reports[-1]["timings"]
        from bakery.io.obj import read_obj

        data = mesh.read_bytes()
        ours = median_time(lambda: read_obj(data), repeat)
        import trimesh

        theirs = median_time(lambda: trimesh.load(str(mesh), process=False), repeat)
    wall = float(np.median(walls[1:]))
    say(f"fresh-process object bake {size}^2 of {len(f):,} triangles: {wall:.2f}s wall "
        f"({timings})")
    return {"size": size, "faces": len(f), "wall_s": wall, "first_wall_s": walls[0],
            "parts_s": timings, "obj_read_s": ours, "trimesh_read_s": theirs,
            "obj_bytes": len(data)}


def run(repeat: int = 3, size: int = 2048, progress=None, sphere=(224, 224)) -> dict:
    """``sphere``: the UV sphere of the frame timing and the fresh-process bake (224 x 224:
    99,904 triangles, 299,712 corners)."""
    say = progress or (lambda _m: None)
    return {"benchmark": "tangents", "repeat": repeat,
            "frames": _bench_frames(repeat, sphere, say), "agreement": _bench_agreement(say),
            "fresh": _bench_fresh(size, repeat, sphere, say)}


def render(result: dict) -> str:
    fr, fresh, ag = result["frames"], result["fresh"], result["agreement"]
    lines = [f"tangents benchmark (median of {result['repeat']})",
             (f"frames, {fr['corners']:,} corners: MikkTSpace {fr['mikktspace_s']:.3f}s vs "
              f"previous frames {fr['previous_s']:.3f}s (ratio {fr['ratio']:.2f}); the two "
              f"differ by {fr['vs_previous_mean_deg']:.5f} deg mean, "
              f"{fr['vs_previous_max_deg']:.4f} max"),
             (f"object-space bake {fresh['size']}^2, {fresh['faces']:,} triangles, fresh "
              f"process: {fresh['wall_s']:.2f}s wall (first run {fresh['first_wall_s']:.2f}s); "
              + ", ".join(f"{k} {v:.3f}s" for k, v in fresh["parts_s"].items())),
             (f"OBJ read ({fresh['obj_bytes'] / 1e6:.1f} MB): bakery {fresh['obj_read_s']:.3f}s"
              f" (quads kept) vs trimesh {fresh['trimesh_read_s']:.3f}s (ratio "
              f"{fresh['obj_read_s'] / fresh['trimesh_read_s']:.2f})")]
    head = f"{'mesh':>34} {'polys':>7} {'quads':>6} {'ref bit-eq':>10} " \
           f"{'Blender mean':>12} {'max deg':>9} {'signs':>6}"
    lines.append(head)
    for m in ag["meshes"]:
        ref = f"{m['reference_bit_identical']:.4f}" if "reference_bit_identical" in m else "-"
        if "blender_mean_deg" in m:
            bl = (f"{m['blender_mean_deg']:>12.6f} {m['blender_max_deg']:>9.5f} "
                  f"{m['blender_sign_agreement']:>6.3f}")
        else:
            bl = f"{'-':>12} {'-':>9} {'-':>6}"
        lines.append(f"{m['mesh']:>34} {m['polygons']:>7} {m['quads']:>6} {ref:>10} {bl}")
    if not ag["reference"]:
        lines.append("reference: not run (BAKERY_MIKKTSPACE_LIB unset)")
    if not ag["blender"]:
        lines.append("Blender: not run (BAKERY_BPY_PYTHON unset, no bpy)")
    return "\n".join(lines)


def plot(result: dict, path: str) -> bool:
    def draw(ax):
        rows = [m for m in result["agreement"]["meshes"] if "blender_max_deg" in m]
        ax.bar([m["mesh"] for m in rows], [max(m["blender_max_deg"], 1e-7) for m in rows])
        ax.set_yscale("log")
        ax.set_ylabel("max deg vs Blender")
        ax.tick_params(axis="x", rotation=60, labelsize=6)
    return axes_plot(path, draw, (7, 4))


__all__ = ["plot", "render", "run", "write_json"]
