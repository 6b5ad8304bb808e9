"""xatlas unwraps: contained crashes and timeouts, determinism, the exact resolution."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
from support import uv_sphere

from bakery.contain import run_contained
from bakery.errors import BakeError
from bakery.ops.unwrap import unwrap
from bakery.registry import OPS

# ------------------------------------------------------------------ xatlas

def _segfault():
    import ctypes

    ctypes.string_at(0)


def _sleep():
    time.sleep(30)


def test_a_crash_in_the_child_becomes_a_clear_error():
    with pytest.raises(BakeError, match="crashed while unwrapping m"):
        run_contained(_segfault, (), 10.0, "unwrapping m", tool="xatlas")


def test_a_crash_in_the_child_prints_no_fault_dump():
    # pytest (and python -X faulthandler) enable the fault handler; the child must not dump
    code = ("import ctypes\nfrom bakery.contain import run_contained\n"
            "try:\n    run_contained(ctypes.string_at, (0,), 10.0, 'unwrapping m', "
            "tool='xatlas')\n"
            "except Exception as exc:\n    print(type(exc).__name__)\n")
    res = subprocess.run([sys.executable, "-X", "faulthandler", "-c", code],
                         capture_output=True, text=True, check=False)
    assert res.stdout.strip() == "BakeError"
    assert "Fatal Python error" not in res.stderr, res.stderr


def test_a_slow_child_times_out():
    with pytest.raises(BakeError, match="did not finish"):
        run_contained(_sleep, (), 0.5, "unwrapping m", tool="xatlas")


def test_unwrap_is_deterministic_and_in_the_exact_resolution():
    m = uv_sphere(24, 12)
    a = unwrap(m.positions, m.faces, OPS["unwrap"].parameters(resolution=256))
    b = unwrap(m.positions, m.faces, OPS["unwrap"].parameters(resolution=256))
    np.testing.assert_array_equal(a.uvs, b.uvs)
    assert a.uvs.min() >= 0 and a.uvs.max() <= 1
    assert a.stats["charts"] >= 1 and 0 < a.stats["utilization"] <= 1
    assert a.stats["atlas_size"] == "256x256"


def test_unwrap_is_scale_invariant():
    m = uv_sphere(24, 12)
    a = unwrap(m.positions, m.faces, OPS["unwrap"].parameters(resolution=256))
    b = unwrap(m.positions * 1e-3 + 1e3, m.faces, OPS["unwrap"].parameters(resolution=256))
    np.testing.assert_allclose(a.uvs, b.uvs, atol=1e-4)
    far = unwrap(m.positions * 1e-6 + 1e6, m.faces, OPS["unwrap"].parameters(resolution=256))
    assert np.isfinite(far.uvs).all() and far.uvs.max() <= 1
