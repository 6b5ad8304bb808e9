"""glTF 2.0: bakery's reader (parts and every UV set) and a GLB writer with tangents.

Reading (``.glb`` and ``.gltf`` with embedded or side-by-side buffers): the default
scene's node tree with each node's ``matrix`` or translation/rotation/scale, every
triangle primitive (modes 4, 5, 6; points and lines are skipped) as one part named after
its node (else its mesh) with its ``material``'s name (``material <index>`` when unnamed;
none when the primitive names no material), ``POSITION``, ``NORMAL``, ``TEXCOORD_n`` and
``COLOR_0`` (its RGB, linear as glTF defines it; VEC3 or VEC4) accessors of any component
type (normalised integers included), strided views and sparse accessors. UVs are flipped
to bakery's bottom-left origin (``v = 1 - v_gltf``). Files that need an extension bakery
does not decode (Draco, meshopt) are refused by name. Every field a part uses is checked
before any data is read (:meth:`_Reader.layout`), the sizes against the mesh budget;
buffers come from data: URIs, the GLB's binary chunk or regular files inside the glTF's
folder (:func:`buffer_path`).

Writing (trimesh writes no TANGENT): one mesh, one node, one triangle primitive:
``POSITION``, ``NORMAL``, ``TEXCOORD_0`` (v flipped back), ``TANGENT`` (vec4, w = +1 or
-1) and ``uint32`` indices. Positions keep the mesh file's axes (no Y-up conversion). The
file is written atomically (:func:`bakery.io.files.write_bytes_atomic`) and is the same
bytes for the same mesh.
"""

from __future__ import annotations

import base64
import binascii
import json
import math
import os
import re
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

_FLOAT, _UINT = 5126, 5125
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def glb_bytes(*, positions, normals, uvs, tangents, signs, faces, name: str = "mesh") -> bytes:
    """The GLB file's bytes (see the module docstring)."""
    uv = np.asarray(uvs, np.float32).copy()
    uv[:, 1] = 1.0 - uv[:, 1]
    tangent4 = np.concatenate([np.asarray(tangents, np.float32),
                               np.where(np.asarray(signs) < 0, -1.0, 1.0)
                               .astype(np.float32)[:, None]], axis=1)
    arrays = [("POSITION", np.asarray(positions, np.float32), "VEC3", _ARRAY_BUFFER),
              ("NORMAL", np.asarray(normals, np.float32), "VEC3", _ARRAY_BUFFER),
              ("TEXCOORD_0", uv, "VEC2", _ARRAY_BUFFER),
              ("TANGENT", tangent4, "VEC4", _ARRAY_BUFFER),
              ("indices", np.asarray(faces, np.uint32).reshape(-1), "SCALAR",
               _ELEMENT_ARRAY_BUFFER)]
    blob = bytearray()
    views, accessors, attributes = [], [], {}
    for index, (key, data, kind, target) in enumerate(arrays):
        data = np.ascontiguousarray(data)
        while len(blob) % 4:
            blob.append(0)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": data.nbytes,
                      "target": target})
        blob += data.tobytes()
        acc = {"bufferView": index, "componentType": _UINT if key == "indices" else _FLOAT,
               "count": len(data), "type": kind}
        if key == "POSITION":
            acc["min"] = [float(x) for x in data.min(axis=0)]
            acc["max"] = [float(x) for x in data.max(axis=0)]
        accessors.append(acc)
        if key != "indices":
            attributes[key] = index
    while len(blob) % 4:
        blob.append(0)
    doc = {"asset": {"version": "2.0", "generator": "bakery"},
           "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": name}],
           "meshes": [{"name": name, "primitives": [
               {"attributes": attributes, "indices": len(arrays) - 1, "mode": 4}]}],
           "buffers": [{"byteLength": len(blob)}], "bufferViews": views,
           "accessors": accessors}
    text = json.dumps(doc, separators=(",", ":"), sort_keys=True).encode()
    text += b" " * (-len(text) % 4)
    total = 12 + 8 + len(text) + 8 + len(blob)
    return (struct.pack("<III", 0x46546C67, 2, total)
            + struct.pack("<II", len(text), 0x4E4F534A) + text
            + struct.pack("<II", len(blob), 0x004E4942) + bytes(blob))


