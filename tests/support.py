"""What the tests share: analytic height fields and meshes, the cube tables written out,
and helpers for subprocesses and the optional shared assets.

Everything analytic here is written from docs/conventions.md,
independently of bakery's implementation, so tests compare bakery with the
contract rather than with itself.

The optional asset tests read real files from the folder named by
``BAKERY_ASSETS`` (by default an ``assets`` folder of the team's shared folder
beside the checkout) and skip cleanly when a file is absent; README says which.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from bakery.io.meshes import Mesh

ASSETS = Path(os.environ.get("BAKERY_ASSETS") or
              Path(__file__).resolve().parents[1].parent / "shared" / "assets")


def run_subprocess(*args, **kw) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, env=env,
                          check=False, **kw)


def assets_or_skip(*parts: str) -> Path:
    path = ASSETS.joinpath(*parts)
    if not path.exists():
        pytest.skip(f"shared asset {path} is not present")
    return path


def slow_batch(folder: Path, count: int, prefix: str, name: str) -> Path:
    """A batch recipe of ``count`` normal maps that each take a few seconds (1536^2 16-bit
    heights, presmooth 96): for tests that interrupt runs."""
    from bakery.io import images

    rng = np.random.default_rng(0)
    for i in range(count):
        images.write_image(folder / f"{prefix}{i}.png",
                           rng.random((1536, 1536, 1), dtype=np.float32), depth="uint16")
    path = folder / name
    path.write_text(f"version: 1\nproducts:\n  n:\n    op: normal\n    for_each: {{glob: "
                    f"'{prefix}*.png'}}\n    height: '{{item}}'\n    presmooth: 96\n"
                    "    output: out/{stem}_n.png\n")
    return path


# ------------------------------------------------------------------ analytic height fields

def texel_uv(h: int, w: int) -> tuple[np.ndarray, np.ndarray]:
    u = (np.arange(w, dtype=np.float64) + 0.5) / w
    v = 1.0 - (np.arange(h, dtype=np.float64) + 0.5) / h
    return np.broadcast_to(u[None, :], (h, w)), np.broadcast_to(v[:, None], (h, w))


def sines(h: int, w: int, *, amp=0.05, fu=3, fv=2):
    """Periodic field amp * sin(2 pi fu u) * cos(2 pi fv v) and its exact UV gradient."""
    u, v = texel_uv(h, w)
    su, cu = np.sin(2 * np.pi * fu * u), np.cos(2 * np.pi * fu * u)
    sv, cv = np.sin(2 * np.pi * fv * v), np.cos(2 * np.pi * fv * v)
    hgt = amp * su * cv
    dhdu = amp * 2 * np.pi * fu * cu * cv
    dhdv = -amp * 2 * np.pi * fv * su * sv
    return hgt, dhdu, dhdv


def gaussian(h: int, w: int, *, amp=0.2, sigma=0.12):
    """A Gaussian bump centred at (0.5, 0.5) and its exact UV gradient."""
    u, v = texel_uv(h, w)
    g = amp * np.exp(-((u - 0.5) ** 2 + (v - 0.5) ** 2) / (2 * sigma**2))
    return g, -g * (u - 0.5) / sigma**2, -g * (v - 0.5) / sigma**2


def normals_from_gradient(dhdu, dhdv, scale=1.0, green="opengl") -> np.ndarray:
    """n = normalize(-s dh/du, -s dh/dv, 1) (float32), green flipped for directx."""
    n = np.stack([-scale * dhdu, -scale * dhdv, np.ones_like(dhdu)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    if green == "directx":
        n[..., 1] *= -1
    return n.astype(np.float32)


# ------------------------------------------------------------------ analytic meshes

def uv_sphere(n_lon: int = 64, n_lat: int = 32, radius: float = 1.0) -> Mesh:
    """A sphere whose UVs are u = longitude / 2pi (from +Z towards +X), v = 1 - theta / pi.

    The seam at u = 0 / 1 has duplicated vertices, as files store it; the
    frames there are analytic: T = east (d p / d u), B = north (d p / d v), N = p.
    """
    u = np.linspace(0.0, 1.0, n_lon + 1)
    v = np.linspace(0.0, 1.0, n_lat + 1)
    uu, vv = np.meshgrid(u, v)
    theta = np.pi * (1.0 - vv)
    phi = 2 * np.pi * uu
    p = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1)
    positions = (radius * p).reshape(-1, 3)
    uvs = np.stack([uu, vv], -1).reshape(-1, 2)
    faces = []
    for j in range(n_lat):
        for i in range(n_lon):
            a = j * (n_lon + 1) + i
            b, c, d = a + 1, a + n_lon + 1, a + n_lon + 2
            if j != 0:
                faces.append((a, b, d))
            if j != n_lat - 1:
                faces.append((a, d, c))
    normals = positions / radius
    return Mesh(positions, np.array(faces, np.int64), uvs, normals, "uv_sphere")


def plane(n: int = 8, mirrored: bool = False) -> Mesh:
    """The unit square in the z = 0 plane, normal +Z, u along +x (or -x when mirrored)."""
    t = np.linspace(0.0, 1.0, n + 1)
    xx, yy = np.meshgrid(t, t)
    positions = np.stack([xx, yy, np.zeros_like(xx)], -1).reshape(-1, 3)
    uvs = np.stack([1.0 - xx if mirrored else xx, yy], -1).reshape(-1, 2)
    faces = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            faces += [(a, a + 1, a + n + 2), (a, a + n + 2, a + n + 1)]
    normals = np.tile([0.0, 0.0, 1.0], (len(positions), 1))
    return Mesh(positions, np.array(faces, np.int64), uvs, normals, "plane")


def sphere_frames_at(uv: np.ndarray):
    """Analytic (T, B, N) on the unit sphere at UVs ``(..., 2)`` of :func:`uv_sphere`."""
    theta = np.pi * (1.0 - uv[..., 1])
    phi = 2 * np.pi * uv[..., 0]
    n = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1)
    t = np.stack([np.cos(phi), np.zeros_like(phi), -np.sin(phi)], -1)
    b = np.cross(n, t)
    return t, b, n


# ------------------------------------------------------------------ the tables, written out

def table_direction(face: int, sc, tc):
    sc, tc = np.broadcast_arrays(np.asarray(sc, np.float64), np.asarray(tc, np.float64))
    one = np.ones_like(sc)
    rows = [(one, -tc, -sc), (-one, -tc, sc), (sc, one, tc), (sc, -one, -tc), (sc, -tc, one),
            (-sc, -tc, -one)]
    d = np.stack(rows[face], -1).astype(np.float64)
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def table_face(face: int, n: int):
    t = 2 * (np.arange(n) + 0.5) / n - 1
    return table_direction(face, t[None, :], t[:, None])


def table_face_centroid(face: int, n: int, sub: int = 16):
    """Solid-angle centroid direction of each texel (what an area filter of directions gives)."""
    acc = np.zeros((n, n, 3))
    for oy in (np.arange(sub) + 0.5) / sub:
        for ox in (np.arange(sub) + 0.5) / sub:
            sc = 2 * (np.arange(n) + ox) / n - 1
            tc = 2 * (np.arange(n) + oy) / n - 1
            sc, tc = np.broadcast_arrays(sc[None, :], tc[:, None])
            w = (1 + sc**2 + tc**2) ** -1.5
            acc += w[..., None] * table_direction(face, sc, tc)
    return acc / np.linalg.norm(acc, axis=-1, keepdims=True)


def table_u(d, longitude):
    x, z = d[..., 0], d[..., 2]
    u = {"unity": 0.5 - np.arctan2(z, x) / (2 * np.pi),
         "gltf": 0.5 + np.arctan2(z, x) / (2 * np.pi),
         "openexr": 0.5 - np.arctan2(x, z) / (2 * np.pi),
         "cmft": 0.5 + np.arctan2(x, z) / (2 * np.pi)}[longitude]
    return np.mod(u, 1.0)


def direction_env(w, h, longitude):
    """A lat-long image whose every texel stores its own unit direction, solved from table_u."""
    u = (np.arange(w) + 0.5) / w
    v = (np.arange(h) + 0.5) / h
    theta = np.pi * v[:, None]
    # invert table_u by bisection-free algebra per longitude
    a = 2 * np.pi * u[None, :]
    if longitude == "unity":
        phi = np.pi - a  # atan2(z, x)
        x, z = np.cos(phi), np.sin(phi)
    elif longitude == "gltf":
        phi = a - np.pi
        x, z = np.cos(phi), np.sin(phi)
    elif longitude == "openexr":
        phi = np.pi - a  # atan2(x, z)
        x, z = np.sin(phi), np.cos(phi)
    else:
        phi = a - np.pi
        x, z = np.sin(phi), np.cos(phi)
    d = np.stack(np.broadcast_arrays(np.sin(theta) * x, np.cos(theta), np.sin(theta) * z), -1)
    assert np.allclose(table_u(d[1:-1], longitude), u[None, :].repeat(h - 2, 0), atol=1e-9)
    return d.astype(np.float32)


def angle_deg(a, b):
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1),
                                 np.sum(a * b, axis=-1)))
