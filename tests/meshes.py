"""Analytic meshes for tests: a UV sphere with lat-long UVs, a plane, a mirrored plane."""

from __future__ import annotations

import numpy as np

from bakery.io.meshes import Mesh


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
