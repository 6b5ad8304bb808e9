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
    # indices beyond int64, in the fast and the mixed-form parsers
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999999\n", "vertex"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/1 2 99999999999999999999999/1\n", "2\\^63"),
    ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3 +99999999999999999999999\n", "2\\^63|vertex"),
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


# ------------------------------------------------------------------ hostile glTF files

def _triangle_gltf(folder, uri=None, edit=None, name="t.gltf"):
    """A one-triangle .gltf (POSITION, TEXCOORD_0, uint16 indices); its buffer a data: URI,
    or ``uri`` (the caller writes the file, :data:`_BLOB`); ``edit(doc)`` changes it."""
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "TEXCOORD_0": 1},
                                    "indices": 2}]}],
        "buffers": [{"byteLength": len(_BLOB), "uri": uri or (
            "data:application/octet-stream;base64," + base64.b64encode(_BLOB).decode())}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 36},
                        {"buffer": 0, "byteOffset": 36, "byteLength": 24},
                        {"buffer": 0, "byteOffset": 60, "byteLength": 6}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"},
            {"bufferView": 2, "componentType": 5123, "count": 3, "type": "SCALAR"}],
    }
    if edit:
        edit(doc)
    path = folder / name
    path.write_text(json.dumps(doc))
    return path


_BLOB = (np.array([[0, 1, 0], [1, 1, 0], [0, 0, 0]], np.float32).tobytes()
         + np.array([[0, 0], [1, 0], [0, 1]], np.float32).tobytes()
         + np.array([0, 1, 2], np.uint16).tobytes() + b"\0\0")


def _set(path, value):
    """An edit that sets doc[path...] = value."""
    def edit(doc):
        d = doc
        for key in path[:-1]:
            d = d[key]
        d[path[-1]] = value
    return edit


def test_gltf_buffer_uris_stay_in_the_mesh_folder(tmp_path, monkeypatch):
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "secret.bin").write_bytes(_BLOB)
    mesh_dir = tmp_path / "mesh"
    mesh_dir.mkdir()
    (mesh_dir / "sub").mkdir()
    (mesh_dir / "sub" / "ok.bin").write_bytes(_BLOB)
    (mesh_dir / "link.bin").symlink_to(tmp_path / "outside" / "secret.bin")
    assert load_mesh(_triangle_gltf(mesh_dir, "sub/ok.bin")).n_faces == 1
    assert load_mesh(_triangle_gltf(mesh_dir, "sub/%6Fk.bin")).n_faces == 1   # %6F: o
    for uri, message in (("../outside/secret.bin", "outside the glTF's folder"),
                         ("%2e%2e/outside/secret.bin", "outside the glTF's folder"),
                         ("sub/../../outside/secret.bin", "outside the glTF's folder"),
                         ("link.bin", "outside the glTF's folder"),
                         (str(tmp_path / "outside" / "secret.bin"), "an absolute path"),
                         ("file:///etc/passwd", "data: URIs and files beside"),
                         ("http://example.com/x.bin", "data: URIs and files beside")):
        path = _triangle_gltf(mesh_dir, uri)
        with pytest.raises(InputError, match=message) as err:
            load_mesh(path)
        assert str(path) in str(err.value) and "BAKERY_GLTF_ALLOW_OUTSIDE" in str(err.value)
    # the folders named in BAKERY_GLTF_ALLOW_OUTSIDE may be read from
    monkeypatch.setenv("BAKERY_GLTF_ALLOW_OUTSIDE", str(tmp_path / "outside"))
    for uri in ("../outside/secret.bin", str(tmp_path / "outside" / "secret.bin"), "link.bin"):
        assert load_mesh(_triangle_gltf(mesh_dir, uri)).n_faces == 1
    from bakery.io.gltf import companion_files

    assert companion_files(_triangle_gltf(mesh_dir, "../outside/secret.bin")) == [
        mesh_dir / "../outside/secret.bin"]
    monkeypatch.delenv("BAKERY_GLTF_ALLOW_OUTSIDE")
    assert companion_files(_triangle_gltf(mesh_dir, "../outside/secret.bin")) == []