def write_tangent_glb(path, **mesh) -> str:
    """Write :func:`glb_bytes` to ``path`` atomically; returns the path."""
    from bakery.io.files import write_bytes_atomic

    write_bytes_atomic(Path(path), glb_bytes(**mesh))
    return str(path)


# ----------------------------------------------------------------------------- reading

#: Largest JSON text read (a ``.gltf`` file, a GLB's JSON chunk), bytes; keep big buffers
#: in a ``.bin`` file or a GLB's binary chunk.
MAX_JSON_BYTES = 256 << 20
#: Deepest nesting of JSON arrays and objects (glTF's own objects nest about 6 deep).
MAX_JSON_DEPTH = 64
#: Environment variable naming folders (``os.pathsep``-separated) outside the glTF's own
#: folder that its buffer files may be read from.
ALLOW_OUTSIDE_ENV = "BAKERY_GLTF_ALLOW_OUTSIDE"


class GltfError(ValueError):
    """The file is not glTF bakery can read (the message says what; ``hint`` what to do,
    when it is not re-exporting the file)."""

    def __init__(self, message: str, hint: str | None = None):
        super().__init__(message)
        self.hint = hint


@dataclass
class GltfPart:
    """One triangle primitive, in world space."""

    name: str
    positions: np.ndarray            # (V, 3) float64
    faces: np.ndarray                # (F, 3) int64
    normals: np.ndarray | None
    uvs: dict                        # UV set index -> (V, 2) float64, v up
    normals_off_unit: int = 0        # the file's normals that are not unit length
    tangents: np.ndarray | None = None   # (V, 4) TANGENT as stored (w the sign)
    mesh_name: str = ""              # the glTF mesh's own name (a part answers to both)
    colours: np.ndarray | None = None    # (V, 3) COLOR_0's RGB as stored (linear), float64
    material: str | None = None      # its material's name ("material <index>" when unnamed)


_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
               5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_DECODED = {"KHR_materials_", "KHR_texture_transform", "KHR_lights_punctual"}
_INTEGERS = (5120, 5121, 5122, 5123)
# per attribute: its element type, the component types allowed plain and those allowed
# only normalised (glTF 2.0 section 3.7.2.1 with KHR_mesh_quantization's additions)
_ROLES = {"POSITION": ("VEC3", (5126, *_INTEGERS), ()),
          "NORMAL": ("VEC3", (5126,), (5120, 5122)),
          "TANGENT": ("VEC4", (5126,), (5120, 5122)),
          "TEXCOORD": ("VEC2", (5126, *_INTEGERS), ()),
          "COLOR_VEC3": ("VEC3", (5126,), (5121, 5123)),
          "COLOR_VEC4": ("VEC4", (5126,), (5121, 5123)),
          "indices": ("SCALAR", (5121, 5123, 5125), ())}
_TEXCOORD = re.compile(r"TEXCOORD_(\d{1,3})")
_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.\-]*:")


def _show(value) -> str:
    """A JSON value for a message: short, whatever it is."""
    if isinstance(value, list):
        return "a list"
    if isinstance(value, dict):
        return "an object"
    text = json.dumps(value) if isinstance(value, str) else repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _int(value, what: str, minimum: int = 0, maximum: int | None = None) -> int:
    """``value`` as a whole number in [minimum, maximum]; :class:`GltfError` naming
    ``what`` for anything else (a string, 1.5, 1e400, a negative size)."""
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int):
        raise GltfError(f"{what} is {_show(value)}, not a whole number")
    if value < minimum or (maximum is not None and value > maximum):
        bound = f"from {minimum} to {maximum}" if maximum is not None else f"at least {minimum}"
        raise GltfError(f"{what} is {_show(value)}; it must be {bound}")
    return value


def _vector(value, n: int, what: str) -> np.ndarray:
    """``n`` finite numbers (a node's matrix, rotation, scale, translation)."""
    if (not isinstance(value, list) or len(value) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value)):
        raise GltfError(f"{what} is {_show(value)}, not a list of {n} numbers")
    out = np.asarray(value, np.float64)
    if not np.isfinite(out).all():
        raise GltfError(f"{what} holds a number that is not finite")
    return out


