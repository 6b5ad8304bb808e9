"""Meshes through trimesh: OBJ, PLY, glTF/GLB, STL, OFF in; OBJ, PLY, GLB out.

Conventions (docs/conventions.md sections 1 and 4):

* UVs have their origin bottom-left, v up (OBJ, Blender). trimesh already
  flips glTF's top-left texture coordinates on load and back on export
  (``uv[:, 1] = 1 - uv[:, 1]`` in its glTF code), so no flip happens here;
  a test checks it on a glTF written by hand.
* UV seams are kept: vertices are the file's unique (position, uv, normal)
  corners (trimesh ``process=False``), never welded here. Code that needs
  a welded mesh (normals for displacement) welds by position itself.
* Quads and polygons are triangulated by trimesh; files with no triangles
  (empty, points or lines only) are refused.
* Scenes (glTF nodes, OBJ groups) are flattened with their node transforms
  (normals through the inverse transpose); the files' normals are kept.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bakery.errors import InputError, OutputError

READ_EXTENSIONS = (".obj", ".ply", ".gltf", ".glb", ".stl", ".off")
WRITE_EXTENSIONS = (".obj", ".ply", ".glb")


@dataclass
class Mesh:
    """A triangle mesh: float64 positions ``(V, 3)``, int64 faces ``(F, 3)``.

    ``uvs`` ``(V, 2)`` (v up) and ``normals`` ``(V, 3)`` (unit) are per
    vertex, vertices split at UV seams and hard edges; either may be None.
    """

    positions: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None = None
    normals: np.ndarray | None = None
    name: str = ""

    @property
    def n_vertices(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])


def _trimesh():
    import trimesh  # heavy: imported only by mesh bakes

    return trimesh


def load_mesh(path: str | os.PathLike) -> Mesh:
    """Read a mesh file; :class:`InputError` for a missing, empty or non-triangle file."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"no such file: {path}", hint="check the mesh path")
    if not path.is_file() or path.stat().st_size == 0:
        raise InputError(f"{path} is empty or not a file", hint="re-export the mesh")
    if path.suffix.lower() not in READ_EXTENSIONS:
        raise InputError(f"{path}: unknown mesh extension '{path.suffix}'",
                         hint=f"bakery reads {', '.join(READ_EXTENSIONS)}")
    trimesh = _trimesh()
    try:
        loaded = trimesh.load(str(path), process=False)
    except Exception as exc:
        raise InputError(f"cannot read {path} as a mesh: {exc}",
                         hint="is it a valid, complete mesh file?") from exc
    if isinstance(loaded, trimesh.Scene):
        # walk the scene graph ourselves: Scene.dump() would drop the files' normals
        parts = []
        for node in loaded.graph.nodes_geometry:
            transform, name = loaded.graph[node]
            geom = loaded.geometry.get(name)
            if isinstance(geom, trimesh.Trimesh):
                parts.append((geom, np.asarray(transform, np.float64)))
    elif isinstance(loaded, trimesh.Trimesh):
        parts = [(loaded, np.eye(4))]
    else:
        parts = []
    parts = [(g, t) for g, t in parts if len(g.faces)]
    if not parts:
        raise InputError(f"{path} has no triangles (it is empty, or holds only points or lines)",
                         hint="bakery bakes onto triangle or polygon meshes")
    return _concatenate(parts, path.stem)


def _concatenate(parts, name: str) -> Mesh:
    """One mesh from (geometry, 4x4 node transform) pairs; normals by the inverse transpose."""
    positions, faces, uvs, normals = [], [], [], []
    offset = 0
    all_uv = all(_uv(g) is not None for g, _ in parts)
    all_n = all("vertex_normals" in g._cache for g, _ in parts)
    for g, t in parts:
        v = np.asarray(g.vertices, np.float64)
        identity = np.array_equal(t, np.eye(4))
        positions.append(v if identity else v @ t[:3, :3].T + t[:3, 3])  # keep file values exact
        f = np.asarray(g.faces, np.int64)
        if np.linalg.det(t[:3, :3]) < 0:
            f = f[:, ::-1]  # a mirroring node transform flips the winding
        faces.append(f + offset)
        if all_uv:
            uvs.append(_uv(g)[:, :2].astype(np.float64))
        if all_n:
            n = np.asarray(g.vertex_normals, np.float64)
            if not identity:
                n = n @ np.linalg.inv(t[:3, :3])
            length = np.linalg.norm(n, axis=1, keepdims=True)
            normals.append(n / np.where(length > 0, length, 1.0))
        offset += len(v)
    mesh = Mesh(np.concatenate(positions), np.concatenate(faces),
                np.concatenate(uvs) if all_uv else None,
                np.concatenate(normals) if all_n else None, name)
    if not np.isfinite(mesh.positions).all():
        raise InputError(f"{name}: the mesh has NaN or infinite vertex positions",
                         hint="repair the mesh in its authoring tool")
    if mesh.uvs is not None and not np.isfinite(mesh.uvs).all():
        mesh.uvs = None
    return mesh


def _uv(part):
    uv = getattr(part.visual, "uv", None)
    if uv is None or len(uv) != len(part.vertices):
        return None
    return np.asarray(uv)


def save_mesh(path: str | os.PathLike, mesh: Mesh) -> str:
    """Write ``mesh`` (with its UVs and normals) atomically to OBJ, PLY or GLB."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in WRITE_EXTENSIONS:
        raise OutputError(f"unknown mesh output extension '{path.suffix}' for {path}",
                          hint=f"use one of {', '.join(WRITE_EXTENSIONS)}")
    trimesh = _trimesh()
    visual = None
    if mesh.uvs is not None:
        visual = trimesh.visual.TextureVisuals(uv=mesh.uvs)
    tm = trimesh.Trimesh(mesh.positions, mesh.faces, vertex_normals=mesh.normals,
                         visual=visual, process=False)
    if ext == ".obj":
        data = trimesh.exchange.obj.export_obj(tm, include_normals=mesh.normals is not None,
                                               include_texture=mesh.uvs is not None,
                                               write_texture=False, header=None,
                                               mtl_name=None).encode()
    else:
        data = tm.export(file_type=ext.lstrip("."))
        if isinstance(data, str):
            data = data.encode()
    from bakery.io.files import write_bytes_atomic

    write_bytes_atomic(path, data)
    return str(path)
