"""Meshes through trimesh: OBJ, PLY, glTF/GLB, STL, OFF in; OBJ, PLY, GLB out.

Conventions (docs/conventions.md sections 1 and 4):

* UVs have their origin bottom-left, v up (OBJ, Blender). trimesh already
  flips glTF's top-left texture coordinates on load and back on export
  (``uv[:, 1] = 1 - uv[:, 1]`` in its glTF code), so no flip happens here;
  a test checks it on a glTF written by hand.
* UV seams are kept: vertices are the file's unique (position, uv, normal)
  corners, never welded here. Code that needs a welded mesh (normals for
  displacement) welds by position itself; MikkTSpace welds by value itself.
* OBJ goes through bakery's own reader (:mod:`bakery.io.obj`), which keeps quads:
  ``Mesh.polygons`` are the faces tangent frames are computed on (quads whole,
  n-gons as a fan of triangles) and ``Mesh.faces`` the triangles rasterised (a quad
  0-1-2-3 as 0-1-2 and 0-2-3). Other formats go through trimesh (``process=False``)
  and are triangles. Files with no faces (empty, points or lines only) are refused.
* Parts (OBJ ``o``/``g``, glTF nodes) are kept apart in ``Mesh.parts``, each saying
  whether it has UVs and normals: a file where only some parts have UVs keeps them
  (the bake decides what happens to the others). Each triangle's material is kept by
  name (``Mesh.materials``, ``Mesh.triangle_material``): OBJ ``usemtl``, glTF a
  primitive's ``material`` (its name, else ``material <index>``); PLY, STL and OFF carry
  none. Scenes are flattened with their node transforms (normals through the inverse
  transpose).
* Normals are normalised; those that were not unit length are counted
  (``normals_renormalised``), NaN or zero ones dropped and recomputed (``normals_invalid``).
* Sizes are checked before the arrays are made (:func:`check_mesh_budget`): at most
  :func:`mesh_budget` vertices and as many triangles, and memory for them.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bakery.errors import InputError, OutputError, UsageError
from bakery.values import MESH_READ_EXTENSIONS as READ_EXTENSIONS
from bakery.values import MESH_WRITE_EXTENSIONS as WRITE_EXTENSIONS

#: Largest |UV| accepted (tiling layouts go beyond 1, texture layouts not this far).
MAX_UV = 1e6
#: Largest |position| accepted.
MAX_COORDINATE = 1e15
#: Most vertices, and most triangles (n-gons fanned), one mesh file may hold unless
#: ``BAKERY_MAX_MESH_ELEMENTS`` says otherwise; see :func:`mesh_budget`.
DEFAULT_MAX_MESH_ELEMENTS = 50_000_000
#: Bytes loading a mesh holds per vertex and per triangle at its peak (measured: 300 for
#: an OBJ of 0.5M vertices and 1M triangles), for the memory check.
LOAD_BYTES_PER_ELEMENT = 300


def mesh_budget() -> int:
    """Most vertices (and most triangles) read from one mesh file:
    ``BAKERY_MAX_MESH_ELEMENTS`` or :data:`DEFAULT_MAX_MESH_ELEMENTS`."""
    text = os.environ.get("BAKERY_MAX_MESH_ELEMENTS", "")
    try:
        value = int(text) if text else DEFAULT_MAX_MESH_ELEMENTS
    except ValueError:
        value = 0
    if value < 1:
        raise UsageError(f"BAKERY_MAX_MESH_ELEMENTS must be a whole number of at least 1, "
                         f"not '{text}'")
    return value


def check_mesh_budget(path, vertices: int, triangles: int, extra_bytes: int = 0) -> None:
    """Refuse, before its arrays are made, a mesh of more than :func:`mesh_budget` vertices
    or triangles, or one whose load (:data:`LOAD_BYTES_PER_ELEMENT` per element, plus
    ``extra_bytes`` of buffers) needs more memory than is available. :class:`InputError`
    naming ``path``."""
    from bakery.io.budget import available_memory

    budget = mesh_budget()
    for count, what in ((vertices, "vertices"), (triangles, "triangles")):
        if count > budget:
            raise InputError(f"{path} holds {count:,} {what}: beyond bakery's budget of "
                             f"{budget:,} per mesh",
                             hint="is the file right? To read it anyway, raise the budget "
                                  "with BAKERY_MAX_MESH_ELEMENTS=N")
    need = (vertices + triangles) * LOAD_BYTES_PER_ELEMENT + extra_bytes
    have = available_memory()
    if have is not None and need > have:
        raise InputError(f"{path} holds {vertices:,} vertices and {triangles:,} triangles: "
                         f"reading it needs about {need / 2**30:.1f} GiB, and "
                         f"{have / 2**30:.1f} GiB are available",
                         hint="free memory, or bake a smaller mesh")


@dataclass
class Part:
    """One part of a mesh file (an OBJ object or group, a glTF node)."""

    name: str
    has_uvs: bool
    has_normals: bool
    mesh_name: str = ""        # glTF: the node's mesh's name, which --part also matches


@dataclass
class Mesh:
    """A triangle mesh: float64 positions ``(V, 3)``, int64 faces ``(F, 3)``.

    ``uvs`` ``(V, 2)`` (v up) and ``normals`` ``(V, 3)`` (unit) are per
    vertex, vertices split at UV seams and hard edges; either may be None
    (``uvs`` rows of parts without UVs are 0). ``polygons`` ``(P, 4)`` (-1 in the
    fourth slot of a triangle) are the faces tangent frames see, and
    ``triangle_corners`` ``(F, 3)`` the polygon corner slot ``4 p + k`` of each
    triangle corner; None means the triangles are the polygons. ``triangle_part``
    ``(F,)`` indexes ``parts``. ``colours``: the file's vertex colours (PLY, glTF), linear.
    ``triangle_material`` ``(F,)`` int64 indexes ``materials`` (distinct names, in order of
    first use), -1 for a triangle the file gives no material; both None when no triangle
    has one.
    """

    positions: np.ndarray
    faces: np.ndarray
    uvs: np.ndarray | None = None
    normals: np.ndarray | None = None
    name: str = ""
    counts: dict = field(default_factory=dict)   # repairs made while loading, for the report
    polygons: np.ndarray | None = None
    triangle_corners: np.ndarray | None = None
    triangle_part: np.ndarray | None = None
    parts: list = field(default_factory=list)
    #: vertex colours ``(V, 3)`` float32, linear light (PLY's 8-bit colours and OBJ's
    #: ``v x y z r g b`` decoded from sRGB, glTF's COLOR_0 as stored: linear; the rows of parts without colours are 0,
    #: non-finite values are set to 0 and counted), None when the file has none;
    #: ``colour_source`` says what the file held
    colours: np.ndarray | None = None
    colour_source: str = ""
    materials: list | None = None
    triangle_material: np.ndarray | None = None

    @property
    def n_vertices(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_faces(self) -> int:
        return int(self.faces.shape[0])


def _trimesh():
    import trimesh  # heavy: imported only by mesh bakes

    return trimesh


def load_mesh(path: str | os.PathLike, uv_set: int = 0) -> Mesh:
    """Read a mesh file; :class:`InputError` for a missing, empty or non-triangle file.

    ``uv_set`` chooses the texture coordinates (glTF ``TEXCOORD_n``; OBJ, PLY, STL and
    OFF hold one set, 0)."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"no such file: {path}", hint="check the mesh path")
    if not path.is_file() or path.stat().st_size == 0:
        raise InputError(f"{path} is empty or not a file", hint="re-export the mesh")
    if path.suffix.lower() not in READ_EXTENSIONS:
        raise InputError(f"{path}: unknown mesh extension '{path.suffix}'",
                         hint=f"bakery reads {', '.join(READ_EXTENSIONS)}")
    suffix = path.suffix.lower()
    if suffix in (".glb", ".gltf"):
        return _load_gltf(path, uv_set)
    if uv_set != 0:
        raise InputError(f"{path} has one UV set; there is no UV set {uv_set}",
                         hint="only glTF files hold several UV sets (TEXCOORD_n)")
    if suffix == ".obj":
        return _load_obj(path)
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
                parts.append((geom, np.asarray(transform, np.float64), str(node)))
    elif isinstance(loaded, trimesh.Trimesh):
        parts = [(loaded, np.eye(4), path.stem)]
    else:
        parts = []
    parts = [(g, t, n) for g, t, n in parts if len(g.faces)]
    if not parts:
        raise InputError(f"{path} has no triangles (it is empty, or holds only points or lines)",
                         hint="bakery bakes onto triangle or polygon meshes")
    # trimesh has read the file by now; the check bounds what bakery makes of it
    check_mesh_budget(path, sum(len(g.vertices) for g, _, _ in parts),
                      sum(len(g.faces) for g, _, _ in parts))
    try:
        return _concatenate(parts, path.stem, path)
    except (ValueError, IndexError, TypeError, np.linalg.LinAlgError) as exc:
        raise InputError(f"cannot read {path} as a mesh: its data is damaged ({exc})",
                         hint="re-export the mesh") from None


