"""Meshes that exercise each MikkTSpace rule (bakery.ops.tangents), as per-vertex arrays.

Each fixture is ``(positions (V, 3), uvs (V, 2), normals (V, 3), polygons (P, 4))`` with
-1 in the fourth slot of a triangle. Used by the rule tests, the comparison with the
compiled reference and the comparison with Blender.
"""

from __future__ import annotations

import numpy as np


def _unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def quad_grid(n: int = 4, quads: bool = True, warp: float = 0.0):
    """An n x n grid of the unit square in z = 0 (UV = xy), as quads or triangles; ``warp``
    bends the surface (z = warp sin) so normals and frames vary."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    z = warp * np.sin(np.pi * x) * np.sin(np.pi * y)
    positions = np.stack([x, y, z], -1).reshape(-1, 3)
    dzdx = warp * np.pi * np.cos(np.pi * x) * np.sin(np.pi * y)
    dzdy = warp * np.pi * np.sin(np.pi * x) * np.cos(np.pi * y)
    normals = _unit(np.stack([-dzdx, -dzdy, np.ones_like(x)], -1).reshape(-1, 3))
    j, i = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (j * (n + 1) + i).ravel()
    if quads:
        polys = np.stack([a, a + 1, a + n + 2, a + n + 1], 1)
    else:
        t1 = np.stack([a, a + 1, a + n + 2, np.full_like(a, -1)], 1)
        t2 = np.stack([a, a + n + 2, a + n + 1, np.full_like(a, -1)], 1)
        polys = np.concatenate([t1, t2])
    return positions, positions[:, :2].copy(), normals, polys.astype(np.int64)


def per_corner(positions, uvs, normals, polys):
    """The same mesh with one vertex per corner (as exporters that write one UV index per
    corner do): every attribute repeated, nothing shared by index."""
    used = polys >= 0
    corner_vertex = polys[used]
    out = np.full(polys.shape, -1, np.int64)
    out[used] = np.arange(len(corner_vertex))
    return positions[corner_vertex], uvs[corner_vertex], normals[corner_vertex], out


def touching_islands():
    """Two triangles meeting at one vertex only (same position, normal and UV) whose UV
    islands are turned 180 degrees to each other: dP/du is +x on one, -x on the other.
    MikkTSpace gives the shared vertex one frame per triangle (no shared edge)."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0]], float)
    uvs = np.array([[0.5, 0.5], [1.0, 0.5], [0.5, 1.0], [1.0, 0.5], [0.5, 1.0]])
    normals = np.tile([0.0, 0.0, 1.0], (5, 1))
    polys = np.array([[0, 1, 2, -1], [0, 3, 4, -1]])
    return positions, uvs, normals, polys


def alternating_fan(k: int = 6):
    """A fan of k triangles around a centre vertex whose UVs are mirrored on every other
    triangle: the orientation alternates, each triangle is its own group at the centre."""
    angles = 2 * np.pi * np.arange(k) / k
    rim = np.stack([np.cos(angles), np.sin(angles), np.zeros(k)], 1)
    positions = np.concatenate([[[0.0, 0.0, 0.0]], rim])
    uvs = 0.5 + 0.5 * positions[:, :2]
    polys = []
    pos_out, uv_out = [positions[0]], [uvs[0]]
    for f in range(k):
        a, b = 1 + f, 1 + (f + 1) % k
        pa, pb = positions[a], positions[b]
        ua, ub = uvs[a], uvs[b]
        if f % 2:                                  # mirror this triangle's UVs in u
            ua, ub = [1 - ua[0], ua[1]], [1 - ub[0], ub[1]]
        pos_out += [pa, pb]
        uv_out += [ua, ub]
        polys.append([0, len(pos_out) - 2, len(pos_out) - 1, -1])
    n = len(pos_out)
    return (np.array(pos_out), np.array(uv_out), np.tile([0.0, 0.0, 1.0], (n, 1)),
            np.array(polys))


