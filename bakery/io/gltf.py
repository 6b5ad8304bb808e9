"""glTF 2.0: bakery's reader (parts and every UV set) and a GLB writer with tangents.

Reading (``.glb`` and ``.gltf`` with embedded or side-by-side buffers): the default
scene's node tree with each node's ``matrix`` or translation/rotation/scale, every
triangle primitive (modes 4, 5, 6; points and lines are skipped) as one part named after
its node (else its mesh), ``POSITION``, ``NORMAL`` and ``TEXCOORD_n`` accessors of any
component type (normalised integers included), strided views and sparse accessors. UVs
are flipped to bakery's bottom-left origin (``v = 1 - v_gltf``). Files that need an
extension bakery does not decode (Draco, meshopt) are refused by name.

Writing (trimesh writes no TANGENT): one mesh, one node, one triangle primitive:
``POSITION``, ``NORMAL``, ``TEXCOORD_0`` (v flipped back), ``TANGENT`` (vec4, w = +1 or
-1) and ``uint32`` indices. Positions keep the mesh file's axes (no Y-up conversion). The
file is written atomically (:func:`bakery.io.files.write_bytes_atomic`) and is the same
bytes for the same mesh.
"""

from __future__ import annotations

import base64
import json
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

class GltfError(ValueError):
    """The file is not glTF bakery can read (the message says what)."""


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


_COMPONENTS = {5120: np.int8, 5121: np.uint8, 5122: np.int16, 5123: np.uint16,
               5125: np.uint32, 5126: np.float32}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
_DECODED = {"KHR_materials_", "KHR_texture_transform", "KHR_lights_punctual"}


def read_gltf(path: Path) -> list[GltfPart]:
    """The triangle primitives of a glTF file; :class:`GltfError` for what it cannot read."""
    data = path.read_bytes()
    binary = None
    if data[:4] == b"glTF":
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
        rest = 20 + length
        if rest + 8 <= len(data):
            blen, bkind = struct.unpack("<II", data[rest:rest + 8])
            if bkind == 0x004E4942:
                binary = data[rest + 8:rest + 8 + blen]
                if len(binary) < blen:
                    raise GltfError("the GLB binary chunk is truncated")
    else:
        text = data
    try:
        doc = json.loads(text)
    except (ValueError, UnicodeDecodeError) as exc:
        raise GltfError(f"its JSON is not valid ({exc})") from None
    if not isinstance(doc, dict):
        raise GltfError("its JSON is not a glTF document")
    required = [e for e in doc.get("extensionsRequired", [])
                if not any(str(e).startswith(k) for k in _DECODED)]
    if required:
        raise GltfError(f"it needs the extension(s) {', '.join(map(str, required))}, which "
                        "bakery does not decode")
    reader = _Reader(doc, path, binary)
    parts = []
    scenes = doc.get("scenes") or []
    if scenes:
        roots = scenes[int(doc.get("scene", 0))].get("nodes", [])
    else:
        roots = list(range(len(doc.get("nodes", []))))
    stack = [(int(n), np.eye(4)) for n in reversed(roots)]
    seen = set()
    while stack:
        index, parent = stack.pop()
        if index in seen:
            raise GltfError(f"node {index} is its own ancestor")
        seen.add(index)
        node = doc["nodes"][index]
        world = parent @ _local(node)
        if "mesh" in node:
            mesh = doc["meshes"][int(node["mesh"])]
            name = node.get("name") or mesh.get("name") or f"node {index}"
            prims = [p for p in mesh.get("primitives", []) if int(p.get("mode", 4)) in (4, 5, 6)]
            for k, prim in enumerate(prims):
                part_name = name if len(prims) == 1 else f"{name}.{k}"
                part = reader.primitive(prim, world, part_name)
                part.mesh_name = str(mesh.get("name") or "")
                parts.append(part)
        stack.extend((int(c), world) for c in reversed(node.get("children", [])))
    return parts


def read_tangents(path: Path) -> np.ndarray | None:
    """The ``TANGENT`` attributes of a glTF file's parts, in part order (local space, as
    stored), or None when a part has none."""
    parts = [p for p in read_gltf(Path(path)) if len(p.faces)]
    if not parts or any(p.tangents is None for p in parts):
        return None
    return np.concatenate([p.tangents for p in parts])


def _local(node: dict) -> np.ndarray:
    if "matrix" in node:
        return np.asarray(node["matrix"], np.float64).reshape(4, 4).T   # column-major
    m = np.eye(4)
    x, y, z, w = node.get("rotation", [0, 0, 0, 1])
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    m[:3, :3] = r * np.asarray(node.get("scale", [1, 1, 1]), np.float64)[None, :]
    m[:3, 3] = node.get("translation", [0, 0, 0])
    return m


def companion_files(path: Path) -> list[Path]:
    """The files a ``.gltf`` reads beside itself: its external buffers (relative URIs, as
    the reader resolves them), so that they count as inputs too (content keys, depfiles,
    shipping to Dask workers). Empty for anything else, and for a file that is not JSON
    (the reader says what is wrong with it)."""
    import json
    from urllib.parse import unquote

    path = Path(path)
    if path.suffix.lower() != ".gltf":
        return []
    try:
        doc = json.loads(path.read_bytes())
        buffers = doc.get("buffers", []) if isinstance(doc, dict) else []
    except (OSError, ValueError, RecursionError):
        return []
    out = []
    for info in buffers if isinstance(buffers, list) else []:
        uri = info.get("uri") if isinstance(info, dict) else None
        if isinstance(uri, str) and uri and not uri.startswith("data:") and "://" not in uri:
            out.append(path.parent / unquote(uri))
    return sorted(set(out))


