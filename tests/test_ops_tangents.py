"""MikkTSpace (bakery.ops.tangents): each rule on a fixture with a known answer, then the
reference and Blender as oracles when they are available (they skip cleanly otherwise)."""

from __future__ import annotations

import numpy as np
import pytest
import tangent_fixtures as tf
from mikk_reference import library, reference_tangents
from support import assets_or_skip

from bakery.ops.tangents import as_polygons, compute_tangents, mikktspace


def _used(polys):
    used = np.ones(polys.shape, bool)
    used[:, 3] = polys[:, 3] >= 0
    return used


def _tangents(name):
    p, uv, n, polys = tf.ALL[name]()
    return mikktspace(p, n, uv, polys), polys


# ----------------------------------------------------------------------------- the rules

@pytest.mark.parametrize("quads", [False, True])
def test_flat_grid_frames_follow_u_with_positive_sign(quads):
    p, uv, n, polys = tf.quad_grid(4, quads, 0.0)
    out = mikktspace(p, n, uv, polys)
    used = _used(polys)
    np.testing.assert_allclose(out.tangent[used], np.tile([1, 0, 0], (used.sum(), 1)),
                               atol=1e-6)
    assert (out.sign[used] == 1).all()


def test_one_uv_index_per_corner_gives_the_indexed_mesh_frames_bit_for_bit():
    # rule 1: corners are welded by value, not by index
    a, polys = _tangents("grid_quads")
    b, _ = _tangents("per_corner_grid")
    used = _used(polys)
    assert np.array_equal(a.tangent[used].view(np.uint32), b.tangent[used].view(np.uint32))
    assert np.array_equal(a.sign[used], b.sign[used])


def test_islands_touching_at_a_point_get_one_frame_each():
    out, _ = _tangents("touching_islands")
    # the shared centre vertex (corner 0 of both) keeps each triangle's own tangent
    np.testing.assert_allclose(out.tangent[0, 0], [1, 0, 0], atol=1e-6)
    np.testing.assert_allclose(out.tangent[1, 0], [-1, 0, 0], atol=1e-6)


def test_orientation_alternating_around_a_vertex_splits_the_fan():
    out, _ = _tangents("alternating_fan")
    signs = out.sign[:, 0]
    assert list(signs) == [1, -1, 1, -1, 1, -1]
    # mirrored triangles: dP/du = -x; others +x; each keeps its own at the centre
    np.testing.assert_allclose(out.tangent[0::2, 0], np.tile([1, 0, 0], (3, 1)), atol=1e-6)
    np.testing.assert_allclose(out.tangent[1::2, 0], np.tile([-1, 0, 0], (3, 1)), atol=1e-6)


def test_zero_uv_area_faces_take_their_neighbours_frame():
    out, polys = _tangents("zero_uv_strip")
    assert out.counts["corners_unreached"] == 0
    assert (out.sign[_used(polys)] == 1).all()
    # each corner of the zero-area triangle 2 has the frame of a good corner on its vertex
    for k in range(3):
        v = polys[2, k]
        others = [(f, j) for f in range(len(polys)) for j in range(3)
                  if f != 2 and polys[f, j] == v]
        assert any(np.array_equal(out.tangent[2, k], out.tangent[o]) for o in others), k


def test_degenerate_faces_copy_a_good_corner_on_the_same_vertex():
    p, uv, n, polys = tf.degenerate_faces()
    out = mikktspace(p, n, uv, polys)
    assert out.counts["degenerate_triangles"] == 2
    # corner 2 of the first extra triangle is vertex 4, shared with good triangles
    good = [(f, k) for f in range(len(polys) - 2) for k in range(3) if polys[f, k] == 4]
    assert np.array_equal(out.tangent[-2, 2], out.tangent[good[0]])
    assert np.isfinite(out.tangent).all()


def test_unreached_corners_get_the_reference_default():
    p, uv, n, polys = tf.quad_grid(2, quads=False)
    out = mikktspace(p, n, np.full_like(uv, 0.5), polys)      # no triangle has UV area
    used = _used(polys)
    assert out.counts["corners_unreached"] == used.sum()
    np.testing.assert_array_equal(out.tangent[used], np.tile([1, 0, 0], (used.sum(), 1)))
    assert (out.sign[used] == -1).all()


def test_mirrored_halves_flip_the_sign_and_keep_the_bitangent_along_v():
    p, uv, n, polys = tf.mirrored_halves()
    out = mikktspace(p, n, uv, polys)
    half = len(polys) // 2
    right, left = slice(0, half), slice(half, None)
    used = _used(polys)
    assert (out.sign[right][used[right]] == 1).all() and (out.sign[left][used[left]] == -1).all()
    np.testing.assert_allclose(out.tangent[left][used[left]][:, 0], -1, atol=1e-6)
    frames = compute_tangents(p, polys[:, :3], uv, n)
    np.testing.assert_allclose(frames.bitangent.reshape(-1, 3)[:, 1], 1, atol=1e-6)


