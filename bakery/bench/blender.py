"""Blender's MikkTSpace as a development oracle (optional: never needed by the tests).

Blender is on the package index as ``bpy``; it pins its own numpy, so it lives in a
virtual environment of its own::

    python -m venv .oracle && .oracle/bin/pip install bpy
    export BAKERY_BPY_PYTHON=$PWD/.oracle/bin/python

:func:`blender_tangents` sends a mesh (per-corner UVs and normals) to that interpreter,
which builds it as a Blender mesh with those custom normals, runs ``Mesh.calc_tangents``
and sends back, per corner, Blender's tangent, bitangent sign and the corner normal
Blender used (its custom-normal encoding rounds them), so that bakery can be compared
with Blender given exactly the same normals.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

_SCRIPT = r'''
import sys
import numpy as np
import bpy

d = np.load(sys.argv[1])
sizes = d["sizes"]
loops = d["loops"]
starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
faces = [tuple(int(v) for v in loops[s:s + n]) for s, n in zip(starts, sizes)]
mesh = bpy.data.meshes.new("oracle")
mesh.from_pydata(d["positions"].tolist(), [], faces)
mesh.update(calc_edges=True)
uv = mesh.uv_layers.new(name="UV")
uv.data.foreach_set("uv", d["uvs"].astype(np.float32).ravel())
mesh.shade_smooth()
mesh.normals_split_custom_set(d["normals"].tolist())
mesh.calc_tangents(uvmap="UV")
n = len(loops)
tangent = np.empty(3 * n, np.float32)
sign = np.empty(n, np.float32)
normal = np.empty(3 * n, np.float32)
mesh.loops.foreach_get("tangent", tangent)
mesh.loops.foreach_get("bitangent_sign", sign)
mesh.corner_normals.foreach_get("vector", normal)
np.savez(sys.argv[2], tangent=tangent.reshape(-1, 3), sign=sign, normal=normal.reshape(-1, 3),
         version=np.array(bpy.app.version_string))
'''


def blender_python() -> str | None:
    """The interpreter that has ``bpy`` (``BAKERY_BPY_PYTHON``, else this one), or None."""
    path = os.environ.get("BAKERY_BPY_PYTHON")
    if path:
        return path if shutil.which(path) or Path(path).exists() else None
    try:
        import importlib.util

        return sys.executable if importlib.util.find_spec("bpy") else None
    except (ImportError, ValueError):
        return None


def blender_tangents(python: str, positions, loops, sizes, corner_uvs, corner_normals,
                     timeout: float = 600.0) -> dict:
    """Blender's per-corner ``tangent`` ``(C, 3)``, ``sign`` ``(C,)`` and ``normal``
    ``(C, 3)`` for polygons given as ``loops`` (vertex index per corner) and ``sizes``
    (3 or 4: Blender computes tangents on triangles and quads only)."""
    with tempfile.TemporaryDirectory(prefix="bakery-blender-") as tmp:
        src, out, script = Path(tmp, "in.npz"), Path(tmp, "out.npz"), Path(tmp, "oracle.py")
        np.savez(src, positions=np.asarray(positions, np.float64), loops=np.asarray(loops),
                 sizes=np.asarray(sizes), uvs=np.asarray(corner_uvs, np.float32),
                 normals=np.asarray(corner_normals, np.float32))
        script.write_text(_SCRIPT)
        res = subprocess.run([python, str(script), str(src), str(out)], check=False,
                             capture_output=True,
                             text=True, timeout=timeout)
        if res.returncode != 0 or not out.exists():
            raise RuntimeError(f"Blender failed: {res.stderr.strip()[-2000:]}")
        with np.load(out) as d:
            return {k: d[k] for k in ("tangent", "sign", "normal")} | {
                "version": str(np.load(out)["version"])}


def compare_with_blender(python: str, positions, uvs, normals, polygons) -> dict:
    """bakery's MikkTSpace against Blender's on one mesh (per-vertex arrays, ``polygons``
    ``(P, 4)``), bakery given the corner normals Blender used. Angles in degrees."""
    from bakery.ops.tangents import mikktspace

    polygons = np.asarray(polygons)
    sizes = np.where(polygons[:, 3] >= 0, 4, 3)
    used = np.ones(polygons.shape, bool)
    used[:, 3] = sizes == 4
    corner_vertex = polygons[used]                    # row-major: corners in face order
    # Blender's vertices: one per corner (a face may not repeat a vertex in Blender, and
    # MikkTSpace welds corners by value, in Blender as in bakery)
    positions = np.asarray(positions)
    blender = blender_tangents(python, positions[corner_vertex], np.arange(len(corner_vertex)),
                               sizes, np.asarray(uvs)[corner_vertex],
                               np.asarray(normals)[corner_vertex])
    # bakery on the same corners: each corner its own vertex (MikkTSpace welds by value)
    c = len(corner_vertex)
    corner_polys = np.full(polygons.shape, -1, np.int64)
    corner_polys[used] = np.arange(c)
    ours = mikktspace(np.asarray(positions)[corner_vertex], blender["normal"],
                      np.asarray(uvs)[corner_vertex], corner_polys)
    t = ours.tangent[used]
    s = ours.sign[used]
    a = t / np.maximum(np.linalg.norm(t, axis=1, keepdims=True), 1e-30)
    b = blender["tangent"] / np.maximum(np.linalg.norm(blender["tangent"], axis=1,
                                                       keepdims=True), 1e-30)
    deg = np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=1),
                                np.einsum("ij,ij->i", a, b)))
    return {"corners": c, "mean_deg": float(deg.mean()), "max_deg": float(deg.max()),
            "p99_deg": float(np.percentile(deg, 99)),
            "sign_agreement": float((s == blender["sign"]).mean()),
            "bit_identical": float((t == blender["tangent"]).all(axis=1).mean()),
            "blender": blender["version"]}

_CYCLES = r"""
import json, sys, time
import bpy
args = sys.argv[sys.argv.index("--") + 1:]
low_path, high_path, size, ao_rays, reach, ao_dist, space, out_dir, margin, groups = args
size, ao_rays, reach, ao_dist = int(size), int(ao_rays), float(reach), float(ao_dist)
t0 = time.perf_counter()
bpy.ops.wm.read_factory_settings(use_empty=True)
# the files as stored (no axis conversion), so that they stay aligned; every object of a
# file (an OBJ's named objects) kept
def load(path):
    if path.lower().endswith(".ply"):
        bpy.ops.wm.ply_import(filepath=path, forward_axis="Y", up_axis="Z")
    else:
        bpy.ops.wm.obj_import(filepath=path, forward_axis="Y", up_axis="Z")
    obs = sorted(bpy.context.selected_objects, key=lambda ob: ob.name)
    for ob in obs:
        ob.data.shade_smooth()
    return obs
