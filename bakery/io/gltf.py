"""A glTF 2.0 binary (GLB) writer for meshes with tangents (trimesh writes no TANGENT).

One mesh, one node, one triangle primitive: ``POSITION``, ``NORMAL``, ``TEXCOORD_0``
(v flipped to glTF's top-left origin: ``v_gltf = 1 - v``), ``TANGENT`` (vec4, w = +1 or -1)
and ``uint32`` indices. Positions keep the mesh file's axes (no Y-up conversion). The
file is written atomically (:func:`bakery.io.files.write_bytes_atomic`) and is the same
bytes for the same mesh.
"""

from __future__ import annotations

import json
import struct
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