def _concatenate(parts, name: str, path: Path) -> Mesh:
    """One mesh from (geometry, 4x4 node transform, name) triples; normals by the inverse
    transpose. Parts without UVs or normals are marked as such in ``Mesh.parts``."""
    positions, faces, uvs, normals, part_of, infos, missing = [], [], [], [], [], [], []
    offset = 0
    off_unit = 0          # the file's normals that are not unit length (before transforms)
    any_uv = any(_uv(g) is not None for g, _, _ in parts)
    any_n = any("vertex_normals" in g._cache for g, _, _ in parts)
    colours = [_vertex_colours(g) for g, _, _ in parts]
    any_c = any(c is not None for c in colours)
    for index, (g, t, part_name) in enumerate(parts):
        v = np.asarray(g.vertices, np.float64)
        identity = np.array_equal(t, np.eye(4))
        positions.append(v if identity else v @ t[:3, :3].T + t[:3, 3])  # keep file values exact
        f = np.asarray(g.faces, np.int64)
        if np.linalg.det(t[:3, :3]) < 0:
            f = f[:, ::-1]  # a mirroring node transform flips the winding
        faces.append(f + offset)
        part_of.append(np.full(len(f), index, np.int64))
        uv = _uv(g)
        if any_uv:
            uvs.append(uv[:, :2].astype(np.float64) if uv is not None else np.zeros((len(v), 2)))
        has_n = "vertex_normals" in g._cache
        if any_n:
            if has_n:
                n = np.asarray(g.vertex_normals, np.float64)
                raw = np.linalg.norm(n, axis=1)
                off_unit += int((np.isfinite(raw) & (raw > 1e-12)
                                 & (np.abs(raw - 1.0) > 1e-4)).sum())
                if not identity:
                    n = n @ np.linalg.inv(t[:3, :3])
            else:
                n = np.zeros((len(v), 3))       # filled in by _complete_normals
            normals.append(n)
            missing.append(np.full(len(v), not has_n))
        infos.append(Part(part_name, uv is not None, has_n))
        offset += len(v)
    mesh = Mesh(np.concatenate(positions), np.concatenate(faces),
                np.concatenate(uvs) if any_uv else None,
                np.concatenate(normals) if any_n else None, name,
                triangle_part=np.concatenate(part_of), parts=infos)
    if any_c:
        from bakery.ops.color import srgb_to_linear

        mesh.colours = np.concatenate([
            srgb_to_linear(c) if c is not None else np.zeros((len(g.vertices), 3), np.float32)
            for c, (g, _, _) in zip(colours, parts, strict=True)])
        mesh.colour_source = f"{path.suffix.lstrip('.').upper()} 8-bit, sRGB"
    _complete_normals(mesh, np.concatenate(missing) if any_n else None, off_unit)
    check_mesh(mesh, str(path))
    return mesh