def _parse_json(text: bytes) -> dict:
    """The glTF JSON, at most :data:`MAX_JSON_BYTES` long and :data:`MAX_JSON_DEPTH` deep."""
    if len(text) > MAX_JSON_BYTES:
        raise GltfError(f"its JSON is {len(text):,} bytes; bakery reads glTF JSON up to "
                        f"{MAX_JSON_BYTES >> 20} MiB",
                        hint="keep large buffers in a .bin file beside it, or export a GLB")
    try:
        doc = json.loads(text)
    except RecursionError:
        doc = None
    except (ValueError, UnicodeDecodeError) as exc:
        raise GltfError(f"its JSON is not valid ({str(exc)[:200]})") from None
    if doc is None or _depth(doc) > MAX_JSON_DEPTH:
        raise GltfError(f"its JSON nests deeper than {MAX_JSON_DEPTH} levels")
    if not isinstance(doc, dict):
        raise GltfError("its JSON is not a glTF document (an object)")
    return doc


def _depth(doc) -> int:
    """Nesting depth of a parsed JSON value, without recursion (stops past the limit)."""
    deepest = 0
    stack = [(doc, 1)]
    while stack:
        value, level = stack.pop()
        if isinstance(value, dict):
            value = list(value.values())
        elif not isinstance(value, list):
            continue
        deepest = max(deepest, level)
        if deepest > MAX_JSON_DEPTH:
            return deepest
        stack.extend((v, level + 1) for v in value if isinstance(v, (list, dict)))
    return deepest


def _split_glb(data: bytes) -> tuple[bytes, bytes | None]:
    """The JSON chunk and the binary chunk (None when absent) of a GLB."""
    if len(data) < 20:
        raise GltfError("the GLB header is truncated")
    version, total = struct.unpack("<II", data[4:12])
    if version != 2:
        raise GltfError(f"GLB version {version}; bakery reads glTF 2.0")
    if total > len(data):
        raise GltfError(f"the GLB is truncated: its header says {total} bytes, the file "
                        f"has {len(data)}")
    length, kind = struct.unpack("<II", data[12:20])
    if kind != 0x4E4F534A or 20 + length > len(data):
        raise GltfError("the GLB JSON chunk is missing or truncated")
    text = data[20:20 + length]
    binary = None
    rest = 20 + length
    if rest + 8 <= len(data):
        blen, bkind = struct.unpack("<II", data[rest:rest + 8])
        if bkind == 0x004E4942:
            binary = data[rest + 8:rest + 8 + blen]
            if len(binary) < blen:
                raise GltfError("the GLB binary chunk is truncated")
    return text, binary


def read_gltf(path: Path) -> list[GltfPart]:
    """The triangle primitives of a glTF file; :class:`GltfError` for what it cannot read.

    Every index, count, offset, stride and type the parts use is checked before any data
    is read, the sizes against the mesh budget
    (:func:`bakery.io.meshes.check_mesh_budget`); buffers are read only from data: URIs,
    the GLB's binary chunk and regular files inside the glTF's folder (or a folder named
    in ``BAKERY_GLTF_ALLOW_OUTSIDE``)."""
    from bakery.io.meshes import check_mesh_budget

    path = Path(path)
    data = path.read_bytes()
    text, binary = _split_glb(data) if data[:4] == b"glTF" else (data, None)
    doc = _parse_json(text)
    required = doc.get("extensionsRequired", [])
    if not isinstance(required, list):
        raise GltfError("extensionsRequired is not a list")
    required = [e for e in required if not any(str(e).startswith(k) for k in _DECODED)]
    if required:
        raise GltfError(f"it needs the extension(s) {', '.join(map(str, required))}, which "
                        "bakery does not decode")
    reader = _Reader(doc, path, binary)
    plan = reader.plan()
    vertices = sum(p["vertices"] for p in plan)
    triangles = sum(p["triangles"] for p in plan)
    check_mesh_budget(path, vertices, triangles, reader.buffer_bytes(plan))
    parts = []
    for item in plan:
        part = reader.primitive(item)
        part.mesh_name = item["mesh_name"]
        part.material = item["material"]
        parts.append(part)
    return parts


