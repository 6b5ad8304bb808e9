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
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bakery.errors import InputError, OutputError
from bakery.values import MESH_READ_EXTENSIONS as READ_EXTENSIONS
from bakery.values import MESH_WRITE_EXTENSIONS as WRITE_EXTENSIONS

#: Largest |UV| accepted (tiling layouts go beyond 1, texture layouts not this far).
MAX_UV = 1e6
#: Largest |position| accepted.
MAX_COORDINATE = 1e15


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
    counts: dict = field(default_factory=dict)   # repairs made while loading, for the report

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
    except ImportError:   # trimesh guesses text encodings with an optional package
        raise InputError(f"cannot read {path} as a mesh: it is not valid text for its format",
                         hint="is it a valid, complete mesh file?") from None
    except Exception as exc:  # noqa: BLE001 -- trimesh raises many kinds on damaged files
        raise InputError(f"cannot read {path} as a mesh: {' '.join(str(exc).split())[:300]}",
                         hint="is it a valid, complete mesh file?") from None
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
    try:
        return _concatenate(parts, path.stem, path)
    except (ValueError, IndexError, TypeError, np.linalg.LinAlgError) as exc:
        raise InputError(f"cannot read {path} as a mesh: its data is damaged ({exc})",
                         hint="re-export the mesh") from None


def _concatenate(parts, name: str, path: Path) -> Mesh:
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
    check_mesh(mesh, str(path))
    return mesh


def check_mesh(mesh: Mesh, name: str) -> None:
    """Validate what native loops will index: faces in range, finite bounded positions and UVs.

    Normals that are not finite or have no length are dropped (the bake recomputes them),
    counted in ``mesh.counts``. Raises :class:`InputError` naming ``name``.
    """
    v = mesh.n_vertices
    f = mesh.faces
    if f.ndim != 2 or f.shape[1] != 3:
        raise InputError(f"{name}: faces have shape {f.shape}, not (F, 3)",
                         hint="the file is damaged; re-export it")
    if f.size and (f.min() < 0 or f.max() >= v):
        raise InputError(f"{name}: faces refer to vertex {int(f.max() if f.max() >= v else f.min())}"
                         f" of {v}: the file is damaged or inconsistent",
                         hint="re-export the mesh")
    if not np.isfinite(mesh.positions).all():
        raise InputError(f"{name}: the mesh has NaN or infinite vertex positions",
                         hint="repair the mesh in its authoring tool")
    if np.abs(mesh.positions).max(initial=0.0) > MAX_COORDINATE:
        raise InputError(f"{name}: vertex positions reach {np.abs(mesh.positions).max():.3g}",
                         hint=f"bakery takes positions up to {MAX_COORDINATE:g}; rescale it")
    if mesh.uvs is not None:
        if not np.isfinite(mesh.uvs).all():
            mesh.uvs = None
            mesh.counts["uv_sets_dropped_nonfinite"] = 1
        elif np.abs(mesh.uvs).max(initial=0.0) > MAX_UV:
            raise InputError(f"{name}: texture coordinates reach {np.abs(mesh.uvs).max():.3g}",
                             hint=f"UVs beyond +-{MAX_UV:g} are not a texture layout; "
                                  "fix the UVs or unwrap the mesh")
    if mesh.normals is not None:
        length = np.linalg.norm(mesh.normals, axis=1)
        bad = ~np.isfinite(length) | (length < 1e-12)
        if bad.any():
            mesh.counts["normals_invalid"] = int(bad.sum())
            mesh.normals = None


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