def _vertex_colours(g) -> np.ndarray | None:
    """A trimesh geometry's per-vertex colours as sRGB-encoded float32 RGB in [0, 1] (its
    8-bit codes / 255), None when it has none (not face colours or a texture)."""
    visual = getattr(g, "visual", None)
    if visual is None or getattr(visual, "kind", None) != "vertex":
        return None
    c = np.asarray(visual.vertex_colors)
    if c.ndim != 2 or len(c) != len(g.vertices) or c.shape[1] < 3:
        return None
    return (c[:, :3].astype(np.float32) / np.float32(255.0)).astype(np.float32)


def _load_gltf(path: Path, uv_set: int) -> Mesh:
    """A glTF file through :func:`bakery.io.gltf.read_gltf`: one part per primitive."""
    from bakery.io.gltf import GltfError, read_gltf

    try:
        parts = read_gltf(path)
    except GltfError as exc:
        raise InputError(f"cannot read {path} as a mesh: {exc}",
                         hint=exc.hint or "is it a valid, complete glTF file?") from None
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as exc:
        raise InputError(f"cannot read {path} as a mesh: its glTF is damaged "
                         f"({type(exc).__name__}: {str(exc)[:200]})",
                         hint="re-export the mesh") from None
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}",
                         hint="check the mesh path and its permissions") from None
    parts = [p for p in parts if len(p.faces)]
    if not parts:
        raise InputError(f"{path} has no triangles (it is empty, or holds only points or lines)",
                         hint="bakery bakes onto triangle or polygon meshes")
    if uv_set and not any(uv_set in p.uvs for p in parts):
        sets = sorted({k for p in parts for k in p.uvs})
        raise InputError(f"{path} has no UV set {uv_set} (TEXCOORD_{uv_set})",
                         hint=f"its UV sets are: {', '.join(map(str, sets)) or 'none'}")
    offset = 0
    positions, faces, uvs, normals, part_of, infos, missing = [], [], [], [], [], [], []
    material_of, materials = [], {}
    any_uv = any(uv_set in p.uvs for p in parts)
    any_n = any(p.normals is not None for p in parts)
    for index, part in enumerate(parts):
        n_vert = len(part.positions)
        positions.append(part.positions)
        faces.append(part.faces + offset)
        part_of.append(np.full(len(part.faces), index, np.int64))
        material_of.append(np.full(len(part.faces), -1 if part.material is None else
                                   materials.setdefault(part.material, len(materials)),
                                   np.int64))
        if any_uv:
            uvs.append(part.uvs.get(uv_set, np.zeros((n_vert, 2))))
        if any_n:
            normals.append(part.normals if part.normals is not None else np.zeros((n_vert, 3)))
            missing.append(np.full(n_vert, part.normals is None))
        infos.append(Part(part.name, uv_set in part.uvs, part.normals is not None,
                          part.mesh_name))
        offset += n_vert
    mesh = Mesh(np.concatenate(positions), np.concatenate(faces),
                np.concatenate(uvs) if any_uv else None,
                np.concatenate(normals) if any_n else None, path.stem,
                triangle_part=np.concatenate(part_of), parts=infos)
    if materials:
        mesh.materials, mesh.triangle_material = list(materials), np.concatenate(material_of)
    if any(p.colours is not None for p in parts):
        colours = np.concatenate([p.colours if p.colours is not None else
                                  np.zeros((len(p.positions), 3)) for p in parts])
        bad = ~np.isfinite(colours)
        if bad.any():
            mesh.counts["colours_nonfinite_zeroed"] = int(bad.sum())
            colours[bad] = 0.0
        mesh.colours = colours.astype(np.float32)
        mesh.colour_source = "glTF COLOR_0, linear"
    _complete_normals(mesh, np.concatenate(missing) if any_n else None,
                      sum(p.normals_off_unit for p in parts))
    check_mesh(mesh, str(path))
    return mesh


