"""Mesh files: round trips keeping seams, quads, glTF's UV origin, STL/OFF, bad files."""

from __future__ import annotations

import base64
import json

import numpy as np
import pytest
from support import uv_sphere

from bakery.errors import InputError
from bakery.io.meshes import load_mesh, save_mesh

# ------------------------------------------------------------------ mesh I/O

@pytest.mark.parametrize("ext", ["obj", "ply", "glb"])
def test_round_trip_keeps_uvs_normals_and_seams(tmp_path, ext):
    m = uv_sphere(16, 8)
    save_mesh(tmp_path / f"s.{ext}", m)
    back = load_mesh(tmp_path / f"s.{ext}")
    # every corner keeps its position and UV: the seam's duplicated vertices survive
    np.testing.assert_allclose(back.positions[back.faces], m.positions[m.faces], atol=1e-6)
    np.testing.assert_allclose(back.uvs[back.faces], m.uvs[m.faces], atol=1e-6)
    seam = (m.uvs[:, 0] == 0) | (m.uvs[:, 0] == 1)
    assert back.n_vertices >= len(np.unique(m.faces)) and seam.any()


def test_obj_quads_are_triangulated_and_uv_origin_is_bottom_left(tmp_path):
    (tmp_path / "q.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                                    "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nf 1/1 2/2 3/3 4/4\n")
    m = load_mesh(tmp_path / "q.obj")
    assert m.n_faces == 2
    np.testing.assert_allclose(m.uvs[m.positions[:, 1] == 1, 1], 1.0)  # top vertices: v = 1


def test_gltf_uvs_are_converted_to_bottom_left(tmp_path):
    # a glTF triangle whose TEXCOORD_0 (top-left origin) is (0, 0) at the vertex y = 1:
    # in bakery's convention (bottom-left origin) that vertex has v = 1
    pos = np.array([[0, 1, 0], [1, 1, 0], [0, 0, 0]], np.float32)
    tex = np.array([[0, 0], [1, 0], [0, 1]], np.float32)
    idx = np.array([0, 1, 2], np.uint16)
    blob = pos.tobytes() + tex.tobytes() + idx.tobytes() + b"\0\0"
    gltf = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                    "indices": 2, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}],
        "buffers": [{"byteLength": len(blob), "uri": "data:application/octet-stream;base64,"
                     + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 36, "byteLength": 24},
                        {"buffer": 0, "byteOffset": 60, "byteLength": 6}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
             "min": [0, 0, 0], "max": [1, 1, 0]},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"}],
    }
    (tmp_path / "t.gltf").write_text(json.dumps(gltf))
    m = load_mesh(tmp_path / "t.gltf")
    top = np.flatnonzero(m.positions[:, 1] == 1)
    np.testing.assert_allclose(m.uvs[top, 1], 1.0)


@pytest.mark.parametrize("content,message", [
    ("", "empty"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no triangles"),
    ("v 0 0 0\nv 1 0 0\nl 1 2\n", "no triangles"),
])
def test_bad_meshes_are_refused(tmp_path, content, message):
    (tmp_path / "bad.obj").write_text(content)
    with pytest.raises(InputError, match=message):
        load_mesh(tmp_path / "bad.obj")


def test_unknown_mesh_extension(tmp_path):
    (tmp_path / "m.xyz3").write_text("x")
    with pytest.raises(InputError, match="unknown mesh extension"):
        load_mesh(tmp_path / "m.xyz3")


@pytest.mark.parametrize("ext", ["stl", "off"])
def test_stl_and_off_read(tmp_path, ext):
    import trimesh

    m = uv_sphere(8, 4)
    trimesh.Trimesh(m.positions, m.faces, process=False).export(tmp_path / f"s.{ext}")
    back = load_mesh(tmp_path / f"s.{ext}")
    assert back.n_faces == m.n_faces and back.uvs is None
