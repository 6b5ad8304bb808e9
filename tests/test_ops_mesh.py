"""Tangent frames, rasterisation, object space and displacement on analytic meshes."""

from __future__ import annotations

import numpy as np
import pytest
from support import plane, sphere_frames_at, uv_sphere

from bakery.bench.reference_raster import numpy_rasterize
from bakery.ops import normals as nm
from bakery.ops import objectspace as osp
from bakery.ops import raster as rs
from bakery.ops.displace import displace, subdivide_to_edge
from bakery.ops.meshgeom import vertex_normals, weld_by_position
from bakery.ops.padding import pad
from bakery.ops.tangents import compute_tangents
from bakery.ops.vectors import unit_vectors
from bakery.registry import OPS
from bakery.values import parse_axes


def angle(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1),
                                 np.sum(a * b, axis=-1)))


# ------------------------------------------------------------------ tangents

def test_plane_tangents_follow_u_and_mirroring_flips_handedness():
    for mirrored, t_expected, sign in [(False, [1, 0, 0], 1), (True, [-1, 0, 0], -1)]:
        m = plane(mirrored=mirrored)
        f = compute_tangents(m.positions, m.faces, m.uvs, m.normals)
        np.testing.assert_allclose(f.tangent.reshape(-1, 3), np.tile(t_expected, (f.tangent.size // 3, 1)),
                                   atol=1e-6)   # MikkTSpace computes in float32
        assert (f.sign == sign).all()
        # B = w (N x T) points along +v (+y) in both cases
        np.testing.assert_allclose(f.bitangent.reshape(-1, 3)[:, 1], 1.0, atol=1e-6)


def test_uv_sphere_frames_are_orthonormal_and_match_the_analytic_frame():
    m = uv_sphere()
    f = compute_tangents(m.positions, m.faces, m.uvs, m.normals)
    t, b, n = f.tangent.reshape(-1, 3), f.bitangent.reshape(-1, 3), f.normal.reshape(-1, 3)
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1, atol=1e-6)
    np.testing.assert_allclose(np.einsum("ij,ij->i", t, n), 0, atol=1e-6)
    assert (f.sign == 1).all()
    uv = m.uvs[m.faces].reshape(-1, 2)
    at, ab, _ = sphere_frames_at(uv)
    away = (uv[:, 1] > 0.05) & (uv[:, 1] < 0.95)  # the poles' frames are undefined
    assert angle(t[away], at[away]).max() < 3.0
    assert angle(b[away], ab[away]).max() < 3.0


def test_degenerate_uvs_and_triangles_get_finite_frames():
    m = plane(n=2)
    uvs = m.uvs.copy()
    uvs[:] = 0.5  # every UV triangle has zero area
    positions = m.positions.copy()
    positions[4] = positions[0]  # and a collapsed 3D triangle or two
    f = compute_tangents(positions, m.faces, uvs, m.normals)
    assert np.isfinite(f.tangent).all() and np.isfinite(f.bitangent).all()
    np.testing.assert_allclose(np.einsum("fki,fki->fk", f.tangent, f.normal), 0, atol=1e-6)


# ------------------------------------------------------------------ raster

@pytest.mark.parametrize("rasterize", [rs.rasterize, numpy_rasterize],
                         ids=["kernel", "numpy reference"])
def test_raster_covers_texel_centres_and_barycentrics_interpolate_uv(rasterize):
    m = plane(n=3)
    r = rasterize(m.uvs, m.faces, 16, 16)
    assert r.coverage.all() and (r.kind == rs.COVER_CENTRE).all()
    uv = rs.interpolate(r, m.uvs[m.faces])
    x = (np.arange(16) + 0.5) / 16
    np.testing.assert_allclose(uv[..., 0], np.broadcast_to(x[None, :], (16, 16)), atol=1e-6)
    np.testing.assert_allclose(uv[..., 1], np.broadcast_to(1 - x[:, None], (16, 16)), atol=1e-6)


def test_numba_and_numpy_rasterisers_agree():
    m = uv_sphere(24, 12)
    a = rs.rasterize(m.uvs * 0.9 + 0.03, m.faces, 64, 48)
    b = numpy_rasterize(m.uvs * 0.9 + 0.03, m.faces, 64, 48)
    np.testing.assert_array_equal(a.triangle, b.triangle)
    np.testing.assert_allclose(a.bary, b.bary, atol=1e-6)


def test_conservative_coverage_keeps_thin_charts():
    uvs = np.array([[0.1, 0.5], [0.9, 0.5], [0.9, 0.501]])  # a sliver thinner than a texel
    faces = np.array([[0, 1, 2]])
    r = rs.rasterize(uvs, faces, 32, 32)
    assert r.coverage.sum() >= 20 and (r.kind == rs.COVER_CONSERVATIVE).any()
    assert (r.bary[r.coverage] >= 0).all()
    off = rs.rasterize(uvs, faces, 32, 32, conservative=False)
    assert off.coverage.sum() < r.coverage.sum()


def test_overlapping_charts_later_triangle_wins_and_outside_uvs_are_clipped():
    uvs = np.array([[0, 0], [1, 0], [0, 1], [-1, -1], [3, -1], [-1, 3.0]])
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    r = rs.rasterize(uvs, faces, 8, 8)
    assert (r.triangle == 1).all()


def test_padding_fills_nearest_within_distance():
    img = np.zeros((1, 10, 1), np.float32)
    cov = np.zeros((1, 10), bool)
    img[0, 4] = 7.0
    cov[0, 4] = True
    out, filled = pad(img, cov, 2)
    np.testing.assert_array_equal(out[0, :, 0], [0, 0, 7, 7, 7, 7, 7, 0, 0, 0])
    assert filled.sum() == 5


# ------------------------------------------------------------------ object space

def sphere_bake(size=128, tangent_normals=None):
    m = uv_sphere(96, 48)
    f = compute_tangents(m.positions, m.faces, m.uvs, m.normals)
    r = rs.rasterize(m.uvs, m.faces, size, size)
    t, b, n = osp.texel_frames(r, f)
    ts = tangent_normals
    if ts is None:
        ts = np.zeros((size, size, 3), np.float32)
        ts[..., 2] = 1
    return m, r, (t, b, n), osp.tangent_to_object(ts, r, f)


def test_flat_height_gives_the_interpolated_normal():
    _, r, (_, _, n), obj = sphere_bake()
    cov = r.coverage
    assert angle(obj[cov], n[cov]).max() < 1e-3


def test_sphere_with_analytic_height_matches_the_analytic_perturbed_normal():
    size = 256
    t = (np.arange(size) + 0.5) / size
    u, v = t[None, :], 1 - t[:, None]
    amp, k = 0.002, 6
    hgt = (amp * np.sin(2 * np.pi * k * u) * np.ones_like(v)).astype(np.float32)
    ts, _ = nm.height_to_normals(hgt, OPS["normal"].parameters(scale=1.0, border="wrap"))
    m, r, _, obj = sphere_bake(size, ts)
    cov = r.coverage
    uv = rs.interpolate(r, m.uvs[m.faces])
    at, ab, an = sphere_frames_at(uv.astype(np.float64))
    dhdu = amp * 2 * np.pi * k * np.cos(2 * np.pi * k * uv[..., 0])
    exact_ts = np.stack([-dhdu, np.zeros_like(dhdu), np.ones_like(dhdu)], -1)
    exact_ts /= np.linalg.norm(exact_ts, axis=-1, keepdims=True)
    exact = exact_ts[..., :1] * at + exact_ts[..., 1:2] * ab + exact_ts[..., 2:] * an
    band = cov & (uv[..., 1] > 0.1) & (uv[..., 1] < 0.9)
    err = angle(obj[band], exact[band])
    assert err.mean() < 0.5 and err.max() < 3.0


def test_tangent_to_object_and_back_is_unchanged():
    rng = np.random.default_rng(3)
    ts = rng.normal(size=(128, 128, 3)).astype(np.float32)
    ts[..., 2] = np.abs(ts[..., 2]) + 0.5
    ts = unit_vectors(ts)
    _, r, (t, b, n), obj = sphere_bake(128, ts)
    back = osp.object_to_tangent(obj, t, b, n, r.coverage)
    cov = r.coverage
    assert angle(back[cov], ts[cov]).max() < 1e-2


def test_axes_swizzle():
    n = np.array([[[0.1, 0.2, 0.97]]], np.float32)
    np.testing.assert_allclose(osp.swizzle(n, parse_axes("x,z,-y")), [[[0.1, 0.97, -0.2]]])
    with pytest.raises(Exception, match="once each"):
        parse_axes("x,x,z")


# ------------------------------------------------------------------ displacement

def test_sphere_displaced_by_a_constant_has_the_expected_radius():
    m = uv_sphere()
    h = np.full((8, 8), 0.25, np.float32)
    moved, normals, _ = displace(m.positions, m.faces, m.uvs, h, scale=2.0, midlevel=0.05)
    np.testing.assert_allclose(np.linalg.norm(moved, axis=1), 1.0 + 2.0 * 0.2, rtol=1e-3)
    assert np.isfinite(normals).all()


def test_seams_do_not_open_even_with_a_discontinuous_height():
    m = uv_sphere()
    h = np.tile(np.linspace(0, 1, 64, dtype=np.float32), (32, 1))  # 0 at u = 0, 1 at u = 1
    moved, _, _ = displace(m.positions, m.faces, m.uvs, h, scale=0.3)
    groups = weld_by_position(m.positions)
    for g in np.unique(groups):
        members = np.flatnonzero(groups == g)
        if len(members) > 1:
            assert np.ptp(moved[members], axis=0).max() < 1e-12


def test_welded_normals_ignore_uv_seams():
    m = uv_sphere()
    n = vertex_normals(m.positions, m.faces, weld=True)
    assert angle(n, m.positions).max() < 1.0


def test_subdivision_interpolates_uvs():
    m = plane(n=1)
    p, f, uv = subdivide_to_edge(m.positions, m.faces, m.uvs, 0.3)
    edges = np.linalg.norm(p[f[:, [1, 2, 0]]] - p[f], axis=2)
    assert edges.max() <= 0.3 and len(f) == 2 * 4**3
    np.testing.assert_allclose(uv[:, 0], p[:, 0], atol=1e-12)


# ------------------------------------------------------------------ stability

@pytest.mark.parametrize("case", ["offset", "tiny", "one_triangle", "duplicates", "no_normals"])
def test_unusual_meshes_bake_finite(case):
    m = uv_sphere(16, 8)
    positions, faces, uvs, normals = m.positions.copy(), m.faces, m.uvs, m.normals
    if case == "offset":
        positions += 1e6
    elif case == "tiny":
        positions *= 1e-6
    elif case == "one_triangle":
        faces = faces[10:11]
    elif case == "duplicates":
        faces = np.concatenate([faces, faces])
    if case in ("offset", "tiny", "no_normals"):
        normals = vertex_normals(positions, faces)
    f = compute_tangents(positions, faces, uvs, normals)
    r = rs.rasterize(uvs, faces, 32, 32)
    obj = osp.tangent_to_object(np.dstack([np.zeros((32, 32, 2)), np.ones((32, 32, 1))])
                                .astype(np.float32), r, f)
    assert np.isfinite(obj).all()
    assert np.isfinite(displace(positions, faces, uvs, np.ones((4, 4), np.float32),
                                scale=1e-3 * np.ptp(positions))[0]).all()


def test_tiled_padding_fills_what_the_whole_map_transform_fills():
    from scipy import ndimage

    rng = np.random.default_rng(2)
    cov = ndimage.binary_dilation(rng.random((700, 530)) > 0.9995, iterations=9)
    yy, xx = np.mgrid[0:700, 0:530]
    img = np.stack([yy, xx, np.zeros_like(yy)], -1).astype(np.float32)   # value = position
    dist = ndimage.distance_transform_edt(~cov)
    for texels in (1, 5, 16, 40):
        out, filled = pad(img, cov, texels)
        np.testing.assert_array_equal(filled, cov | (dist <= texels))
        # every filled texel took a covered texel at exactly the nearest distance
        ys, xs = np.nonzero(filled & ~cov)
        sy, sx = out[ys, xs, 0].astype(int), out[ys, xs, 1].astype(int)
        assert cov[sy, sx].all()
        np.testing.assert_allclose(np.hypot(sy - ys, sx - xs), dist[ys, xs], atol=1e-9)


def test_raster_refuses_stacked_faces_before_drawing():
    """300,000 copies of a triangle spanning the map: 2e10 texel tests (minutes) refused at
    once, naming the mesh; the same triangle 60 times over is drawn."""
    from bakery.errors import BakeError

    uv = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(BakeError, match="cover the 256 x 256 map") as err:
        rs.rasterize(uv, np.tile([0, 1, 2], (300_000, 1)), 256, 256, source="s.obj")
    assert err.value.where == "s.obj"
    r = rs.rasterize(uv, np.tile([0, 1, 2], (60, 1)), 64, 64)
    assert (r.triangle == 59).sum() > 64 * 64 // 3