class _Reader:
    def __init__(self, doc: dict, path: Path, binary: bytes | None):
        self.doc, self.path, self.binary = doc, path, binary
        self.buffers: dict = {}

    def buffer(self, index: int) -> bytes:
        if index not in self.buffers:
            info = self.doc["buffers"][index]
            uri = info.get("uri")
            if uri is None:
                if self.binary is None:
                    raise GltfError(f"buffer {index} has no data")
                data = self.binary
            elif uri.startswith("data:"):
                data = base64.b64decode(uri.split(",", 1)[1])
            else:
                from urllib.parse import unquote

                side = self.path.parent / unquote(uri)
                try:
                    data = side.read_bytes()
                except OSError:
                    raise GltfError(f"its buffer file {side} cannot be read") from None
            if len(data) < int(info.get("byteLength", 0)):
                raise GltfError(f"buffer {index} is shorter than it says")
            self.buffers[index] = data
        return self.buffers[index]

    def accessor(self, index: int) -> np.ndarray:
        acc = self.doc["accessors"][int(index)]
        dtype = _COMPONENTS.get(acc.get("componentType"))
        width = _WIDTH.get(acc.get("type"))
        if dtype is None or width is None:
            raise GltfError(f"accessor {index} has an unknown component or element type")
        count = int(acc["count"])
        item = np.dtype(dtype).itemsize
        if "bufferView" in acc:
            view = self.doc["bufferViews"][int(acc["bufferView"])]
            data = self.buffer(int(view["buffer"]))
            start = int(view.get("byteOffset", 0)) + int(acc.get("byteOffset", 0))
            stride = int(view.get("byteStride", 0)) or item * width
            end = start + stride * (count - 1) + item * width if count else start
            if end > len(data) or start < 0:
                raise GltfError(f"accessor {index} reaches beyond its buffer")
            raw = np.frombuffer(data, np.uint8, end - start, start) if count else \
                np.zeros(0, np.uint8)
            rows = np.lib.stride_tricks.as_strided(raw, (count, item * width), (stride, 1)) \
                if count else raw.reshape(0, item * width)
            out = np.ascontiguousarray(rows).view(dtype).reshape(count, width)
        else:
            out = np.zeros((count, width), dtype)
        out = out.astype(np.float64) if dtype is np.float32 or acc.get("normalized") else out
        if acc.get("normalized") and dtype is not np.float32:
            info = np.iinfo(dtype)
            out = np.maximum(out / info.max, -1.0)
        sparse = acc.get("sparse")
        if sparse:
            n = int(sparse["count"])
            idx = self._raw(sparse["indices"], n, 1).reshape(-1).astype(np.int64)
            vals = self._raw(sparse["values"], n * width, 0, dtype).reshape(n, width)
            if len(idx) and (idx.max() >= count or idx.min() < 0):
                raise GltfError(f"accessor {index} has sparse indices out of range")
            out = out.astype(np.float64) if out.dtype.kind == "f" else out.copy()
            out[idx] = vals
        return out

    def _raw(self, spec: dict, n: int, kind: int, dtype=None) -> np.ndarray:
        view = self.doc["bufferViews"][int(spec["bufferView"])]
        data = self.buffer(int(view["buffer"]))
        dtype = dtype or _COMPONENTS[int(spec["componentType"])]
        start = int(view.get("byteOffset", 0)) + int(spec.get("byteOffset", 0))
        return np.frombuffer(data, dtype, n, start)

    def primitive(self, prim: dict, world: np.ndarray, name: str) -> GltfPart:
        attrs = prim.get("attributes", {})
        if "POSITION" not in attrs:
            raise GltfError(f"part {name} has no POSITION")
        pos = self.accessor(attrs["POSITION"])[:, :3].astype(np.float64)
        n_vert = len(pos)
        if "indices" in prim:
            idx = self.accessor(prim["indices"]).reshape(-1).astype(np.int64)
        else:
            idx = np.arange(n_vert, dtype=np.int64)
        mode = int(prim.get("mode", 4))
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
        normals = self.accessor(attrs["NORMAL"])[:, :3].astype(np.float64) \
            if "NORMAL" in attrs else None
        uvs = {}
        for key, acc in attrs.items():
            if key.startswith("TEXCOORD_"):
                uv = self.accessor(acc)[:, :2].astype(np.float64)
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
                normals = normals @ np.linalg.inv(linear)
        if np.linalg.det(linear) < 0:
            faces = faces[:, ::-1]       # a mirroring transform flips the winding
        for arr, what in ((normals, "NORMAL"), *((u, f"TEXCOORD_{k}") for k, u in uvs.items())):
            if arr is not None and len(arr) != n_vert:
                raise GltfError(f"part {name}: {what} has {len(arr)} entries for {n_vert} "
                                "vertices")
        tangents = self.accessor(attrs["TANGENT"])[:, :4].astype(np.float64) \
            if "TANGENT" in attrs else None
        return GltfPart(name, pos, faces, normals, uvs, off_unit, tangents)