def test_gltf_buffers_are_read_only_from_regular_files(tmp_path, monkeypatch):
    import os
    import subprocess
    import sys

    os.mkfifo(tmp_path / "pipe.bin")
    (tmp_path / "folder.bin").mkdir()
    (tmp_path / "short.bin").write_bytes(_BLOB[:40])
    # in a child process: a FIFO nobody writes to would block a reader for ever
    _triangle_gltf(tmp_path, "pipe.bin", name="p.gltf")
    res = subprocess.run([sys.executable, "-m", "bakery", "tangents", "p.gltf", "-o", "o.glb"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         check=False)
    assert res.returncode == 4 and "p.gltf" in res.stderr and "not a regular file" in \
        res.stderr, res.stderr
    for uri, message in (("folder.bin", "not a regular file"), ("short.bin", "holds 40 bytes"),
                         ("missing.bin", "cannot be read")):
        with pytest.raises(InputError, match=message):
            load_mesh(_triangle_gltf(tmp_path, uri))
    monkeypatch.setenv("BAKERY_GLTF_ALLOW_OUTSIDE", "/dev")
    for device in ("/dev/zero", "/dev/urandom"):
        with pytest.raises(InputError, match="not a regular file"):
            load_mesh(_triangle_gltf(tmp_path, device))


def _sparse(doc):
    doc["accessors"][0]["sparse"] = {"count": 1,
                                     "indices": {"bufferView": 2, "componentType": 5123},
                                     "values": {"bufferView": 0}}


@pytest.mark.parametrize("edit,message", [
    (_set(["bufferViews", 0, "byteStride"], -1048576), "byteStride is -1048576"),
    (_set(["bufferViews", 0, "byteStride"], 1), "byteStride is 1"),
    (_set(["bufferViews", 0, "byteStride"], 4), "smaller than the 12-byte elements"),
    (_set(["bufferViews", 0, "byteStride"], 14), "not a multiple of 4"),
    (_set(["bufferViews", 0, "byteStride"], 16), "need 44 bytes of bufferView 0"),
    (_set(["accessors", 0, "count"], 1e400), "count is inf"),
    (_set(["accessors", 0, "count"], 2.5), "count is 2.5"),
    (_set(["accessors", 0, "count"], "3"), 'count is "3"'),
    (_set(["accessors", 0, "count"], -3), "count is -3"),
    (_set(["accessors", 0, "count"], 2_000_000_000), "2000000000 elements"),
    (_set(["accessors", 0, "byteOffset"], -12), "byteOffset is -12"),
    (_set(["accessors", 0, "byteOffset"], 2), "not a multiple of its 4-byte components"),
    (_set(["accessors", 0, "bufferView"], -1), "bufferView is -1"),
    (_set(["accessors", 0, "bufferView"], 7), "the file has 3 bufferViews"),
    (_set(["accessors", 0, "type"], "VEC2"), "POSITION is VEC3"),
    (_set(["accessors", 0, "componentType"], 5125), "not one glTF allows for POSITION"),
    (_set(["accessors", 0, "normalized"], True), "normalized is not one glTF allows"),
    (_set(["accessors", 1, "type"], "MAT4"), "TEXCOORD is VEC2"),
    (_set(["accessors", 2, "componentType"], 5126), "not one glTF allows for indices"),
    (_set(["bufferViews", 0, "byteOffset"], -4096), "byteOffset is -4096"),
    (_set(["bufferViews", 0, "byteLength"], 400), "beyond its buffer 0 of 68 bytes"),
    (_set(["buffers", 0, "byteLength"], 6800), "holds 68 bytes, and says 6800"),
    (_set(["meshes", 0, "primitives", 0, "mode"], 1e9), "mode is 1000000000"),
    (_set(["nodes", 0, "mesh"], -1), "mesh is -1"),
    (_set(["scenes", 0, "nodes"], [0, 0]), "node 0 is its own ancestor"),
    (_set(["nodes", 0, "matrix"], [1, 0, 0]), "matrix is a list, not a list of 16"),
    (_set(["nodes", 0, "scale"], [0, 0, 0]), None),          # no normals: nothing inverted
    (lambda d: (_sparse(d), d["accessors"][0]["sparse"]["values"].update(byteOffset=-4096)),
     "values byteOffset is -4096"),
    (lambda d: (_sparse(d), d["accessors"][0]["sparse"].update(count=4)), "count is 4"),
    (lambda d: (_sparse(d), d["accessors"][0]["sparse"]["indices"].update(byteOffset=6)),
     "need 8 bytes of bufferView 2"),
    (lambda d: (_sparse(d), d["accessors"][0]["sparse"].update(count=3),
                d["accessors"][0].update(count=2), d["accessors"][1].update(count=2),
                d["meshes"][0]["primitives"][0].pop("indices")),
     "count is 3; it must be from 1 to 2"),
    (_set(["extras"], json.loads("[" * 65 + "]" * 65)), "nests deeper than 64"),
])
def test_gltf_fields_are_checked_before_any_data_is_read(tmp_path, edit, message):
    path = _triangle_gltf(tmp_path, edit=edit)
    if message is None:
        load_mesh(path)
        return
    with pytest.raises(InputError, match=message) as err:
        load_mesh(path)
    assert str(path) in str(err.value)


def test_gltf_deep_json_and_sparse_indices_out_of_order(tmp_path):
    path = tmp_path / "deep.gltf"
    path.write_text('{"asset": {"version": "2.0"}, "extras": ' + "[" * 100000 + "]" * 100000
                    + "}")
    with pytest.raises(InputError, match="nests deeper than 64"):
        load_mesh(path)

    def unordered(doc):
        _sparse(doc)
        doc["accessors"][0]["sparse"]["count"] = 2
        doc["bufferViews"][2]["byteLength"] = 6     # indices 0, 1: fine; 1, 0: refused
    assert load_mesh(_triangle_gltf(tmp_path, edit=unordered)).n_faces == 1
    blob = _BLOB[:60] + np.array([1, 0, 2], np.uint16).tobytes() + b"\0\0"
    text = (tmp_path / "t.gltf").read_text().replace(
        base64.b64encode(_BLOB).decode(), base64.b64encode(blob).decode())
    (tmp_path / "u.gltf").write_text(text)
    with pytest.raises(InputError, match="not strictly increasing"):
        load_mesh(tmp_path / "u.gltf")


def test_gltf_sparse_values_of_normalised_accessors_are_normalised(tmp_path):
    uv16 = (np.array([[0, 0], [1, 0], [0, 1]]) * 65535).astype(np.uint16).tobytes()
    patch = np.array([[65535, 65535]], np.uint16).tobytes()
    blob = _BLOB[:36] + uv16 + patch + np.array([2], np.uint16).tobytes() + b"\0\0" + \
        _BLOB[60:]

    def edit(doc):
        doc["buffers"][0] = {"byteLength": len(blob), "uri": "data:;base64,"
                             + base64.b64encode(blob).decode()}
        doc["bufferViews"][1] = {"buffer": 0, "byteOffset": 36, "byteLength": 12}
        doc["bufferViews"][2]["byteOffset"] = 56
        doc["bufferViews"] += [{"buffer": 0, "byteOffset": 48, "byteLength": 4},
                               {"buffer": 0, "byteOffset": 52, "byteLength": 2}]
        doc["accessors"][1] = {"bufferView": 1, "componentType": 5123, "normalized": True,
                               "count": 3, "type": "VEC2", "sparse": {
                                   "count": 1, "values": {"bufferView": 3},
                                   "indices": {"bufferView": 4, "componentType": 5123}}}
    m = load_mesh(_triangle_gltf(tmp_path, edit=edit))
    # glTF (u, v) = (1, 1) at the third vertex (0, 0, 0): bakery's v = 1 - 1 = 0
    np.testing.assert_allclose(m.uvs[m.positions[:, 1] == 0], [[1, 0]])


def test_gltf_and_obj_sizes_are_refused_against_the_mesh_budget(tmp_path, monkeypatch):
    def zeros(count):
        def edit(doc):
            doc["accessors"][0] = {"componentType": 5126, "count": count, "type": "VEC3"}
            doc["meshes"][0]["primitives"][0] = {"attributes": {"POSITION": 0}}
        return edit
    # 3e8 vertices of zeros (no bufferView): refused before a byte is allocated
    with pytest.raises(InputError, match="300,000,000 vertices: beyond bakery's budget"):
        load_mesh(_triangle_gltf(tmp_path, edit=zeros(300_000_000)))
    # a sparse file of 3.6 GB behind it is refused the same way
    with open(tmp_path / "big.bin", "wb") as f:
        f.truncate(3_600_000_000)

    def big(doc):
        doc["buffers"][0] = {"byteLength": 3_600_000_000, "uri": "big.bin"}
        doc["bufferViews"][0]["byteLength"] = 3_600_000_000
        doc["accessors"][0]["count"] = 300_000_000
        doc["meshes"][0]["primitives"][0] = {"attributes": {"POSITION": 0}}
    with pytest.raises(InputError, match="300,000,000 vertices"):
        load_mesh(_triangle_gltf(tmp_path, edit=big))
    # the budget is BAKERY_MAX_MESH_ELEMENTS: vertices and triangles, each format
    monkeypatch.setenv("BAKERY_MAX_MESH_ELEMENTS", "2")
    with pytest.raises(InputError, match="3 vertices: beyond bakery's budget of 2"):
        load_mesh(_triangle_gltf(tmp_path))
    monkeypatch.setenv("BAKERY_MAX_MESH_ELEMENTS", "4")
    (tmp_path / "q.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n")
    assert load_mesh(tmp_path / "q.obj").n_faces == 2
    (tmp_path / "q.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\n" * 4)
    with pytest.raises(InputError, match="q.obj holds 12 vertices"):
        load_mesh(tmp_path / "q.obj")
    (tmp_path / "q.obj").write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\n" + "f 1 2 3\n" * 5)
    with pytest.raises(InputError, match="q.obj holds 5 triangles"):
        load_mesh(tmp_path / "q.obj")
    import trimesh

    trimesh.Trimesh(np.eye(3) * [1, 2, 3], [[0, 1, 2]] * 5, process=False).export(
        tmp_path / "s.ply")
    with pytest.raises(InputError, match="s.ply holds 5 triangles"):
        load_mesh(tmp_path / "s.ply")
    monkeypatch.setenv("BAKERY_MAX_MESH_ELEMENTS", "lots")
    from bakery.errors import UsageError

    with pytest.raises(UsageError, match="BAKERY_MAX_MESH_ELEMENTS"):
        load_mesh(tmp_path / "q.obj")


_MATERIAL_OBJ = """\
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
v 2 1 0
v 1.5 1.5 0
vt 0 0
vt 1 0
vt 1 1
vt 0 1
f 1/1 2/2 3/3
usemtl paint
f 1/1 2/2 3/3 4/4
usemtl
o lid
f 1 2 3
usemtl rubber
f 2 5 6 7 3
o body
usemtl paint
f 1/1 2/2 3/3
"""


def test_obj_usemtl_materials_follow_each_face_through_triangulation(tmp_path):
    from types import SimpleNamespace

    from bakery.bakes.common import mesh_with_uvs
    from bakery.io.meshes import subset
    from bakery.report import Report

    (tmp_path / "m.obj").write_text(_MATERIAL_OBJ)
    m = load_mesh(tmp_path / "m.obj")
    # a triangle before any usemtl (none), the quad's two halves, a triangle after a bare
    # usemtl (none), the pentagon's fan of three, a triangle of the first name again
    assert m.materials == ["paint", "rubber"]
    assert m.triangle_material.tolist() == [-1, 0, 0, -1, 1, 1, 1, 0]
    assert m.triangle_part.tolist() == [0, 0, 0, 1, 1, 1, 1, 2]
    s = subset(m, m.triangle_material == 1)
    assert s.materials == ["paint", "rubber"] and s.triangle_material.tolist() == [1, 1, 1]
    # the part without UVs (lid) is unwrapped on its own and appended: its materials follow
    params = SimpleNamespace(part=None, if_no_uvs="unwrap", uv_set=0)
    both = mesh_with_uvs(tmp_path / "m.obj", params, report=Report("t"))
    assert both.materials == ["paint", "rubber"]
    assert both.triangle_material.tolist() == [-1, 0, 0, 0, -1, 1, 1, 1]
    # no usemtl naming a face: no materials
    (tmp_path / "n.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nusemtl late\n")
    n = load_mesh(tmp_path / "n.obj")
    assert n.materials is None and n.triangle_material is None


def test_gltf_primitive_materials_are_kept_by_name(tmp_path):
    def edit(doc):
        prim = doc["meshes"][0]["primitives"][0]
        doc["materials"] = [{"name": "steel"}, {}]
        doc["meshes"][0]["primitives"] = [dict(prim, material=1), dict(prim),
                                          dict(prim, material=0)]
        doc["meshes"].append({"primitives": [dict(prim, material=0)]})
        doc["nodes"].append({"mesh": 1, "name": "second"})
        doc["scenes"][0]["nodes"] = [0, 1]

    m = load_mesh(_triangle_gltf(tmp_path, edit=edit))
    assert [p.name for p in m.parts] == ["node 0.0", "node 0.1", "node 0.2", "second"]
    # unnamed: "material <index>"; a primitive without a material has none
    assert m.materials == ["material 1", "steel"]
    assert m.triangle_material.tolist() == [0, -1, 1, 1]
    plain = load_mesh(_triangle_gltf(tmp_path, name="plain.gltf"))
    assert plain.materials is None and plain.triangle_material is None
    with pytest.raises(InputError, match="material is 2, and the file has 2 materials"):
        load_mesh(_triangle_gltf(tmp_path, edit=lambda d: (
            edit(d), d["meshes"][1]["primitives"][0].update(material=2))))


def test_combine_merges_materials_by_name():
    from bakery.io.meshes import Mesh, combine

    def tri(materials, which):
        return Mesh(np.eye(3), np.array([[0, 1, 2]] * len(which)), np.zeros((3, 2)),
                    materials=materials,
                    triangle_material=None if materials is None else np.array(which))

    m = combine(tri(["x"], [0, -1]), tri(["y", "x"], [0, 1]))
    assert m.materials == ["x", "y"] and m.triangle_material.tolist() == [0, -1, 1, 0]
    m = combine(tri(None, [0, 0]), tri(["y"], [0]))
    assert m.materials == ["y"] and m.triangle_material.tolist() == [-1, -1, 0]