def _load_obj(path: Path) -> Mesh:
    """An OBJ file through :func:`bakery.io.obj.read_obj`, quads kept."""
    from bakery.io.obj import ObjError, read_obj

    try:
        data = read_obj(path.read_bytes(),
                        lambda vertices, triangles: check_mesh_budget(path, vertices, triangles))
    except ObjError as exc:
        raise InputError(f"cannot read {path} as a mesh: {exc}",
                         hint="is it a valid, complete OBJ file?") from None
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror or exc}",
                         hint="check the mesh path and its permissions") from None
    sizes = data.sizes
    usable = sizes >= 3
    if not usable.any():
        raise InputError(f"{path} has no triangles (it is empty, or holds only points or lines)",
                         hint="bakery bakes onto triangle or polygon meshes")
    counts = {}
    if (~usable).any():
        counts["faces_skipped_fewer_than_3_corners"] = int((~usable).sum())
    # vertices: the file's distinct (position, uv, normal) corners, ordered by the file's
    # position index (a file without seams keeps its vertex order; unused ones are dropped)
    keys = data.corners
    unique, vertex_of_corner = _unique_rows(keys, (len(data.positions), len(data.uvs),
                                                   len(data.normals)))
    positions = data.positions[unique[:, 0]]
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    tri_face, tri_k, poly_rows, tri_slots = _triangulate(sizes, usable)
    corner = start[tri_face][:, None] + np.stack([np.zeros_like(tri_k), tri_k + 1, tri_k + 2], 1)
    faces = vertex_of_corner[corner]
    polygons = np.full((len(poly_rows), 4), -1, np.int64)
    face, step = poly_rows[:, 0], poly_rows[:, 1]
    whole = step < 0
    n_corner = np.where(whole & (sizes[face] == 4), 4, 3)
    for k in range(4):
        take = k < n_corner
        off = np.where(whole, k, np.where(k == 0, 0, step + k))
        polygons[take, k] = vertex_of_corner[start[face][take] + off[take]]
    face_part = data.face_part
    corner_part = np.repeat(face_part, sizes)
    infos = []
    for index, part_name in enumerate(data.part_names):
        mine = corner_part == index
        infos.append(Part(part_name or path.stem, bool(mine.any() and (keys[mine, 1] >= 0).all()),
                          bool(mine.any() and (keys[mine, 2] >= 0).all())))
    any_uv = any(p.has_uvs for p in infos)
    any_n = (unique[:, 2] >= 0).any()
    uvs = None
    if any_uv:
        uvs = np.where(unique[:, 1:2] >= 0, data.uvs[np.maximum(unique[:, 1], 0)], 0.0) \
            if len(data.uvs) else None
    normals = None
    if any_n:
        normals = data.normals[np.maximum(unique[:, 2], 0)]
    mesh = Mesh(positions, faces, uvs, normals, path.stem, counts, polygons, tri_slots,
                face_part[tri_face], infos)
    if data.material_names:
        # every triangle of a face (a quad's two, an n-gon's fan) takes the face's material
        mesh.materials = list(data.material_names)
        mesh.triangle_material = data.face_material[tri_face]
    if data.colours is not None:       # "v x y z r g b": sRGB-encoded, as MeshLab writes
        from bakery.ops.color import srgb_to_linear

        raw = data.colours[unique[:, 0]]
        bad = ~np.isfinite(raw)
        if bad.any():
            mesh.counts["colours_nonfinite_zeroed"] = int(bad.sum())
        mesh.colours = srgb_to_linear(np.where(bad, 0.0, raw))
        mesh.colour_source = "OBJ v x y z r g b, sRGB"
    _complete_normals(mesh, unique[:, 2] < 0)
    check_mesh(mesh, str(path))
    return mesh