lows = load(low_path)
highs = load(high_path) if high_path != "-" else []
# the bakes: each low object from its high objects (one bake each, into the one image)
if groups == "-":
    groups = [(lows[0], highs)]
else:
    groups = [(bpy.data.objects[lo], [bpy.data.objects[h] for h in his])
              for lo, his in json.loads(groups)]
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.render.threads_mode = "FIXED"
scene.render.threads = 2
world = bpy.data.worlds.new("w")
scene.world = world
world.light_settings.distance = ao_dist
mat = bpy.data.materials.new("bake")
mat.use_nodes = True
node = mat.node_tree.nodes.new("ShaderNodeTexImage")
mat.node_tree.nodes.active = node
for low, _ in groups:
    low.data.materials.clear()      # the OBJ's own material would hold the faces
    low.data.materials.append(mat)
bake = scene.render.bake
bake.cage_extrusion = reach
bake.max_ray_distance = 2 * reach
bake.margin = int(margin)
t_import = time.perf_counter() - t0
times, group_times = {}, []
kinds = [("NORMAL", 1)] + ([("AO", ao_rays)] if ao_rays else [])
for kind, samples in kinds:
    img = bpy.data.images.new(kind, size, size, float_buffer=False)
    img.colorspace_settings.name = "Non-Color"
    node.image = img
    scene.cycles.samples = samples
    times[kind] = 0.0
    for i, (low, his) in enumerate(groups):
        bpy.ops.object.select_all(action="DESELECT")
        for high in his:
            high.select_set(True)
        low.select_set(True)
        bpy.context.view_layer.objects.active = low
        bake.use_selected_to_active = bool(his)
        bake.use_clear = i == 0         # later groups keep the texels of earlier ones
        t = time.perf_counter()
        bpy.ops.object.bake(type=kind, normal_space=space)
        seconds = time.perf_counter() - t
        times[kind] += seconds
        if kind == "NORMAL":
            group_times.append(seconds)
    img.filepath_raw = f"{out_dir}/{kind.lower()}.png"
    img.file_format = "PNG"
    img.save()
json.dump({"import_s": t_import, "normal_s": times["NORMAL"], "ao_s": times.get("AO", 0.0),
           "group_normal_s": group_times, "version": bpy.app.version_string},
          open(f"{out_dir}/cycles.json", "w"))
"""


def cycles_bake(python: str, low, high, size: int, out_dir, *, ao_rays: int = 0,
                reach: float = 0.0, ao_distance: float = 1.0, normal_space: str = "TANGENT",
                margin: int = 16, groups: list | None = None,
                timeout: float = 3600.0) -> dict:
    """Blender's Cycles bake (CPU, 2 threads) of a normal map (``normal_space`` TANGENT or
    OBJECT) and, with ``ao_rays``, AO, onto ``low``'s UVs: selected-to-active from ``high``
    (cage extrusion ``reach``, rays up to twice that), or of ``low`` itself when ``high`` is
    None; ``margin`` texels of Blender's margin around the charts.

    With ``groups`` (``[(low object, [high objects]), ...]``, the objects' names in the
    files: an OBJ's ``o`` names) one selected-to-active bake per group, as Blender users
    bake a multi-part asset: the group's low object active, its high objects selected, each
    bake into the same image (the first clears it); without, one bake of the files' first
    low object from every high object.

    Writes ``normal.png`` (and ``ao.png``) into ``out_dir``; returns Blender's own timings
    (import, each kind of bake summed over the groups, ``group_normal_s`` per group) and
    version, and the whole process's wall time, CPU time and peak memory
    (:func:`bakery.bench.common.measure_child`). Raises RuntimeError when Blender fails."""
    import json

    from bakery.bench.common import measure_child

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    script = out_dir / "cycles_bake.py"
    script.write_text(_CYCLES)
    try:
        usage = measure_child([python, str(script), "--", str(low), str(high or "-"),
                               str(size), str(ao_rays), str(reach), str(ao_distance),
                               normal_space, str(out_dir), str(margin),
                               json.dumps(groups) if groups else "-"], timeout=timeout)
    except RuntimeError as exc:
        raise RuntimeError(f"Blender failed: {str(exc).strip()[-2000:]}") from None
    if not (out_dir / "cycles.json").exists():
        raise RuntimeError("Blender failed: it wrote no timings")
    return {**usage, **json.loads((out_dir / "cycles.json").read_text())}