def test_quads_are_order_independent():
    # rule 3: the split along the shorter UV diagonal makes a quad's frames independent of
    # the corner it starts at; a fixed 0-2 split would not be
    p, uv, n, polys = tf.skewed_quad()
    base = mikktspace(p, n, uv, polys)
    for shift in (1, 2, 3):
        rolled = np.roll(polys[0], -shift)[None]
        out = mikktspace(p, n, uv, rolled)
        np.testing.assert_array_equal(np.roll(out.tangent[0], shift, axis=0), base.tangent[0])
    as_triangles = mikktspace(p, n, uv, as_polygons(np.array([[0, 1, 2], [0, 2, 3]])))
    assert not np.allclose(as_triangles.tangent[0, 1], base.tangent[0, 1], atol=1e-3) or \
        not np.allclose(as_triangles.tangent[1, 2], base.tangent[0, 3], atol=1e-3)


def test_quads_and_their_triangles_agree_where_the_uv_map_is_affine():
    q = tf.quad_grid(4, True, 0.3)
    t = tf.quad_grid(4, False, 0.3)
    a = mikktspace(q[0], q[2], q[1], q[3])
    b = mikktspace(t[0], t[2], t[1], t[3])
    # per vertex, the quad mesh's tangent and the triangle mesh's agree to a few degrees
    # (the quads average both halves at the shared corners)
    va = np.zeros((len(q[0]), 3))
    vb = np.zeros((len(q[0]), 3))
    va[q[3][_used(q[3])]] = a.tangent[_used(q[3])]
    vb[t[3][_used(t[3])]] = b.tangent[_used(t[3])]
    cos = np.einsum("ij,ij->i", va, vb)
    assert cos.min() > np.cos(np.radians(5))


def test_torus_tangents_follow_the_major_circle():
    p, uv, n, polys = tf.torus()
    out = mikktspace(p, n, uv, polys)
    used = _used(polys)
    vert = polys[used]
    a = 2 * np.pi * uv[vert, 0]
    expected = np.stack([-np.sin(a), np.cos(a), np.zeros_like(a)], 1)
    cos = np.einsum("ij,ij->i", out.tangent[used], expected)
    assert cos.min() > np.cos(np.radians(8))                  # 24 segments: facets
    assert (out.sign[used] == 1).all()


def test_bad_input_gives_finite_frames():
    # every face degenerate, non-manifold edges, repeated indices: finite, counted
    rng = np.random.default_rng(3)
    p = rng.integers(0, 2, (12, 3)).astype(float)
    polys = np.full((30, 4), -1)
    polys[:, :3] = rng.integers(0, 12, (30, 3))
    n = np.tile([0.0, 0.0, 1.0], (12, 1))
    out = mikktspace(p, n, rng.random((12, 2)), polys)
    assert np.isfinite(out.tangent).all() and set(np.unique(out.sign)) <= {-1.0, 1.0}
    same = mikktspace(np.zeros((3, 3)), n[:3], np.zeros((3, 2)), np.array([[0, 1, 2, -1]]))
    assert same.counts["degenerate_triangles"] == 1 and np.isfinite(same.tangent).all()


# ----------------------------------------------------------------------------- the reference

REFERENCE = library()
needs_reference = pytest.mark.skipif(REFERENCE is None, reason="set BAKERY_MIKKTSPACE_LIB to "
                                     "a compiled mikktspace.c (tests/mikk_reference.py)")


def _bit_identical(p, uv, n, polys):
    ours = mikktspace(p, n, uv, polys)
    ref_t, ref_s = reference_tangents(REFERENCE, p, n, uv, polys)
    used = _used(polys)
    return (np.array_equal(ours.tangent[used].view(np.uint32), ref_t[used].view(np.uint32))
            and np.array_equal(ours.sign[used], ref_s[used]))


@needs_reference
@pytest.mark.parametrize("name", sorted(tf.ALL))
def test_fixtures_are_bit_identical_to_the_reference(name):
    assert _bit_identical(*tf.ALL[name]())


@needs_reference
def test_adversarial_random_meshes_are_bit_identical_to_the_reference():
    # tiny value sets: welding, degenerate, zero-UV, non-manifold and quad cases all occur
    for seed in range(150):
        rng = np.random.default_rng(seed)
        nv = int(rng.integers(3, 60))
        p = (rng.integers(0, 4, (nv, 3)) * 0.5 * rng.choice([-1.0, 1.0], (nv, 3)))
        uv = rng.integers(0, 3, (nv, 2)) * 0.25
        n = rng.normal(size=(nv, 3))
        n[rng.random(nv) < 0.5] = (0, 0, 1)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        polys = np.full((int(rng.integers(1, 80)), 4), -1)
        for i in range(len(polys)):
            k = 4 if rng.random() < 0.4 else 3
            polys[i, :k] = rng.choice(nv, k, replace=nv < 4 or rng.random() < 0.1)
        assert _bit_identical(p, uv, n, polys), seed


def _asset(name):
    """A shared asset as (positions, uvs, normals, polygons)."""
    from bakery.io.meshes import load_mesh
    from bakery.ops.meshgeom import vertex_normals

    m = load_mesh(assets_or_skip("meshes", name))
    n = m.normals if m.normals is not None else vertex_normals(m.positions, m.faces)
    polys = m.polygons if m.polygons is not None else as_polygons(m.faces)
    return m.positions, m.uvs, n, polys