def _unique_rows(keys: np.ndarray, sizes: tuple) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(keys, axis=0, return_inverse=True)`` for (C, 3) indices in [-1, size):
    one int64 key per row where the sizes allow (10x faster than sorting rows)."""
    a, b, c = (int(x) + 1 for x in sizes)
    if a * b * c < 2 ** 62:
        packed = ((keys[:, 0] + 1) * b + (keys[:, 1] + 1)) * c + (keys[:, 2] + 1)
        values, inverse = np.unique(packed, return_inverse=True)
        unique = np.stack([values // (b * c) - 1, (values // c) % b - 1, values % c - 1], 1)
        return unique, inverse.ravel()
    unique, inverse = np.unique(keys, axis=0, return_inverse=True)
    return unique, inverse.ravel()


def _triangulate(sizes: np.ndarray, usable: np.ndarray):
    """Triangles of faces of ``sizes`` corners (a fan 0-k-(k+1)), and MikkTSpace's faces.

    Returns per triangle its face and fan step ``k``; the polygon rows (face, -1 for a
    triangle or quad kept whole, else the fan step of an n-gon's triangle); and per
    triangle its polygon corner slots ``4 p + c``.
    """
    n_tri = np.where(usable, sizes - 2, 0)
    tri_face = np.repeat(np.arange(len(sizes)), n_tri)
    first_tri = np.concatenate([[0], np.cumsum(n_tri)[:-1]])
    tri_k = np.arange(len(tri_face)) - first_tri[tri_face]
    whole = sizes[tri_face] <= 4
    # one polygon per triangle or quad, one per fan triangle of an n-gon
    new_poly = ~whole | (tri_k == 0)
    tri_poly = np.cumsum(new_poly) - 1
    rows = np.flatnonzero(new_poly)
    poly_rows = np.stack([tri_face[rows], np.where(whole[rows], -1, tri_k[rows])], 1)
    base = 4 * tri_poly[:, None]
    quad_second = whole & (tri_k == 1)
    slots = np.where(quad_second[:, None], base + np.array([0, 2, 3]), base + np.arange(3))
    return tri_face, tri_k, poly_rows, slots


def _complete_normals(mesh: Mesh, missing, off_unit: int | None = None) -> None:
    """Normalise the file's normals, counting those that were not unit length
    (``normals_renormalised``); compute from the faces (angle-weighted) those the file
    does not give (``missing``: parts without normals, ``normals_computed``) and those
    that are NaN, infinite or zero (``normals_invalid``)."""
    if mesh.normals is None:
        return
    n = mesh.normals
    length = np.linalg.norm(n, axis=1)
    invalid = ~np.isfinite(length) | (length < 1e-12)
    redo = invalid | missing
    if invalid.any() and (invalid & ~missing).any():
        mesh.counts["normals_invalid"] = int((invalid & ~missing).sum())
    if missing.any():
        mesh.counts["normals_computed"] = int(missing.sum())
    if off_unit is None:    # counted on the file's values (a node transform scales normals)
        off_unit = int((~redo & (np.abs(length - 1.0) > 1e-4)).sum())
    if off_unit:
        mesh.counts["normals_renormalised"] = off_unit
    n[~redo] /= length[~redo, None]
    if redo.any():
        from bakery.ops.meshgeom import vertex_normals

        n[redo] = vertex_normals(mesh.positions, mesh.faces, weld=True)[redo]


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


def subset(mesh: Mesh, keep: np.ndarray) -> Mesh:
    """The triangles ``keep`` (a boolean mask) of ``mesh`` with the vertices they use and
    their polygons (a quad is kept when either half is); parts and materials keep their
    indices."""
    keep = np.asarray(keep, bool)
    faces = mesh.faces[keep]
    used = np.zeros(mesh.n_vertices, bool)
    used[faces.ravel()] = True
    new_index = np.cumsum(used) - 1
    polygons = corners = None
    if mesh.polygons is not None:
        poly_of = mesh.triangle_corners[:, 0] // 4
        keep_poly = np.zeros(len(mesh.polygons), bool)
        keep_poly[poly_of[keep]] = True
        poly_index = np.cumsum(keep_poly) - 1
        kept = mesh.polygons[keep_poly]
        polygons = np.where(kept >= 0, new_index[np.maximum(kept, 0)], -1)
        c = mesh.triangle_corners[keep]
        corners = 4 * poly_index[c // 4] + c % 4
    return Mesh(mesh.positions[used], new_index[faces],
                None if mesh.uvs is None else mesh.uvs[used],
                None if mesh.normals is None else mesh.normals[used], mesh.name,
                dict(mesh.counts), polygons, corners,
                None if mesh.triangle_part is None else mesh.triangle_part[keep],
                list(mesh.parts), None if mesh.colours is None else mesh.colours[used],
                mesh.colour_source,
                None if mesh.materials is None else list(mesh.materials),
                None if mesh.triangle_material is None else mesh.triangle_material[keep])


def combine(a: Mesh, b: Mesh) -> Mesh:
    """``a`` then ``b`` as one mesh (both with UVs; normals kept where both have them;
    materials by name: ``a``'s then those of ``b`` it lacks, -1 where a mesh has none)."""
    def polys(m):
        if m.polygons is not None:
            return m.polygons, m.triangle_corners
        from bakery.ops.tangents import as_polygons

        return as_polygons(m.faces), 4 * np.arange(m.n_faces)[:, None] + np.arange(3)

    pa, ca = polys(a)
    pb, cb = polys(b)
    off = a.n_vertices
    normals = (np.concatenate([a.normals, b.normals])
               if a.normals is not None and b.normals is not None else None)
    part = None
    if a.triangle_part is not None and b.triangle_part is not None:
        part = np.concatenate([a.triangle_part, b.triangle_part])
    materials = material = None
    if a.materials is not None or b.materials is not None:
        materials = list(a.materials or [])
        for name in b.materials or []:
            if name not in materials:
                materials.append(name)
        def mine(m):
            if m.materials is None:
                return np.full(m.n_faces, -1, np.int64)
            table = np.array([materials.index(n) for n in m.materials] + [-1], np.int64)
            return table[m.triangle_material]       # -1 picks the last entry: -1
        material = np.concatenate([mine(a), mine(b)])
    return Mesh(np.concatenate([a.positions, b.positions]),
                np.concatenate([a.faces, b.faces + off]),
                np.concatenate([a.uvs, b.uvs]), normals, a.name, {**b.counts, **a.counts},
                np.concatenate([pa, np.where(pb >= 0, pb + off, -1)]),
                np.concatenate([ca, cb + 4 * len(pa)]), part, list(a.parts),
                materials=materials, triangle_material=material)


def select_parts(mesh: Mesh, pattern: str, source: str) -> Mesh:
    """The parts whose name (or glTF mesh name) matches ``pattern`` (a glob: ``wheel*``);
    :class:`InputError` naming the parts the file has when none does."""
    from fnmatch import fnmatchcase

    names = [p.name + (f" (mesh {p.mesh_name})" if p.mesh_name and p.mesh_name != p.name
                       else "") for p in mesh.parts]
    chosen = np.array([fnmatchcase(p.name, pattern) or bool(p.mesh_name) and
                       fnmatchcase(p.mesh_name, pattern) for p in mesh.parts], bool)
    if not chosen.any():
        raise InputError(f"{source} has no part named '{pattern}'",
                         hint=f"its parts are: {', '.join(names) or '(none)'}")
    return subset(mesh, chosen[mesh.triangle_part])