def read_tangents(path: Path) -> np.ndarray | None:
    """The ``TANGENT`` attributes of a glTF file's parts, in part order (local space, as
    stored), or None when a part has none."""
    parts = [p for p in read_gltf(Path(path)) if len(p.faces)]
    if not parts or any(p.tangents is None for p in parts):
        return None
    return np.concatenate([p.tangents for p in parts])


def _local(node: dict, where: str) -> np.ndarray:
    """A node's local transform: its column-major ``matrix``, or T * R * S."""
    if "matrix" in node:
        return _vector(node["matrix"], 16, f"{where}: matrix").reshape(4, 4).T
    m = np.eye(4)
    x, y, z, w = _vector(node.get("rotation", [0, 0, 0, 1]), 4, f"{where}: rotation")
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m[:3, :3] = r * _vector(node.get("scale", [1, 1, 1]), 3, f"{where}: scale")[None, :]
    m[:3, 3] = _vector(node.get("translation", [0, 0, 0]), 3, f"{where}: translation")
    return m


def _allowed_folders() -> list[Path]:
    text = os.environ.get(ALLOW_OUTSIDE_ENV, "")
    return [Path(os.path.realpath(d)) for d in text.split(os.pathsep) if d]


def buffer_path(gltf: Path, uri: str, what: str = "a buffer") -> Path:
    """The file a buffer ``uri`` of the glTF ``gltf`` names (relative, percent-decoded).

    :class:`GltfError` for a URI with a scheme (``http:``, ``file:``), an absolute path, or
    a path whose real location (links followed) leaves the glTF's folder, unless it lies
    in a folder named in ``BAKERY_GLTF_ALLOW_OUTSIDE``."""
    from urllib.parse import unquote

    hint = (f"keep the buffer files in the glTF's folder, or name their folder in "
            f"{ALLOW_OUTSIDE_ENV}=DIR to read them from there")
    if _SCHEME.match(uri) or uri.startswith("//"):
        raise GltfError(f"{what} has the URI {_show(uri)}: bakery reads buffers from "
                        "data: URIs and files beside the glTF", hint=hint)
    rel = unquote(uri)
    if "\0" in rel:
        raise GltfError(f"{what} has a URI with a NUL byte")
    absolute = os.path.isabs(rel)
    side = Path(rel) if absolute else gltf.parent / rel
    real = Path(os.path.realpath(side))
    roots = _allowed_folders() + ([] if absolute else [Path(os.path.realpath(gltf.parent))])
    if not any(real == r or r in real.parents for r in roots):
        where = "an absolute path" if absolute else "a path outside the glTF's folder"
        raise GltfError(f"{what} has the URI {_show(uri)}, {where} ({real})", hint=hint)
    return side


def companion_files(path: Path) -> list[Path]:
    """The files a ``.gltf`` reads beside itself: its external buffers (relative URIs, as
    the reader resolves them), so that they count as inputs too (content keys, depfiles,
    shipping to Dask workers). Empty for anything else, and for a file that is not JSON
    (the reader says what is wrong with it); URIs the reader refuses are left out."""
    path = Path(path)
    if path.suffix.lower() != ".gltf":
        return []
    try:
        doc = _parse_json(path.read_bytes())
    except (OSError, GltfError):
        return []
    buffers = doc.get("buffers", [])
    out = []
    for info in buffers if isinstance(buffers, list) else []:
        uri = info.get("uri") if isinstance(info, dict) else None
        if isinstance(uri, str) and uri and not uri.startswith("data:"):
            try:
                out.append(buffer_path(path, uri))
            except GltfError:
                continue
    return sorted(set(out))


@dataclass
class _Layout:
    """Where an accessor's elements are, checked against the JSON's sizes."""

    index: int
    dtype: type
    width: int
    count: int
    normalized: bool
    buffer: int | None = None        # None: all zeros (no bufferView)
    start: int = 0                   # byte offset of the first element in the buffer
    stride: int = 0
    sparse: tuple | None = None      # (n, indices layout, values layout)


