"""Cube maps against the face table and the lat-long conventions (docs/conventions.md 6-8).

The expected directions are written here from the tables, independently of
bakery's implementation.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from support import (
    angle_deg,
    direction_env,
    table_face,
    table_face_centroid,
)

from bakery.errors import BakeError, UsageError
from bakery.ops import cube as cm

# ------------------------------------------------------------------ conventions

@pytest.mark.parametrize("longitude,x_at,z_at", [("unity", 0.5, 0.25), ("gltf", 0.5, 0.75),
                                                  ("openexr", 0.25, 0.5), ("cmft", 0.75, 0.5)])
def test_longitude_table(longitude, x_at, z_at):
    u, v = cm.direction_to_latlong(np.array([[1, 0, 0], [0, 0, 1], [0, 1, 0], [0, -1, 0]],
                                            np.float32), longitude)
    assert u[0] == pytest.approx(x_at, abs=1e-6) and u[1] == pytest.approx(z_at, abs=1e-6)
    assert v[0] == pytest.approx(0.5) and v[2] == 0.0 and v[3] == pytest.approx(1.0)


@pytest.mark.parametrize("longitude", cm.LONGITUDES)
def test_latlong_directions_invert_the_table(longitude):
    d = cm.latlong_texel_directions(64, 32, longitude)
    np.testing.assert_allclose(d, direction_env(64, 32, longitude), atol=2e-6)


def test_rotate_turns_the_environment_about_plus_y():
    # turning the environment by 90 degrees brings what was at +X to -Z (+X towards -Z)
    u0, v0 = cm.direction_to_latlong(np.array([1, 0, 0], np.float32))
    u1, v1 = cm.direction_to_latlong(np.array([0, 0, -1], np.float32), rotate=90.0)
    assert u1 == pytest.approx(u0, abs=1e-6) and v1 == pytest.approx(v0, abs=1e-6)


# ------------------------------------------------------------------ faces against the table

@pytest.mark.parametrize("longitude", cm.LONGITUDES)
@pytest.mark.parametrize("filter", ["bilinear", "supersample", "area"])
def test_direction_coloured_environment_decodes_to_the_face_table(longitude, filter):
    n = 16
    env = direction_env(512, 256, longitude)
    faces, ran = cm.latlong_to_cube(env, n, longitude=longitude, filter=filter)
    assert ran["filter"] == filter
    texel_deg = 90.0 / n
    for f in range(6):
        # an area (or supersampled) mean of directions points at the texel's centroid
        expected = table_face_centroid(f, n) if filter != "bilinear" else table_face(f, n)
        err = angle_deg(faces[f].astype(np.float64), expected)
        # area bins whole (reduced) source texels, about 4 per face texel and axis:
        # its boundary is resolved to about a tenth of a texel
        tol = 0.12 if filter == "area" else 0.05
        assert err.max() < tol * texel_deg, (f, err.max())


def test_face_table_round_trips_through_direction_to_face():
    n = 8
    for f in range(6):
        d = table_face(f, n)
        face, sc, tc = cm.direction_to_face(d.astype(np.float32))
        assert (face == f).all()
        t = 2 * (np.arange(n) + 0.5) / n - 1
        np.testing.assert_allclose(sc, np.broadcast_to(t[None, :], (n, n)), atol=1e-6)
        np.testing.assert_allclose(tc, np.broadcast_to(t[:, None], (n, n)), atol=1e-6)


def test_faces_on_edges_corners_and_poles_are_finite():
    dirs = np.array([[1, 1, 1], [-1, 1, -1], [1, -1, 0], [0, 1, 0], [0, -1, 0], [0, 0, 0],
                     [1e-30, 1, 0], [1, 1e-38, -1e-38]], np.float32)
    face, sc, tc = cm.direction_to_face(dirs)
    assert np.isfinite(sc).all() and np.isfinite(tc).all()
    assert face[3] == 2 and face[4] == 3 and face[5] == 4
    faces = np.random.default_rng(0).random((6, 4, 4, 3), dtype=np.float32)
    vals = cm.sample_cube(faces, dirs)
    assert np.isfinite(vals).all()


def test_sample_cube_is_seamless_across_an_edge():
    n = 32
    faces = np.stack([table_face(f, n) for f in range(6)]).astype(np.float32)
    # directions sweeping across the +X / +Z edge, and over a corner
    a = np.linspace(-0.2, 0.2, 401)
    d = np.stack([np.ones_like(a), 0.3 * np.ones_like(a), 1 + a], -1)
    vals = cm.sample_cube(faces, d)
    err = angle_deg(vals.astype(np.float64), d)
    assert err.max() < 0.2 * 90 / n  # a jump at the edge would be a whole texel
    corner = cm.sample_cube(faces, np.array([[1, 1, 1]], np.float32))
    assert angle_deg(corner.astype(np.float64), np.array([[1, 1, 1.0]]))[0] < 90 / n


def test_reflection_formula():
    v = np.array([[0, 0, 1], [0, 0, 1]], np.float32)
    n = np.array([[0, 0, 1], [0, math.sqrt(0.5), math.sqrt(0.5)]], np.float32)
    r = cm.reflect(v, n)
    np.testing.assert_allclose(r, [[0, 0, 1], [0, 1, 0]], atol=1e-6)


# ------------------------------------------------------------------ energy

@pytest.mark.parametrize("filter", cm.FILTERS)
def test_white_furnace_constant_environment_gives_exactly_constant_faces(filter):
    env = np.full((128, 256, 3), 0.7, np.float32)
    for n in (1, 7, 32, 128):
        faces, _ = cm.latlong_to_cube(env, n, filter=filter)
        assert (faces == np.float32(0.7)).all(), (filter, n)
        for level in cm.cube_mips(faces):
            assert (level == np.float32(0.7)).all()
    assert (cm.cube_to_latlong(faces, 64, samples=3) == np.float32(0.7)).all()


def smooth_env(w, h):
    d = cm.latlong_texel_directions(w, h).astype(np.float64)
    rng = np.random.default_rng(11)
    c = rng.normal(size=(4, 3))
    val = 1.0 + 0.3 * (d @ c[:3]) + 0.2 * (d[..., :1] * d[..., 1:2]) * c[3]
    return val.astype(np.float32)


@pytest.mark.parametrize("filter,n", [("bilinear", 64), ("supersample", 64), ("area", 32)])
def test_solid_angle_mean_is_kept_for_a_smooth_environment(filter, n):
    env = smooth_env(512, 256)
    faces, _ = cm.latlong_to_cube(env, n, filter=filter)
    np.testing.assert_allclose(cm.cube_mean(faces), cm.latlong_mean(env), rtol=1e-3)


def test_solid_angle_mean_is_kept_for_a_one_texel_checkerboard():
    y, x = np.mgrid[0:512, 0:1024]
    env = ((x + y) % 2).astype(np.float32)[..., None]
    faces, ran = cm.latlong_to_cube(env, 32)  # auto: the source is far finer
    assert ran["filter"] == "area"
    np.testing.assert_allclose(cm.cube_mean(faces), cm.latlong_mean(env), rtol=1e-3)


def test_texel_solid_angles_sum_to_4_pi():
    for n in (1, 2, 5, 64):
        assert 6 * cm.texel_solid_angles(n).sum() == pytest.approx(4 * np.pi, rel=1e-12)


def test_mips_keep_the_solid_angle_mean():
    faces, _ = cm.latlong_to_cube(smooth_env(256, 128), 16)
    base = cm.cube_mean(faces)
    levels = cm.cube_mips(faces)
    assert [lv.shape[1] for lv in levels] == [8, 4, 2, 1]
    for lv in levels:
        np.testing.assert_allclose(cm.cube_mean(lv), base, rtol=1e-6)


def test_auto_filter_choice():
    assert cm.auto_filter(4096, 1024) == ("bilinear", 0)
    assert cm.auto_filter(4096, 256)[0] == "area"
    assert cm.auto_filter(4096, 700) == ("supersample", 2)


# ------------------------------------------------------------------ stability

def test_one_texel_faces_and_a_2x1_source():
    env = np.array([[[1.0, 0, 0], [0, 1.0, 0]]], np.float32)
    for flt in cm.FILTERS:
        faces, _ = cm.latlong_to_cube(env, 1, filter=flt)
        assert faces.shape == (6, 1, 1, 3) and np.isfinite(faces).all()
    faces, _ = cm.latlong_to_cube(env, 8)
    assert np.isfinite(faces).all()


def test_non_2_to_1_sources_are_refused():
    with pytest.raises(BakeError, match="twice as wide"):
        cm.latlong_to_cube(np.zeros((100, 100, 3), np.float32), 8)
    cm.latlong_to_cube(np.zeros((100, 201, 3), np.float32), 8)  # within 1 percent: accepted


@pytest.mark.parametrize("radiance", [1e-30, 1e5, 1e30])
@pytest.mark.parametrize("filter", ["bilinear", "supersample", "area"])
def test_extreme_radiance(radiance, filter):
    env = smooth_env(256, 128) * np.float32(radiance)
    faces, _ = cm.latlong_to_cube(env, 16, filter=filter)
    assert np.isfinite(faces).all() and (faces > 0).all()
    np.testing.assert_allclose(cm.cube_mean(faces), cm.latlong_mean(env), rtol=2e-3)


def test_a_sun_keeps_its_energy_with_the_area_filter():
    env = np.full((512, 1024, 3), 0.1, np.float32)
    env[100:103, 300:303] = 1e5
    faces, _ = cm.latlong_to_cube(env, 32, filter="area")
    # the area filter integrates with taps about one source texel apart: a sun of a few
    # texels keeps its energy within the quadrature error (about 1 percent), not exactly
    assert np.isfinite(faces).all() and faces.max() < 1e5
    np.testing.assert_allclose(cm.cube_mean(faces), cm.latlong_mean(env), rtol=1.5e-2)


@pytest.mark.parametrize("bad", [{"size": 0}, {"size": 10**6}, {"filter": "cubic"},
                                 {"longitude": "blender"}, {"rotate": float("nan")},
                                 {"samples": 0, "filter": "supersample"}])
def test_bad_parameters_are_refused(bad):
    """The cubemap declaration checks them (the op itself takes them as given)."""
    from bakery.registry import OPS

    kw = {"size": 4}
    kw.update(bad)
    with pytest.raises(UsageError):
        OPS["cubemap"].parameters(**kw)


# ------------------------------------------------------------------ layouts

CELL = {  # face -> (column, row) in each layout, written from DirectXTex texassemble
    "hcross": [(2, 1), (0, 1), (1, 0), (1, 2), (1, 1), (3, 1)],
    "vcross": [(2, 1), (0, 1), (1, 0), (1, 2), (1, 1), (1, 3)],
    "vcross-fnz": [(2, 1), (0, 1), (1, 0), (1, 2), (1, 1), (1, 3)],
    "strip": [(i, 0) for i in range(6)],
    "vstrip": [(0, i) for i in range(6)],
}


@pytest.mark.parametrize("layout", list(CELL))
def test_layout_cells_hold_the_right_faces(layout):
    n = 8
    faces = np.stack([table_face(f, n) for f in range(6)]).astype(np.float32)
    img = cm.assemble(faces, layout)
    for f, (cx, cy) in enumerate(CELL[layout]):
        cell = img[cy * n:(cy + 1) * n, cx * n:(cx + 1) * n]
        expected = table_face(f, n)
        if layout == "vcross-fnz" and f == 5:
            expected = expected[::-1, ::-1]  # -Z turned 180 degrees
        np.testing.assert_allclose(cell, expected, atol=1e-6)
    np.testing.assert_array_equal(cm.split(img, layout), faces)


def test_crosses_are_seamless_where_faces_touch():
    n = 16
    faces = np.stack([table_face(f, n) for f in range(6)]).astype(np.float32)
    img = cm.assemble(faces, "hcross")
    row = img[n + n // 2]  # the middle row across -X +Z +X -Z
    steps = angle_deg(row[1:].astype(np.float64), row[:-1].astype(np.float64))
    assert steps.max() < 2 * 90 / n
    fnz = cm.assemble(faces, "vcross-fnz")
    col = fnz[:, n + n // 2]  # +Y +Z -Y -Z down the middle column
    assert angle_deg(col[1:].astype(np.float64), col[:-1].astype(np.float64)).max() < 2 * 90 / n


def test_detect_layout():
    assert cm.detect_layout(300, 400) == "hcross"
    assert cm.detect_layout(400, 300) == "vcross"
    assert cm.detect_layout(10, 60) == "strip"
    assert cm.detect_layout(60, 10) == "vstrip"
    with pytest.raises(BakeError, match="neither a cross"):
        cm.detect_layout(10, 10)


def test_cube_to_latlong_recovers_a_direction_environment():
    n = 64
    faces = np.stack([table_face(f, n) for f in range(6)]).astype(np.float32)
    for conv in cm.LONGITUDES:
        img = cm.cube_to_latlong(faces, 128, longitude=conv, samples=1)
        err = angle_deg(img.astype(np.float64), direction_env(128, 64, conv).astype(np.float64))
        assert err.max() < 0.1 * 90 / n


@pytest.mark.parametrize("flt", ["bilinear", "supersample", "area"])
def test_a_sampler_handed_over_gives_the_faces_of_the_image(flt):
    from bakery.ops import cube as cm

    rng = np.random.default_rng(4)
    img = rng.random((64, 128, 3), dtype=np.float32)
    want, _ = cm.latlong_to_cube(img, 16, longitude="gltf", rotate=30.0, filter=flt)
    sampler = cm.LatLongSampler(img.copy(), "gltf", 30.0)
    got, _ = cm.latlong_to_cube(sampler, 16, longitude="gltf", rotate=30.0, filter=flt)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(sampler.image, img)
    with pytest.raises(UsageError, match="another longitude"):
        cm.latlong_to_cube(sampler, 16, longitude="unity", rotate=30.0)


@pytest.mark.parametrize("flt,n", [("bilinear", 16), ("bilinear", 520), ("supersample", 12),
                                   ("area", 8)])
def test_faces_made_one_at_a_time_equal_the_whole_cube(flt, n):
    # n = 520 takes the block-by-block taps (beyond the cached-taps size), 16 the cache
    rng = np.random.default_rng(5)
    img = rng.random((64, 128, 3), dtype=np.float32)
    want, ran_whole = cm.latlong_to_cube(img, n, longitude="openexr", rotate=-20.0,
                                         filter=flt)
    ran, faces = cm.latlong_to_cube_faces(cm.LatLongSampler(img, "openexr", -20.0), n,
                                          longitude="openexr", rotate=-20.0, filter=flt)
    got = list(faces)
    assert ran == ran_whole and len(got) == 6
    for f in range(6):
        np.testing.assert_array_equal(got[f], want[f])
    total = sum(cm.face_sum(face) for face in got) / (4 * np.pi)
    np.testing.assert_allclose(total, cm.cube_mean(want), rtol=1e-12)


def test_a_float16_sampler_samples_the_half_values_exactly():
    rng = np.random.default_rng(6)
    half = (rng.random((32, 64, 3)) * 100).astype(np.float16)
    half[0], half[-1] = half[0, 0], half[-1, 0]     # pole rows whose mean is a half value
    wide = cm.LatLongSampler(half.astype(np.float32))
    narrow = cm.LatLongSampler.allocate(32, 64, 3, np.float16)
    narrow.image[...] = half
    narrow.finish()
    assert narrow.flat.dtype == np.float16 and narrow.flat.nbytes * 2 == wide.flat.nbytes
    # every tap widened exactly: the same faces as from a float32 copy, at every filter
    for flt in ("bilinear", "supersample", "area"):
        np.testing.assert_array_equal(cm.latlong_to_cube(narrow, 12, filter=flt)[0],
                                      cm.latlong_to_cube(wide, 12, filter=flt)[0])
    # at the poles: the half-rounded row mean (the one +Y texel of a 1-texel cube looks
    # straight up)
    half = (rng.random((32, 64, 3)) * 100).astype(np.float16)
    narrow.image[...] = half
    narrow.finish()
    top = cm.latlong_to_cube(narrow, 1, filter="bilinear")[0][2, 0, 0]
    want = half[0].astype(np.float64).mean(axis=0).astype(np.float16).astype(np.float32)
    np.testing.assert_array_equal(top, want)


def test_texel_solid_angles_by_blocks_match_the_closed_form():
    for n in (1, 127, 128, 129, 300):
        e = 2.0 * np.arange(n + 1, dtype=np.float64) / n - 1.0
        a, b = e[None, :], e[:, None]
        f = np.arctan2(a * b, np.sqrt(a * a + b * b + 1.0))
        want = f[1:, 1:] - f[1:, :-1] - f[:-1, 1:] + f[:-1, :-1]
        np.testing.assert_array_equal(cm.texel_solid_angles(n), want)
        assert cm.texel_solid_angles(n, np.float32).dtype == np.float32


def test_the_error_figures_percentile_is_numpys():
    from bakery.ops.stats import percentile

    rng = np.random.default_rng(14)
    for n in (1, 2, 7, 1000, 65537):
        values = rng.random(n, dtype=np.float32)
        for q in (0, 50, 99, 100):
            assert percentile(values, q) == pytest.approx(float(np.percentile(values, q)),
                                                          rel=1e-7, abs=1e-12)
    with pytest.raises(ValueError):
        percentile(np.zeros(0), 99)
