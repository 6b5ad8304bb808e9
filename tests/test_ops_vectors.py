"""bakery.ops.vectors: the one normaliser, bit for bit what each of its callers needs."""

import numpy as np
import pytest

from bakery.ops.vectors import MIN_LENGTH, unit_vectors


def _vectors(dtype, shape=(20000, 3)):
    rng = np.random.default_rng(3)
    v = rng.standard_normal(shape) * rng.uniform(1e-6, 1e6, shape[:-1] + (1,))
    v = v.astype(dtype)
    v[:5] = 0.0                                   # zero vectors: the fallback
    return v


def test_float32_lengths_are_einsums():
    """Texel and ray vectors (float32): sqrt(x.x) as einsum sums it, v / |v| in float32."""
    v = _vectors(np.float32, (300, 70, 3))
    length = np.sqrt(np.einsum("...i,...i->...", v, v))
    tiny = length < np.float32(MIN_LENGTH)
    length[tiny] = 1.0
    want = v / length[..., None]
    want[tiny] = (0.0, 0.0, 1.0)
    got = unit_vectors(v)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, want)
    inplace = v.copy()
    assert unit_vectors(inplace, in_place=True) is inplace
    np.testing.assert_array_equal(inplace, want)


def test_float64_lengths_are_linalg_norms():
    """Mesh geometry (float64): np.linalg.norm lengths, float64 out (einsum differs there)."""
    v = _vectors(np.float64)
    length = np.linalg.norm(v, axis=1)
    ok = length > 1e-300
    want = np.empty_like(v)
    want[ok] = v[ok] / length[ok, None]
    want[~ok] = (0.0, 0.0, 1.0)
    got = unit_vectors(v, min_length=1e-300)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 3e38])
def test_non_finite_lengths_take_the_fallback(bad):
    v = np.array([[bad, 0.0, 1.0], [bad, bad, bad], [3.0, 4.0, 0.0]], np.float32)
    got = unit_vectors(v, fallback=(1.0, 0.0, 0.0))
    np.testing.assert_array_equal(got[:2], [[1.0, 0.0, 0.0]] * 2)
    np.testing.assert_allclose(got[2], [0.6, 0.8, 0.0], rtol=1e-6)


def test_min_length_is_the_threshold_and_one_vector_works():
    v = np.array([[1e-15, 0.0, 0.0]], np.float32)
    np.testing.assert_array_equal(unit_vectors(v), [[0.0, 0.0, 1.0]])
    np.testing.assert_array_equal(unit_vectors(v, min_length=1e-20), [[1.0, 0.0, 0.0]])
    np.testing.assert_array_equal(unit_vectors(np.array([0.0, 2.0, 0.0])), [0.0, 1.0, 0.0])
    assert unit_vectors(np.zeros((0, 3), np.float32)).shape == (0, 3)
