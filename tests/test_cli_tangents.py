"""Tangent frames end to end: object -> tangent maps, GLB with tangents, meshes as exporters
write them (one UV index per corner, quads, n-gons, parts without UVs, odd normals)."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import tangent_fixtures as tf
from support import sines, uv_sphere

from bakery.io import images
from bakery.io.meshes import load_mesh, save_mesh


def _write_obj(path, positions, uvs, normals, polys, *, per_corner=False, parts=None):
    """OBJ text of per-vertex arrays; ``per_corner`` writes one v/vt/vn index per corner."""
    lines = []
    used = polys >= 0
    if per_corner:
        corner = polys[used]
        for v in corner:
            lines.append("v {:.9g} {:.9g} {:.9g}".format(*positions[v]))
            lines.append("vt {:.9g} {:.9g}".format(*uvs[v]))
            lines.append("vn {:.9g} {:.9g} {:.9g}".format(*normals[v]))
        index = np.full(polys.shape, -1)
        index[used] = np.arange(used.sum())
    else:
        for v in range(len(positions)):
            lines.append("v {:.9g} {:.9g} {:.9g}".format(*positions[v]))
            lines.append("vt {:.9g} {:.9g}".format(*uvs[v]))
            lines.append("vn {:.9g} {:.9g} {:.9g}".format(*normals[v]))
        index = polys
    for f, row in enumerate(index):
        if parts and f in parts:
            lines.append(f"o {parts[f]}")
        lines.append("f " + " ".join(f"{i + 1}/{i + 1}/{i + 1}" for i in row if i >= 0))
    path.write_text("\n".join(lines) + "\n")
    return path


def _glb(path):
    data = path.read_bytes()
    length = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + length])
    binary = data[20 + length + 8:]

    def accessor(i):
        a = doc["accessors"][i]
        view = doc["bufferViews"][a["bufferView"]]
        width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4}[a["type"]]
        dtype = {5126: np.float32, 5125: np.uint32, 5123: np.uint16}[a["componentType"]]
        return np.frombuffer(binary, dtype, a["count"] * width, view.get("byteOffset", 0)
                             + a.get("byteOffset", 0)).reshape(a["count"], width)

    prim = doc["meshes"][0]["primitives"][0]
    out = {k: accessor(v) for k, v in prim["attributes"].items()}
    out["indices"] = accessor(prim["indices"]).reshape(-1, 3)
    return out


# ----------------------------------------------------------------------------- both directions

def test_object_to_tangent_inverts_the_object_space_bake(tmp_path, run_cli, sphere_obj):
    h = sines(128, 128)[0].astype(np.float32)[..., None]
    images.write_image(tmp_path / "h.exr", h)
    assert run_cli("normal", tmp_path / "h.exr", "-o", tmp_path / "t.exr", "--scale", "0.5",
                   "--border", "wrap", "--depth", "float").code == 0
    assert run_cli("normal", "--space", "object", "--mesh", sphere_obj, "--tangent-map",
                   tmp_path / "t.exr", "-o", tmp_path / "o.exr", "--depth", "float",
                   "--padding", "0", "--axes", "x,z,-y").code == 0
    res = run_cli("object-to-tangent", tmp_path / "o.exr", "--mesh", sphere_obj, "-o",
                  tmp_path / "back.exr", "--depth", "float", "--padding", "0",
                  "--axes", "x,z,-y")
    assert res.code == 0, res.err
    a, _ = images.read_image(tmp_path / "t.exr")
    b, _ = images.read_image(tmp_path / "back.exr")
    o, _ = images.read_image(tmp_path / "o.exr")
    cov = np.abs(o).sum(-1) > 0
    deg = np.degrees(np.arccos(np.clip((a * b).sum(-1), -1, 1)))[cov]
    assert cov.mean() > 0.9 and deg.mean() < 0.01 and deg.max() < 0.2
    assert np.allclose(b[~cov], (0, 0, 1))          # background is flat


def test_object_to_tangent_on_a_plane_is_the_identity_and_honours_the_green_sign(
        tmp_path, run_cli):
    p, uv, n, polys = tf.quad_grid(2, quads=True)
    mesh = _write_obj(tmp_path / "plane.obj", p, uv, n, polys)
    tilted = np.array([0.3, -0.4, 0.866], np.float32)
    tilted /= np.linalg.norm(tilted)
    images.write_image(tmp_path / "obj.exr", np.broadcast_to(tilted, (16, 16, 3)).copy(),
                       depth="float")
    for convention, green in (("opengl", 1), ("directx", -1)):
        out = tmp_path / f"t_{convention}.exr"
        assert run_cli("object-to-tangent", tmp_path / "obj.exr", "--mesh", mesh, "-o", out,
                       "--depth", "float", "--green", convention).code == 0
        t, _ = images.read_image(out)
        np.testing.assert_allclose(t[4:12, 4:12], np.broadcast_to(
            tilted * [1, green, 1], (8, 8, 3)), atol=1e-5)


# ----------------------------------------------------------------------------- GLB export

def test_tangents_glb_holds_mikktspace_tangents_with_the_uv_flip(tmp_path, run_cli, sphere_obj):
    out = tmp_path / "s.glb"
    res = run_cli("tangents", sphere_obj, "-o", out)
    assert res.code == 0, res.err
    g = _glb(out)
    t4 = g["TANGENT"]
    np.testing.assert_allclose(np.linalg.norm(t4[:, :3], axis=1), 1, atol=1e-5)
    assert set(np.unique(t4[:, 3])) <= {-1.0, 1.0} and (t4[:, 3] == 1).all()
    # the tangent follows +u: on this sphere d/du = (cos phi, 0, -sin phi), phi = 2 pi u
    u = g["TEXCOORD_0"][:, 0]
    v_gltf = g["TEXCOORD_0"][:, 1]
    phi = 2 * np.pi * u
    pole = (v_gltf < 0.05) | (v_gltf > 0.95)
    expected = np.stack([np.cos(phi), np.zeros_like(phi), -np.sin(phi)], 1)
    assert np.einsum("ij,ij->i", t4[~pole, :3], expected[~pole]).min() > np.cos(np.radians(5))
    m = load_mesh(sphere_obj)
    assert abs(np.sort(1 - v_gltf)[0] - m.uvs[:, 1].min()) < 1e-6     # v flipped for glTF
    import trimesh

    back = trimesh.load(out, force="mesh", process=False)             # a valid glTF
    assert len(back.faces) == m.n_faces
    assert out.read_bytes() == (run_cli("tangents", sphere_obj, "-o", tmp_path / "again.glb")
                                and (tmp_path / "again.glb").read_bytes())


def test_tangents_glb_splits_vertices_only_where_frames_differ(tmp_path, run_cli):
    p, uv, n, polys = tf.alternating_fan()
    mesh = _write_obj(tmp_path / "fan.obj", p, uv, n, polys)
    report = tmp_path / "r.json"
    assert run_cli("tangents", mesh, "-o", tmp_path / "m.glb", "--report", report).code == 0
    g = _glb(tmp_path / "m.glb")
    counts = json.loads(report.read_text())["counts"]
    # only the centre vertex has corners with different frames: it is split into as many
    # vertices as it has distinct frames (sign and tangent bits), no other vertex is
    from bakery.ops.tangents import mikktspace

    out = mikktspace(p, n, uv, polys)
    centre = {(tuple(out.tangent[f, 0].view(np.uint32)), out.sign[f, 0]) for f in range(6)}
    assert len(centre) >= 2
    assert counts["vertices_split"] == len(centre) - 1
    assert len(g["POSITION"]) == load_mesh(mesh).n_vertices + len(centre) - 1
    assert sorted(np.unique(g["TANGENT"][:, 3])) == [-1.0, 1.0]


def test_tangents_refuses_other_output_formats(tmp_path, run_cli, sphere_obj):
    res = run_cli("tangents", sphere_obj, "-o", tmp_path / "s.obj")
    assert res.code == 6 and ".glb" in res.err


# ----------------------------------------------------------------------------- files as written

def test_one_uv_index_per_corner_bakes_the_same_bytes_as_an_indexed_file(tmp_path, run_cli):
    fixture = tf.torus(24, 12)
    a = _write_obj(tmp_path / "indexed.obj", *fixture)
    b = _write_obj(tmp_path / "corners.obj", *fixture, per_corner=True)
    images.write_image(tmp_path / "h.exr", sines(64, 64)[0].astype(np.float32)[..., None])
    for mesh in (a, b):
        assert run_cli("normal", "--space", "object", "--mesh", mesh,
                       tmp_path / "h.exr", "--border", "wrap", "-o",
                       tmp_path / f"{mesh.stem}.exr", "--depth", "float").code == 0
    assert np.array_equal(images.read_image(tmp_path / "indexed.exr")[0],
                          images.read_image(tmp_path / "corners.exr")[0])


def test_quads_are_kept_from_the_file_to_the_frames(tmp_path):
    p, uv, n, polys = tf.torus(12, 6)
    m = load_mesh(_write_obj(tmp_path / "q.obj", p, uv, n, polys))
    assert m.polygons.shape == (72, 4) and (m.polygons[:, 3] >= 0).all()
    assert m.n_faces == 144
    # a quad's two raster triangles share its corner slots 0 and 2
    assert (m.triangle_corners[0::2, 0] == m.triangle_corners[1::2, 0]).all()


def test_ngons_are_fanned_and_get_finite_frames(tmp_path, run_cli):
    k = 10
    a = 2 * np.pi * np.arange(k) / k
    text = "".join(f"v {np.cos(t):.6f} {np.sin(t):.6f} 0\nvt {0.5 + 0.5 * np.cos(t):.6f} "
                   f"{0.5 + 0.5 * np.sin(t):.6f}\n" for t in a)
    text += "f " + " ".join(f"{i}/{i}" for i in range(1, k + 1)) + "\n"
    (tmp_path / "ngon.obj").write_text(text)
    m = load_mesh(tmp_path / "ngon.obj")
    assert m.n_faces == k - 2 and len(m.polygons) == k - 2
    res = run_cli("tangents", tmp_path / "ngon.obj", "-o", tmp_path / "n.glb")
    assert res.code == 0, res.err
    t = _glb(tmp_path / "n.glb")["TANGENT"]
    np.testing.assert_allclose(t[:, :3], np.tile([1, 0, 0], (len(t), 1)), atol=1e-5)


def _two_part_obj(path, names=("body", "wheel")):
    body = uv_sphere(12, 6)
    lines = [f"o {names[0]}"]
    lines += ["v {:.6f} {:.6f} {:.6f}".format(*v) for v in body.positions]
    lines += ["vt {:.6f} {:.6f}".format(*t) for t in body.uvs]
    lines += ["f " + " ".join(f"{i + 1}/{i + 1}" for i in f) for f in body.faces]
    off = len(body.positions)
    wheel = uv_sphere(8, 4).positions * 0.3 + [2, 0, 0]
    lines += [f"o {names[1]}"] + ["v {:.6f} {:.6f} {:.6f}".format(*v) for v in wheel]
    lines += ["f " + " ".join(str(off + i + 1) for i in f) for f in uv_sphere(8, 4).faces]
    path.write_text("\n".join(lines) + "\n")
    return path, len(body.faces)


def test_parts_without_uvs_are_named_and_handled_by_the_option(tmp_path, run_cli):
    mesh, body_faces = _two_part_obj(tmp_path / "truck.obj")
    m = load_mesh(mesh)
    assert [(p.name, p.has_uvs) for p in m.parts] == [("body", True), ("wheel", False)]
    out = tmp_path / "o.png"
    res = run_cli("normal", "--space", "object", "--mesh", mesh, "-o", out, "--size", "32",
                  "--if-no-uvs", "refuse")
    assert res.code == 4 and "wheel" in res.err and "body" not in res.err.split("UVs:")[1]
    res = run_cli("normal", "--space", "object", "--mesh", mesh, "-o", out, "--size", "32",
                  "--if-no-uvs", "skip", "--report", tmp_path / "skip.json")
    assert res.code == 0 and "left out: wheel" in res.out + res.err
    skip = json.loads((tmp_path / "skip.json").read_text())
    assert skip["settings"]["faces"] == m.n_faces and skip["counts"]["parts_without_uvs"] == 1
    res = run_cli("tangents", mesh, "-o", tmp_path / "u.glb")          # default: unwrap
    assert res.code == 0 and "unwrapped on their own" in res.out + res.err
    g = _glb(tmp_path / "u.glb")
    u = g["TEXCOORD_0"][:, 0]
    assert (u <= 1 + 1e-6).sum() > 0 and (u >= 1 - 1e-6).sum() > 0   # wheel in tile u 1..2
    assert len(g["indices"]) == m.n_faces
    # a part chosen by name; an unknown name lists the parts there are
    res = run_cli("tangents", mesh, "-o", tmp_path / "b.glb", "--part", "bo*")
    assert res.code == 0 and len(_glb(tmp_path / "b.glb")["indices"]) == body_faces
    res = run_cli("tangents", mesh, "-o", tmp_path / "x.glb", "--part", "door")
    assert res.code == 4 and "body, wheel" in res.err


def test_glb_parts_keep_the_uvs_they_have(tmp_path):
    import trimesh

    a = trimesh.creation.box()
    a.visual = trimesh.visual.TextureVisuals(uv=np.random.default_rng(0).random((8, 2)))
    b = trimesh.creation.icosphere(1)
    scene = trimesh.Scene()
    scene.add_geometry(a, node_name="cab", geom_name="cab")
    scene.add_geometry(b, node_name="wheel", geom_name="wheel")
    scene.export(tmp_path / "truck.glb")
    m = load_mesh(tmp_path / "truck.glb")
    assert sorted((p.name, p.has_uvs) for p in m.parts) == [("cab", True), ("wheel", False)]
    assert m.uvs is not None


# ----------------------------------------------------------------------------- bad input

@pytest.mark.parametrize("case", ["nan_normals", "zero_normals", "nonunit", "nonmanifold",
                                  "all_degenerate"])
def test_bad_meshes_give_finite_frames_and_are_counted(tmp_path, run_cli, case):
    p, uv, n, polys = tf.quad_grid(3, quads=False, warp=0.2)
    n = n.copy()
    if case == "nan_normals":
        n[3] = np.nan
    elif case == "zero_normals":
        n[5] = 0.0
    elif case == "nonunit":
        n *= 6.283
    elif case == "nonmanifold":      # a third triangle on an inner edge, and a bow tie
        polys = np.concatenate([polys, [[polys[0, 0], polys[0, 1], 7, -1],
                                        [polys[0, 0], 9, 15, -1]]])
    elif case == "all_degenerate":
        p = np.zeros_like(p)
    mesh = tmp_path / "bad.obj"
    text = _write_obj(mesh, p, uv, n, polys).read_text().replace("nan", "nan")
    mesh.write_text(text)
    report = tmp_path / "r.json"
    # a (flat) height map, so that the bake goes through the tangent frames (the mesh's own
    # normals alone need none)
    images.write_image(tmp_path / "flat.png", np.full((8, 8, 1), 0.5, np.float32))
    res = run_cli("normal", tmp_path / "flat.png", "--space", "object", "--mesh", mesh, "-o",
                  tmp_path / "o.exr", "--size", "32", "--report", report)
    assert res.code == 0, res.err
    px, _ = images.read_image(tmp_path / "o.exr")
    assert np.isfinite(px).all()
    counts = json.loads(report.read_text())["counts"]
    expected = {"nan_normals": ("normals_invalid", 1), "zero_normals": ("normals_invalid", 1),
                "nonunit": ("normals_renormalised", len(p)),
                "all_degenerate": ("degenerate_triangles", len(polys))}
    if case in expected:
        key, value = expected[case]
        assert counts[key] == value, counts
    assert run_cli("tangents", mesh, "-o", tmp_path / "t.glb").code == 0
    assert np.isfinite(_glb(tmp_path / "t.glb")["TANGENT"]).all()


def test_saved_meshes_round_trip_through_the_obj_reader(tmp_path):
    m = uv_sphere(16, 8)
    save_mesh(tmp_path / "s.obj", m)
    back = load_mesh(tmp_path / "s.obj")
    np.testing.assert_allclose(back.positions[back.faces], m.positions[m.faces], atol=1e-6)
    np.testing.assert_allclose(back.uvs[back.faces], m.uvs[m.faces], atol=1e-6)


def _hand_made_glb(path):
    """Two nodes: 'cab' (a quad as a triangle strip, TEXCOORD_0 as float, TEXCOORD_1 as
    normalised uint16, positions and normals interleaved in one strided view, under a
    parent node that translates and turns it), and 'wheel' (one triangle, no UVs)."""
    pos = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32)
    nrm = np.tile(np.float32([0, 0, 1]), (4, 1))
    interleaved = np.concatenate([pos, nrm], 1).astype(np.float32)      # stride 24
    uv0 = np.array([[0, 1], [1, 1], [0, 0], [1, 0]], np.float32)         # glTF: v down
    uv1 = (np.array([[0, 0.5], [0.5, 0.5], [0, 0], [0.5, 0]]) * 65535).astype(np.uint16)
    wheel = np.array([[5, 0, 0], [6, 0, 0], [5, 1, 0]], np.float32)
    chunks = [interleaved.tobytes(), uv0.tobytes(), uv1.tobytes(), wheel.tobytes()]
    offsets = np.cumsum([0] + [len(c) for c in chunks])
    blob = b"".join(chunks)
    views = [{"buffer": 0, "byteOffset": int(offsets[0]), "byteLength": len(chunks[0]),
              "byteStride": 24},
             {"buffer": 0, "byteOffset": int(offsets[1]), "byteLength": len(chunks[1])},
             {"buffer": 0, "byteOffset": int(offsets[2]), "byteLength": len(chunks[2])},
             {"buffer": 0, "byteOffset": int(offsets[3]), "byteLength": len(chunks[3])}]
    accessors = [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
                 {"bufferView": 0, "byteOffset": 12, "componentType": 5126, "count": 4,
                  "type": "VEC3"},
                 {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC2"},
                 {"bufferView": 2, "componentType": 5123, "normalized": True, "count": 4,
                  "type": "VEC2"},
                 {"bufferView": 3, "componentType": 5126, "count": 3, "type": "VEC3"}]
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 2]}],
           "nodes": [{"name": "body", "translation": [0, 0, 2],
                      "rotation": [0, 0, 0.7071068, 0.7071068], "children": [1]},
                     {"name": "cab", "mesh": 0}, {"name": "wheel", "mesh": 1}],
           "meshes": [{"name": "cab_mesh", "primitives": [{"mode": 5, "attributes": {
               "POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2, "TEXCOORD_1": 3}}]},
               {"primitives": [{"attributes": {"POSITION": 4}}]}],
           "buffers": [{"byteLength": len(blob)}], "bufferViews": views,
           "accessors": accessors}
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    path.write_bytes(struct.pack("<III", 0x46546C67, 2, 28 + len(text) + len(blob))
                     + struct.pack("<II", len(text), 0x4E4F534A) + text
                     + struct.pack("<II", len(blob), 0x004E4942) + blob)
    return path


def test_gltf_parts_uv_sets_transforms_strips_and_strides(tmp_path, run_cli):
    path = _hand_made_glb(tmp_path / "truck.glb")
    m = load_mesh(path)
    assert [(p.name, p.has_uvs, p.has_normals) for p in m.parts] == [
        ("cab", True, True), ("wheel", False, False)]
    assert m.n_faces == 3                                  # a strip of 4 is 2 triangles
    cab = m.triangle_part == 0
    # turned 90 degrees about z, then moved up by 2: (1, 0, 0) -> (0, 1, 2)
    np.testing.assert_allclose(m.positions[1], [0, 1, 2], atol=1e-6)
    np.testing.assert_allclose(m.normals[:4], np.tile([0, 0, 1], (4, 1)), atol=1e-6)
    np.testing.assert_allclose(m.uvs[:4], [[0, 0], [1, 0], [0, 1], [1, 1]], atol=1e-7)
    # the strip keeps one winding: both triangles face +z like the normals
    e = m.positions[m.faces[cab]]
    assert (np.cross(e[:, 1] - e[:, 0], e[:, 2] - e[:, 0])[:, 2] > 0).all()
    one = load_mesh(path, uv_set=1)
    np.testing.assert_allclose(one.uvs[:4], [[0, 0.5], [0.5, 0.5], [0, 1], [0.5, 1]],
                               atol=1e-4)
    res = run_cli("tangents", path, "-o", tmp_path / "t.glb", "--uv-set", "2")
    assert res.code == 4 and "TEXCOORD_2" in res.err and "0, 1" in res.err
    res = run_cli("tangents", path, "-o", tmp_path / "t.glb", "--uv-set", "1",
                  "--if-no-uvs", "skip")
    assert res.code == 0 and "left out: wheel" in res.out + res.err, res.err
    g = _glb(tmp_path / "t.glb")
    assert len(g["indices"]) == 2
    np.testing.assert_allclose(np.sort(g["TEXCOORD_0"][:, 0]), [0, 0, 0.5, 0.5], atol=1e-4)
    res = run_cli("tangents", path, "-o", tmp_path / "x.glb", "--part", "wheel",
                  "--if-no-uvs", "refuse")
    assert res.code == 4 and "no UVs" in res.err
    # a part answers to its node's name and to its mesh's
    res = run_cli("tangents", path, "-o", tmp_path / "c.glb", "--part", "cab_mesh")
    assert res.code == 0 and len(_glb(tmp_path / "c.glb")["indices"]) == 2
    res = run_cli("tangents", path, "-o", tmp_path / "c.glb", "--part", "door")
    assert res.code == 4 and "cab (mesh cab_mesh), wheel" in res.err


def test_formats_with_one_uv_set_refuse_another(tmp_path, run_cli, sphere_obj):
    res = run_cli("tangents", sphere_obj, "-o", tmp_path / "t.glb", "--uv-set", "1")
    assert res.code == 4 and "one UV set" in res.err


def test_regression_checks_compare_glb_tangents(tmp_path, run_cli, sphere_obj):
    from bakery.regress import compare

    golden = tmp_path / "golden.glb"
    assert run_cli("tangents", sphere_obj, "-o", golden).code == 0
    assert compare(golden, {"golden": golden}, "tangents").ok
    # the same mesh with its tangents turned: the mesh metric now fails on them
    data = bytearray(golden.read_bytes())
    g = _glb(golden)
    length = struct.unpack("<I", data[12:16])[0]
    doc = json.loads(data[20:20 + length])
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["TANGENT"]]
    start = 20 + length + 8 + doc["bufferViews"][acc["bufferView"]]["byteOffset"]
    turned = g["TANGENT"].copy()
    turned[0, 3] *= -1
    data[start:start + turned.nbytes] = turned.tobytes()
    (tmp_path / "turned.glb").write_bytes(bytes(data))
    res = compare(tmp_path / "turned.glb", {"golden": golden}, "tangents")
    assert not res.ok and "1 signs differ" in res.message