REAL = ["spot.obj", "fuze.obj", "Duck.glb"]


@needs_reference
@pytest.mark.parametrize("name", REAL)
def test_real_meshes_are_bit_identical_to_the_reference(name):
    assert _bit_identical(*_asset(name))


# ----------------------------------------------------------------------------- Blender

def _blender():
    from bakery.bench.blender import blender_python

    return blender_python()


BLENDER = _blender()
needs_blender = pytest.mark.skipif(BLENDER is None, reason="bpy not installed (set "
                                   "BAKERY_BPY_PYTHON: bakery/bench/blender.py)")


@needs_blender
@pytest.mark.parametrize("name", sorted(tf.ALL))
def test_fixtures_agree_with_blender(name):
    from bakery.bench.blender import compare_with_blender

    p, uv, n, polys = tf.ALL[name]()
    res = compare_with_blender(BLENDER, p, uv, n, polys)
    assert res["max_deg"] < 0.01 and res["sign_agreement"] == 1.0, res


@needs_blender
@pytest.mark.parametrize("name", REAL)
def test_real_meshes_agree_with_blender(name):
    from bakery.bench.blender import compare_with_blender

    res = compare_with_blender(BLENDER, *_asset(name))
    assert res["max_deg"] < 0.01 and res["sign_agreement"] == 1.0, res


# ----------------------------------------------------------------------------- compile once

def test_every_kernel_is_cached_on_disk():
    # a fresh process (and every -j worker) loads the compiled kernels instead of compiling
    from numba.core.dispatcher import Dispatcher

    from bakery.ops import _kernels, _mikktspace

    for module in (_mikktspace, _kernels):
        kernels = [v for v in vars(module).values() if isinstance(v, Dispatcher)]
        assert kernels
        for k in kernels:
            assert type(k._cache).__name__ != "NullCache", k.__name__


def test_corners_crowding_one_position_are_refused_before_the_quadratic_work():
    """A fanned n-gon of 100,000 corners (10^10 corner pairs at its first corner) and
    300,000 stacked copies of one triangle: refused at once, naming the mesh."""
    from bakery.errors import BakeError
    from bakery.ops.tangents import shared_corner_pairs

    n = 100_000
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pos = np.stack([np.cos(a), np.sin(a), np.zeros(n)], 1)
    k = np.arange(1, n - 1)
    fan = np.stack([np.zeros_like(k), k, k + 1], 1)
    up = np.tile([0.0, 0.0, 1.0], (n, 1))
    with pytest.raises(BakeError, match="up to 99,998 triangle corners share one position") \
            as err:
        compute_tangents(pos, fan, pos[:, :2], up, source="ngon.obj")
    assert err.value.where == "ngon.obj"
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    with pytest.raises(BakeError, match="300,000 triangle corners"):
        compute_tangents(tri, np.tile([0, 1, 2], (300_000, 1)), tri[:, :2], up[:3])
    # a closed mesh: a few corners per position (its poles more), far below the limit
    from support import uv_sphere

    m = uv_sphere(48, 24)
    corners = np.float32(m.positions[m.faces].reshape(-1, 3))
    pairs, most = shared_corner_pairs(corners)
    assert most <= 2 * 48 and pairs < 64 * len(corners)


def test_cached_kernels_load_without_numba_typing_tables():
    """A fresh process finds the mesh kernels in numba's disk cache and runs a bake with
    them without filling numba's typing tables (their refresh, which only a compile needs,
    imports numba.np.arraymath and scipy.linalg: some 0.5 s of CPU) and compiles nothing."""
    import subprocess
    import sys

    fill = "from bakery.ops import raster, tangents\nraster.compile_kernels()\n" \
           "tangents.compile_kernels()\n"
    subprocess.run([sys.executable, "-c", fill], check=True, timeout=1800)   # cache filled
    probe = (
        "import sys\nimport numpy as np\n"
        "from bakery.ops import objectspace, raster, tangents\n"
        "from bakery.ops.tangents import compute_tangents\n"
        "print(raster.kernels_cached() and tangents.kernels_cached())\n"
        "raster.compile_kernels(); tangents.compile_kernels()\n"
        "p = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0.0]])\n"
        "f = np.array([[0, 1, 2], [0, 2, 3]])\n"
        "n = np.tile([0, 0, 1.0], (4, 1))\n"
        "frames = compute_tangents(p, f, p[:, :2], n)\n"
        "r = raster.rasterize(p[:, :2], f, 8, 8)\n"
        "ts = np.zeros((8, 8, 3), np.float32); ts[..., 2] = 1\n"
        "obj = objectspace.tangent_to_object(ts, r, frames)\n"
        "print(bool(np.allclose(obj[r.coverage], [0, 0, 1])))\n"
        "print('numba.np.arraymath' in sys.modules)\n")
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=False, timeout=600)
    assert res.returncode == 0, res.stderr
    assert res.stdout.split() == ["True", "True", "False"]