class _Reader:
    def __init__(self, doc: dict, path: Path, binary: bytes | None):
        self.doc, self.path, self.binary = doc, path, binary
        self.buffers: dict = {}

    # ------------------------------------------------------------------ structure

    def item(self, kind: str, index, where: str) -> tuple[int, dict]:
        """``doc[kind][index]`` with ``index`` checked (a JSON list index, no negatives)."""
        seq = self.doc.get(kind, [])
        if not isinstance(seq, list):
            raise GltfError(f"{kind} is not a list")
        i = _int(index, where)
        if i >= len(seq):
            raise GltfError(f"{where} is {i}, and the file has {len(seq)} {kind}")
        if not isinstance(seq[i], dict):
            raise GltfError(f"{kind[:-1]} {i} is not a JSON object")
        return i, seq[i]

    def plan(self) -> list[dict]:
        """The triangle primitives of the default scene's node tree, each with its world
        transform, name and accessor layouts, checked; nothing is read yet."""
        doc = self.doc
        scenes = doc.get("scenes") or []
        if not isinstance(scenes, list):
            raise GltfError("scenes is not a list")
        if scenes:
            _, scene = self.item("scenes", doc.get("scene", 0), "scene")
            roots = scene.get("nodes", [])
        else:             # no scene: every node that is no node's child
            nodes = doc.get("nodes", [])
            nodes = nodes if isinstance(nodes, list) else []
            children = {c for n in nodes if isinstance(n, dict)
                        for c in (n.get("children") if isinstance(n.get("children"), list)
                                  else []) if isinstance(c, int)}
            roots = [i for i in range(len(nodes)) if i not in children]
        if not isinstance(roots, list):
            raise GltfError("a scene's nodes is not a list")
        stack = [(n, np.eye(4), "a scene's node") for n in reversed(roots)]
        seen: set = set()
        plan = []
        while stack:
            ref, parent, where = stack.pop()
            index, node = self.item("nodes", ref, where)
            if index in seen:
                raise GltfError(f"node {index} is its own ancestor, or has two parents")
            seen.add(index)
            world = parent @ _local(node, f"node {index}")
            if "mesh" in node:
                _, mesh = self.item("meshes", node["mesh"], f"node {index}: mesh")
                name = str(node.get("name") or mesh.get("name") or f"node {index}")
                prims = mesh.get("primitives", [])
                if not isinstance(prims, list):
                    raise GltfError(f"node {index}: its mesh's primitives is not a list")
                chosen = []
                for k, prim in enumerate(prims):
                    if not isinstance(prim, dict):
                        raise GltfError(f"node {index}: primitive {k} is not a JSON object")
                    mode = _int(prim.get("mode", 4), f"node {index}: primitive {k}: mode",
                                0, 6)
                    if mode in (4, 5, 6):
                        chosen.append((prim, mode))
                for k, (prim, mode) in enumerate(chosen):
                    part_name = name if len(chosen) == 1 else f"{name}.{k}"
                    plan.append(self.part_plan(prim, mode, world, part_name,
                                               str(mesh.get("name") or "")))
            children = node.get("children", [])
            if not isinstance(children, list):
                raise GltfError(f"node {index}: children is not a list")
            stack.extend((c, world, f"node {index}: a child") for c in reversed(children))
        return plan

    def part_plan(self, prim: dict, mode: int, world, name: str, mesh_name: str) -> dict:
        attrs = prim.get("attributes", {})
        if not isinstance(attrs, dict):
            raise GltfError(f"part {name}: attributes is not a JSON object")
        if "POSITION" not in attrs:
            raise GltfError(f"part {name} has no POSITION")
        layouts = {"POSITION": self.layout(attrs["POSITION"], "POSITION", name)}
        n_vert = layouts["POSITION"].count
        for key, ref in attrs.items():
            role = "TEXCOORD" if _TEXCOORD.fullmatch(key) else key
            if key == "COLOR_0":          # VEC3 or VEC4 (its alpha is not read)
                _, acc = self.item("accessors", ref, f"part {name}: COLOR_0")
                role = "COLOR_VEC4" if acc.get("type") == "VEC4" else "COLOR_VEC3"
            if key != "POSITION" and role in ("NORMAL", "TANGENT", "TEXCOORD", "COLOR_VEC3",
                                              "COLOR_VEC4"):
                layouts[key] = self.layout(ref, role, name)
                if layouts[key].count != n_vert:
                    raise GltfError(f"part {name}: {key} has {layouts[key].count} entries "
                                    f"for {n_vert} vertices")
        n_idx = n_vert
        if "indices" in prim:
            layouts["indices"] = self.layout(prim["indices"], "indices", name)
            n_idx = layouts["indices"].count
        triangles = n_idx // 3 if mode == 4 else max(n_idx - 2, 0)
        material = None
        if "material" in prim:
            index, mat = self.item("materials", prim["material"], f"part {name}: material")
            material = str(mat.get("name") or f"material {index}")
        return {"name": name, "mesh_name": mesh_name, "mode": mode, "world": world,
                "layouts": layouts, "vertices": n_vert, "triangles": triangles,
                "material": material}

    def layout(self, ref, role: str, part: str) -> _Layout:
        """Accessor ``ref`` as used for ``role``, every field checked (glTF 2.0 section
        3.6: types, a bufferView's offset, length and stride, the accessor inside its view
        and aligned to its component size, sparse indices and values inside theirs)."""
        index, acc = self.item("accessors", ref, f"part {part}: {role}")
        where = f"accessor {index} ({role} of part {part})"
        kind, plain, normalised_only = _ROLES[role]
        component = acc.get("componentType")
        normalized = acc.get("normalized", False)
        if not isinstance(normalized, bool):
            raise GltfError(f"{where}: normalized is {_show(normalized)}, not true or false")
        if acc.get("type") != kind:
            raise GltfError(f"{where} is of type {_show(acc.get('type'))}; glTF's {role} is "
                            f"{kind}")
        if component in normalised_only and not normalized:
            raise GltfError(f"{where}: component type {component} must be normalized for "
                            f"{role}")
        if component not in plain + normalised_only or (normalized and component in
                                                        (5125, 5126)):
            raise GltfError(f"{where}: component type {_show(component)}"
                            f"{' normalized' if normalized else ''} is not one glTF allows "
                            f"for {role}")
        if role == "indices" and normalized:
            raise GltfError(f"{where}: indices cannot be normalized")
        dtype = _COMPONENTS[component]
        item = np.dtype(dtype).itemsize
        width = _WIDTH[kind]
        count = _int(acc.get("count"), f"{where}: count")
        out = _Layout(index, dtype, width, count, normalized)
        if "bufferView" in acc:
            offset = _int(acc.get("byteOffset", 0), f"{where}: byteOffset")
            out.buffer, out.start, out.stride = self.place(
                acc["bufferView"], offset, count, item, width, where, strided=True)
        elif "byteOffset" in acc:
            raise GltfError(f"{where} has a byteOffset and no bufferView")
        if "sparse" in acc:
            out.sparse = self.sparse(acc["sparse"], count, dtype, width, where)
        return out

    def place(self, ref, offset: int, count: int, item: int, width: int, where: str,
              strided: bool) -> tuple[int, int, int]:
        """The buffer, first byte and stride of ``count`` elements of ``width`` components
        of ``item`` bytes at ``offset`` into bufferView ``ref``, checked to fit."""
        v, view = self.item("bufferViews", ref, f"{where}: bufferView")
        vwhere = f"bufferView {v}"
        b, buf = self.item("buffers", view.get("buffer"), f"{vwhere}: buffer")
        blen = _int(buf.get("byteLength"), f"buffer {b}: byteLength", 1)
        voff = _int(view.get("byteOffset", 0), f"{vwhere}: byteOffset")
        vlen = _int(view.get("byteLength"), f"{vwhere}: byteLength", 1)
        if voff + vlen > blen:
            raise GltfError(f"{vwhere} ends at byte {voff + vlen}, beyond its buffer {b} of "
                            f"{blen} bytes")
        element = item * width
        stride = element
        if strided and "byteStride" in view:
            stride = _int(view["byteStride"], f"{vwhere}: byteStride", 4, 252)
            if stride % 4:
                raise GltfError(f"{vwhere}: byteStride {stride} is not a multiple of 4")
            if stride < element:
                raise GltfError(f"{vwhere}: byteStride {stride} is smaller than the "
                                f"{element}-byte elements of {where}")
        if offset % item or (voff + offset) % item:
            raise GltfError(f"{where} starts at byte {voff + offset} of its buffer, not a "
                            f"multiple of its {item}-byte components")
        end = offset + stride * (count - 1) + element if count else offset
        if end > vlen:
            raise GltfError(f"{where}: {count} elements from byte {offset} need "
                            f"{end} bytes of {vwhere}, which has {vlen}")
        return b, voff + offset, stride

    def sparse(self, spec, count: int, dtype, width: int, where: str) -> tuple:
        swhere = f"{where}: sparse"
        if not isinstance(spec, dict):
            raise GltfError(f"{swhere} is not a JSON object")
        n = _int(spec.get("count"), f"{swhere}: count", 1, count)
        indices, values = spec.get("indices"), spec.get("values")
        if not isinstance(indices, dict) or not isinstance(values, dict):
            raise GltfError(f"{swhere} needs indices and values objects")
        itype = indices.get("componentType")
        if itype not in (5121, 5123, 5125):
            raise GltfError(f"{swhere}: indices componentType is {_show(itype)}, not 5121, "
                            "5123 or 5125")
        idtype = _COMPONENTS[itype]
        ioff = _int(indices.get("byteOffset", 0), f"{swhere}: indices byteOffset")
        ib, istart, _ = self.place(indices.get("bufferView"), ioff, n,
                                   np.dtype(idtype).itemsize, 1, f"{swhere} indices", False)
        voff = _int(values.get("byteOffset", 0), f"{swhere}: values byteOffset")
        vb, vstart, _ = self.place(values.get("bufferView"), voff, n,
                                   np.dtype(dtype).itemsize, width, f"{swhere} values", False)
        return n, (ib, istart, idtype), (vb, vstart)

    def buffer_bytes(self, plan: list) -> int:
        """Bytes of the buffers ``plan`` reads from files and data: URIs (the GLB's binary
        chunk is in memory already)."""
        used = set()
        for item in plan:
            for lay in item["layouts"].values():
                used.update(b for b in (lay.buffer, *(() if lay.sparse is None else
                                        (lay.sparse[1][0], lay.sparse[2][0])))
                            if b is not None)
        total = 0
        for b in used:
            info = self.doc["buffers"][b]
            if info.get("uri") is not None:
                total += _int(info.get("byteLength"), f"buffer {b}: byteLength", 1)
        return total

    # ------------------------------------------------------------------ data

    def buffer(self, index: int) -> bytes:
        """Buffer ``index``'s first ``byteLength`` bytes (checked to be there)."""
        if index not in self.buffers:
            info = self.doc["buffers"][index]
            length = _int(info.get("byteLength"), f"buffer {index}: byteLength", 1)
            uri = info.get("uri")
            if uri is None:
                if self.binary is None:
                    raise GltfError(f"buffer {index} has no data (no URI, and no GLB binary "
                                    "chunk)")
                data = self.binary
            elif not isinstance(uri, str):
                raise GltfError(f"buffer {index}: its uri is {_show(uri)}, not a string")
            elif uri.startswith("data:"):
                head, comma, body = uri.partition(",")
                if not comma or not head.endswith(";base64"):
                    raise GltfError(f"buffer {index}: its data: URI is not base64")
                try:
                    data = base64.b64decode(body, validate=True)
                except (ValueError, binascii.Error):
                    raise GltfError(f"buffer {index}: its data: URI is not valid "
                                    "base64") from None
            else:
                data = self._file(index, buffer_path(self.path, uri, f"buffer {index}"),
                                  length)
            if len(data) < length:
                raise GltfError(f"buffer {index} holds {len(data)} bytes, and says "
                                f"{length}")
            self.buffers[index] = memoryview(data)[:length]
        return self.buffers[index]

    @staticmethod
    def _file(index: int, side: Path, length: int) -> bytes:
        """``length`` bytes of the regular file ``side`` (a FIFO, a device or a folder is
        refused before anything is read)."""
        import stat

        flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
        try:
            fd = os.open(side, flags)
        except OSError as exc:
            raise GltfError(f"its buffer file {side} cannot be read "
                            f"({exc.strerror or exc})") from None
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode):
                raise GltfError(f"buffer {index}: {side} is not a regular file (a FIFO, a "
                                "device or a folder)")
            if info.st_size < length:
                raise GltfError(f"buffer {index}: {side} holds {info.st_size} bytes, and the "
                                f"buffer says {length}")
            with os.fdopen(fd, "rb", closefd=False) as f:
                return f.read(length)
        finally:
            os.close(fd)

    def accessor(self, lay: _Layout) -> np.ndarray:
        """The accessor's elements ``(count, width)``: float64 for float and normalised
        components (normalised per glTF 2.0 section 3.11), else their integer type."""
        count, width = lay.count, lay.width
        element = np.dtype(lay.dtype).itemsize * width
        if lay.buffer is None:
            out = np.zeros((count, width), lay.dtype)
        elif count == 0:
            out = np.zeros((0, width), lay.dtype)
        else:
            data = self.buffer(lay.buffer)
            span = lay.stride * (count - 1) + element
            raw = np.frombuffer(data, np.uint8, span, lay.start)
            rows = np.lib.stride_tricks.as_strided(raw, (count, element), (lay.stride, 1),
                                                   writeable=False)
            out = np.ascontiguousarray(rows).view(lay.dtype).reshape(count, width)
        if lay.sparse is not None:
            n, (ib, istart, idtype), (vb, vstart) = lay.sparse
            idx = np.frombuffer(self.buffer(ib), idtype, n, istart).astype(np.int64)
            if idx.max() >= count or (np.diff(idx) <= 0).any():
                raise GltfError(f"accessor {lay.index}: its sparse indices are not strictly "
                                f"increasing below its count {count}")
            vals = np.frombuffer(self.buffer(vb), lay.dtype, n * width, vstart)
            out = out.copy()
            out[idx] = vals.reshape(n, width)
        if lay.dtype is np.float32:
            return out.astype(np.float64)
        if lay.normalized:
            return np.maximum(out / np.iinfo(lay.dtype).max, -1.0)
        return out

    def primitive(self, plan: dict) -> GltfPart:
        name, mode, world, layouts = plan["name"], plan["mode"], plan["world"], plan["layouts"]
        pos = self.accessor(layouts["POSITION"]).astype(np.float64)
        n_vert = len(pos)
        if "indices" in layouts:
            idx = self.accessor(layouts["indices"]).reshape(-1).astype(np.int64)
        else:
            idx = np.arange(n_vert, dtype=np.int64)
        if mode == 4:
            faces = idx[:len(idx) // 3 * 3].reshape(-1, 3)
        elif mode == 5:       # strip: every other triangle reversed to keep the winding
            k = np.arange(max(len(idx) - 2, 0))
            faces = np.stack([idx[k], idx[k + 1 + (k % 2)], idx[k + 2 - (k % 2)]], 1)
        else:                 # fan
            k = np.arange(1, max(len(idx) - 1, 1))
            faces = np.stack([np.full_like(k, idx[0]), idx[k], idx[k + 1]], 1) \
                if len(idx) >= 3 else np.zeros((0, 3), np.int64)
        if faces.size and (faces.min() < 0 or faces.max() >= n_vert):
            raise GltfError(f"part {name} has indices beyond its {n_vert} vertices")
        normals = self.accessor(layouts["NORMAL"]) if "NORMAL" in layouts else None
        uvs = {}
        for key, lay in layouts.items():
            if key.startswith("TEXCOORD_"):
                uv = self.accessor(lay).astype(np.float64)
                uv[:, 1] = 1.0 - uv[:, 1]
                uvs[int(key.split("_")[1])] = uv
        off_unit = 0
        if normals is not None:
            length = np.linalg.norm(normals, axis=1)
            off_unit = int((np.isfinite(length) & (length > 1e-12)
                            & (np.abs(length - 1.0) > 1e-4)).sum())
        linear = world[:3, :3]
        if not np.array_equal(world, np.eye(4)):
            pos = pos @ linear.T + world[:3, 3]
            if normals is not None:
                try:
                    normals = normals @ np.linalg.inv(linear)
                except np.linalg.LinAlgError:
                    raise GltfError(f"part {name}: its node transform is singular (a scale "
                                    "of 0)") from None
        if np.linalg.det(linear) < 0:
            faces = faces[:, ::-1]       # a mirroring transform flips the winding
        tangents = self.accessor(layouts["TANGENT"]) if "TANGENT" in layouts else None
        colours = (self.accessor(layouts["COLOR_0"])[:, :3].astype(np.float64)
                   if "COLOR_0" in layouts else None)
        return GltfPart(name, pos, faces, normals, uvs, off_unit, tangents, colours=colours)
