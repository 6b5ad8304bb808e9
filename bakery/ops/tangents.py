"""MikkTSpace tangent frames, to the bit.

Conventions (docs/conventions.md section 4): a unit tangent T in the plane of the vertex
normal N, a sign w in {+1, -1}, and the bitangent ``B = w (N x T)``, as Blender, Unity,
Unreal, Substance, xNormal and glTF build them. bakery computes T and w with its own port
of the reference algorithm (Morten S. Mikkelsen's ``mikktspace.c``, the one those tools
share); the kernels are in :mod:`bakery.ops._mikktspace`. Its rules, each tested by a
fixture in ``tests/test_ops_tangents.py``:

1. Corners are welded by value: corners with the same float32 position, normal and UV are
   one vertex, whatever indices the file gave them (files with one UV index per corner
   get the same frames as indexed ones).
2. Per triangle, the UV derivatives ``dP/du``, ``dP/dv`` and the orientation (the sign
   of the doubled UV area). Triangles whose UV area or derivatives are zero "group with
   anything": they take the side of the first group that reaches them and add nothing.
3. Quads stay quads: each is split along its shorter UV diagonal (positions break a tie)
   and both halves are forced to one orientation; at the two shared corners the halves'
   spaces are averaged.
4. Around each welded vertex, triangles connected through shared edges with the same
   orientation form a group (a fan); a vertex where UV islands touch at a point, or where
   the orientation alternates, gets one frame per fan.
5. A group's tangent is the sum of its triangles' ``dP/du`` projected onto the plane of
   the vertex normal, each weighted by the corner angle measured between the two edges
   projected onto that plane (``acos``, computed in double and rounded to float, as the
   reference does; Blender 3.4 and later use a fast polynomial ``acos`` instead, which
   moves tangents by well under 0.01 degree), normalised.
6. Degenerate triangles (two equal positions) are set aside and copy the frame of the
   first good corner on the same welded vertex; a quad with one degenerate half copies
   into its fourth corner the frame of the corner at the same position. Corners that no
   group reaches keep the reference's default: tangent (1, 0, 0), sign -1.

All arithmetic is float32 in the reference's order, so each corner's tangent and sign are
bit-identical to the reference's for the same float32 inputs. N-gons (more than four
corners) are not MikkTSpace faces: the loader triangulates them as a fan first, as the
tools that read them do before computing tangents.

The weld, the edge pairing and the grouping compare every pair of corners at one position
(as the reference does), so a position shared by very many corners costs their square: a
fanned n-gon of 100,000 corners, or 300,000 stacked copies of one triangle, is some 10^10
comparisons (minutes, not interruptible). A mesh whose corners share positions beyond
:data:`MAX_SHARED_PAIRS` pairs plus :data:`PAIRS_PER_CORNER` per corner is refused
(:class:`~bakery.errors.BakeError`) before any of that work.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bakery.ops import jit


@dataclass
class TangentFrames:
    """Frames per triangle corner: ``tangent``, ``normal`` ``(F, 3, 3)`` and ``sign`` ``(F, 3)``.

    Stored per corner because one vertex may have several frames (one per fan).
    ``bitangent`` is ``sign * (N x T)`` at each corner (the per-vertex bitangent).
    """

    tangent: np.ndarray
    normal: np.ndarray
    sign: np.ndarray
    counts: dict | None = None

    @property
    def bitangent(self) -> np.ndarray:
        return self.sign[..., None] * np.cross(self.normal, self.tangent)


@dataclass
class PolygonTangents:
    """MikkTSpace's output per polygon corner: ``tangent`` ``(P, 4, 3)`` float32 and
    ``sign`` ``(P, 4)`` float32 (+1 or -1); the fourth slot of a triangle is unused."""

    tangent: np.ndarray
    sign: np.ndarray
    counts: dict


def as_polygons(faces: np.ndarray) -> np.ndarray:
    """Triangles ``(F, 3)`` as MikkTSpace faces ``(F, 4)`` (-1 in the fourth slot)."""
    out = np.full((len(faces), 4), -1, np.int64)
    out[:, :3] = faces
    return out


def _initial_triangles(polygons, pos, tex):
    """``GenerateInitialVerticesIndexList``: the triangles' polygons ``(T,)`` and corner
    numbers within them ``(T, 3)``; quads split along the shorter UV diagonal (positions
    break ties)."""
    quad = polygons[:, 3] >= 0
    n_tri = np.where(quad, 2, 1)
    org = np.repeat(np.arange(len(polygons)), n_tri)
    first = np.concatenate([[0], np.cumsum(n_tri)[:-1]])
    vert_num = np.zeros((len(org), 3), np.int64)
    vert_num[:] = (0, 1, 2)
    q = np.flatnonzero(quad)
    if len(q):
        t = tex[polygons[q]]                                  # (Q, 4, 2) float32
        p = pos[polygons[q]]
        d02 = _length_sq(t[:, 2] - t[:, 0])
        d13 = _length_sq(t[:, 3] - t[:, 1])
        pd02 = _length_sq(p[:, 2] - p[:, 0], 3)
        pd13 = _length_sq(p[:, 3] - p[:, 1], 3)
        diag02 = np.where(d02 < d13, True, np.where(d13 < d02, False, ~(pd13 < pd02)))
        a, b = first[q], first[q] + 1
        vert_num[a] = np.where(diag02[:, None], [0, 1, 2], [0, 1, 3])
        vert_num[b] = np.where(diag02[:, None], [0, 2, 3], [1, 2, 3])
    return org, vert_num


def _length_sq(v, dims=2):
    # the reference's LengthSquared, float32, summed left to right; UVs are (u, v, 1), so
    # their difference has z = 0
    z = v[..., 2] * v[..., 2] if dims == 3 else np.float32(0.0) * np.float32(0.0)
    return (v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1]) + z


#: Pairs of corners sharing a position allowed beyond :data:`PAIRS_PER_CORNER` per corner
#: (about 5 s of comparisons here; a 10,000-corner fanned n-gon is 10^8 pairs).
MAX_SHARED_PAIRS = 100_000_000
#: Pairs allowed per corner (a closed mesh's vertex has about 6 corners: 36 pairs each).
PAIRS_PER_CORNER = 64


def shared_corner_pairs(corner_positions: np.ndarray) -> tuple[int, int]:
    """``(sum over positions of (corners there)^2, most corners at one position)`` for
    ``(C, 3)`` float32 corner positions, by hashing the bit patterns into C / 2 to C
    buckets: a collision only adds (the figure is an upper bound, by about 2 per corner)."""
    n = len(corner_positions)
    if n == 0:
        return 0, 0
    bits = np.ascontiguousarray(corner_positions + np.float32(0.0), np.float32)  # -0 -> +0
    bits = bits.view(np.uint32).astype(np.uint64)
    h = (bits[:, 0] * np.uint64(0x9E3779B97F4A7C15)) ^ \
        (bits[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)) ^ (bits[:, 2] * np.uint64(0x165667B19E3779F9))
    shift = max(10, n.bit_length() - 1)
    counts = np.bincount((h >> np.uint64(64 - shift)).astype(np.int64), minlength=1 << shift)
    return int((counts.astype(np.float64) ** 2).sum()), int(counts.max())


def check_shared_corners(corner_positions: np.ndarray, source: str | None = None) -> None:
    """Refuse (:class:`~bakery.errors.BakeError`, naming ``source``) corners whose shared
    positions would cost MikkTSpace more than :data:`MAX_SHARED_PAIRS` +
    :data:`PAIRS_PER_CORNER` per corner comparisons (see the module docstring)."""
    pairs, most = shared_corner_pairs(corner_positions)
    limit = MAX_SHARED_PAIRS + PAIRS_PER_CORNER * len(corner_positions)
    if pairs > limit:
        from bakery.errors import BakeError

        raise BakeError(f"up to {most:,} triangle corners share one position ({pairs:.3g} "
                        f"pairs; tangent frames compare every pair, and take at most "
                        f"{limit:.3g}): a huge n-gon fanned from one corner, or faces "
                        "stacked on each other", where=source,
                        hint="triangulate large n-gons in the authoring tool (not as a fan) "
                             "and remove duplicate faces")


def mikktspace(positions: np.ndarray, normals: np.ndarray, uvs: np.ndarray,
               polygons: np.ndarray, source: str | None = None) -> PolygonTangents:
    """MikkTSpace tangents and signs per polygon corner.

    ``positions``, ``normals`` ``(V, 3)`` and ``uvs`` ``(V, 2)`` per vertex (any float type;
    computed in float32; normals unit length); ``polygons`` ``(P, 4)`` vertex indices, -1 in
    the fourth slot of a triangle. Inputs must be finite (the loader sees to it).
    ``counts``: degenerate triangles, corners no group reached, zero tangents. Meshes whose
    corners share positions too much are refused first (:func:`check_shared_corners`,
    naming ``source``).
    """
    from bakery.ops import _mikktspace

    polygons = np.asarray(polygons, np.int64)
    pos = np.ascontiguousarray(positions, np.float32)
    nrm = np.ascontiguousarray(normals, np.float32)
    tex = np.ascontiguousarray(uvs, np.float32)
    n_poly = len(polygons)
    org, vert_num = _initial_triangles(polygons, pos, tex)
    # the reference names a corner by the code 4 face + corner and reads its attributes
    corner_vertex = np.where(polygons >= 0, polygons, polygons[:, :1]).reshape(-1)
    pos_c, nrm_c, tex_c = pos[corner_vertex], nrm[corner_vertex], tex[corner_vertex]
    check_shared_corners(pos_c[polygons.reshape(-1) >= 0], source)
    ts, counter, orient, n_good = _mikktspace.tangent_spaces(
        np.ascontiguousarray((4 * org[:, None] + vert_num).reshape(-1)), pos_c, nrm_c, tex_c,
        np.ascontiguousarray(org), np.ascontiguousarray(vert_num), pos_c.reshape(n_poly, 4, 3))
    tangent = ts[:, 0:3].reshape(n_poly, 4, 3)
    sign = np.where(orient, np.float32(1.0), np.float32(-1.0)).reshape(n_poly, 4)
    used = np.ones((n_poly, 4), bool)
    used[:, 3] = polygons[:, 3] >= 0
    unreached = (counter.reshape(n_poly, 4) == 0) & used
    zero = ~(np.abs(tangent) > 0).any(axis=2) & used
    counts = {"degenerate_triangles": int(len(org) - n_good),
              "corners_unreached": int(unreached.sum()),
              "tangents_zero": int(zero.sum())}
    return PolygonTangents(tangent, sign, counts)


def _warm(kernels) -> None:
    # one quad (two triangles) in the types mikktspace passes
    p = np.float32([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    kernels.tangent_spaces(np.array([0, 1, 2, 0, 2, 3], np.int64), p,
                           np.tile(np.float32([0, 0, 1]), (4, 1)), np.ascontiguousarray(p[:, :2]),
                           np.zeros(2, np.int64), np.array([[0, 1, 2], [0, 2, 3]], np.int64),
                           p.reshape(1, 4, 3))


#: MikkTSpace's compiled steps (:func:`bakery.ops._mikktspace.tangent_spaces` runs them).
KERNELS = jit.Kernels("bakery.ops._mikktspace", ("weld_corners", "sort_edges", "pair_edges",
                                                 "build_groups", "generate_tspaces",
                                                 "degen_epilogue"), _warm)


def kernels_cached() -> bool:
    """Whether the MikkTSpace kernels are loaded in this process or in numba's disk cache
    (:func:`compile_kernels` then loads rather than compiles them)."""
    return KERNELS.kernels_cached()


def compile_kernels() -> float:
    """Load (or, the first time on a machine, compile) the MikkTSpace kernels; seconds spent."""
    return KERNELS.compile_kernels()


def compute_tangents(positions: np.ndarray, faces: np.ndarray, uvs: np.ndarray,
                     normals: np.ndarray, polygons: np.ndarray | None = None,
                     triangle_corners: np.ndarray | None = None,
                     source: str | None = None) -> TangentFrames:
    """MikkTSpace frames at the corners of the triangles ``faces`` ``(F, 3)``.

    ``polygons`` ``(P, 4)`` are the faces MikkTSpace sees (quads kept whole) and
    ``triangle_corners`` ``(F, 3)`` the polygon corner slot (``4 p + k``) of each triangle
    corner; without them the triangles are the faces. Normals are unit vectors; tangents
    and signs are float32 (MikkTSpace's precision), normals keep their type. ``source``
    names the mesh in a refusal (:func:`check_shared_corners`).
    """
    if polygons is None:
        polygons = as_polygons(faces)
        triangle_corners = 4 * np.arange(len(faces))[:, None] + np.arange(3)
    out = mikktspace(positions, normals, uvs, polygons, source)
    tangent = out.tangent.reshape(-1, 3)[triangle_corners]      # float32, as computed
    sign = out.sign.reshape(-1)[triangle_corners]
    normal = np.asarray(normals, np.float64)[faces]
    return TangentFrames(tangent, normal, sign, out.counts)


def corner_vertices(faces: np.ndarray, frames: TangentFrames
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vertices for a mesh that stores one tangent per vertex (glTF): a vertex is split only
    where its corners' frames (tangent bits and sign) differ.

    Returns, per new vertex, its source vertex and one triangle corner (flat index into
    ``faces``) that has its frame, and the faces over the new vertices. Ordered by source
    vertex, so a mesh whose frames never differ keeps its vertices and order.
    """
    t = np.ascontiguousarray(frames.tangent.reshape(-1, 3), np.float32).view(np.uint32)
    key = np.concatenate([faces.reshape(-1, 1), t.astype(np.int64),
                          (frames.sign.reshape(-1, 1) < 0).astype(np.int64)], axis=1)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return faces.reshape(-1)[first], first, inverse.reshape(faces.shape)