def zero_uv_strip():
    """A strip of 4 triangles whose third has zero UV area (its UVs collapsed to a line):
    it groups with its neighbours and takes their side."""
    p, uv, n, polys = quad_grid(2, quads=False)
    uv = uv.copy()
    f = polys[2, :3]
    uv[f[2]] = uv[f[0]] + 0.5 * (uv[f[1]] - uv[f[0]])   # collinear: no UV area
    return p, uv, n, polys


def degenerate_faces():
    """A grid with two extra triangles that repeat a position (no area): set aside, they
    copy the frame of a good corner on the same vertex."""
    p, uv, n, polys = quad_grid(2, quads=False)
    extra = np.array([[0, 0, 4, -1], [4, 5, 5, -1]])
    return p, uv, n, np.concatenate([polys, extra])


def mirrored_halves():
    """A grid whose left copy (x in [-1, 0]) has its UVs mirrored (u = -x), as a mirrored
    character's halves: the seam's vertices have the same position, normal and UV on both
    sides, so they weld, and get one frame per side (T = +x, w = +1 on the right; T = -x,
    w = -1 on the left; B = +y on both)."""
    p, uv, n, polys = quad_grid(4, quads=False)
    p2 = p - [1.0, 0.0, 0.0]
    uv2 = uv.copy()
    uv2[:, 0] = -p2[:, 0]
    positions = np.concatenate([p, p2])
    polys2 = np.where(polys >= 0, polys + len(p), -1)
    return (positions, np.concatenate([uv, uv2]), np.concatenate([n, n]),
            np.concatenate([polys, polys2]))


def skewed_quad():
    """One quad whose UVs are not an affine image of its positions: the split along the
    shorter UV diagonal decides the frames."""
    positions = np.array([[0, 0, 0], [1, 0, 0.2], [1.2, 1, 0], [0, 1, 0.1]], float)
    uvs = np.array([[0, 0], [1, 0], [1.5, 1.4], [0, 1]], float)   # shorter diagonal: 1-3
    normals = np.tile(_unit([0.0, -0.1, 1.0]), (4, 1))
    return positions, uvs, normals, np.array([[0, 1, 2, 3]])


def torus(n_major: int = 24, n_minor: int = 12, quads: bool = True, r: float = 0.35):
    """A torus with analytic normals and u, v along the major and minor circles."""
    u = np.linspace(0, 1, n_major + 1)
    v = np.linspace(0, 1, n_minor + 1)
    uu, vv = np.meshgrid(u, v)
    a, b = 2 * np.pi * uu, 2 * np.pi * vv
    centre = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], -1)
    normal = np.stack([np.cos(a) * np.cos(b), np.sin(a) * np.cos(b), np.sin(b)], -1)
    positions = (centre + r * normal).reshape(-1, 3)
    j, i = np.meshgrid(np.arange(n_minor), np.arange(n_major), indexing="ij")
    s = (j * (n_major + 1) + i).ravel()
    w = n_major + 1
    if quads:
        polys = np.stack([s, s + 1, s + w + 1, s + w], 1)
    else:
        polys = np.concatenate([np.stack([s, s + 1, s + w + 1, np.full_like(s, -1)], 1),
                                np.stack([s, s + w + 1, s + w, np.full_like(s, -1)], 1)])
    return positions, np.stack([uu, vv], -1).reshape(-1, 2), normal.reshape(-1, 3), polys


ALL = {"grid_quads": lambda: quad_grid(4, True, 0.3),
       "grid_triangles": lambda: quad_grid(4, False, 0.3),
       "per_corner_grid": lambda: per_corner(*quad_grid(4, True, 0.3)),
       "touching_islands": touching_islands, "alternating_fan": alternating_fan,
       "zero_uv_strip": zero_uv_strip, "degenerate_faces": degenerate_faces,
       "mirrored_halves": mirrored_halves, "skewed_quad": skewed_quad,
       "torus_quads": torus, "torus_per_corner": lambda: per_corner(*torus())}
