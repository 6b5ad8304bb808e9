"""Rays against a triangle mesh, on Intel's Embree (through ``embreex``, the binding trimesh
uses), imported only by the mesh-to-mesh bakes.

Rays are cast in blocks of :data:`CHUNK`, one call into Embree per block, the blocks on up
to :data:`THREADS` threads (embreex releases the interpreter for the whole of its loop over
a block's rays). Each ray is independent, so results do not depend on the blocks or the
threads: the same rays give the same hits.

A hit is the nearest intersection with ``0 <= t <= tfar``, both faces of every triangle
counted (a caller that wants only front faces filters with the normals); its position on
the triangle is given by Embree's barycentrics ``(u, v)``: ``p = (1 - u - v) a + u b + v c``.

**Scale.** Embree works in float32 and its barycentrics are wrong on small meshes (on a
sphere of radius 1e-9 they are off by up to 0.99; its distances stay right). So the scene
holds the mesh moved and scaled into a box of largest side 1 about the origin, and every
query's origins and ``tfar`` are taken into that frame (in float64, a chunk at a time) and
``t`` back out of it: callers give and get mesh units, and the hits do not depend on the
mesh's size.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass

import numpy as np

#: Rays per call into Embree.
CHUNK = 1 << 17
#: Threads casting chunks at once.
THREADS = max(1, min(8, os.cpu_count() or 1))


def run_blocks(work, n: int, step: int) -> None:
    """``work(start)`` for every block ``start = 0, step, 2 step, ... < n``, on
    :data:`THREADS` threads (:func:`bakery.ops.parallel.run_blocks`)."""
    from bakery.ops import parallel

    parallel.run_blocks(work, range(0, n, step), THREADS)


@dataclass
class Hits:
    """Per ray: ``t`` (float32, ``inf`` where the ray missed), ``triangle`` (int32, -1 on a
    miss) and the barycentrics ``u``, ``v`` of the hit point."""

    t: np.ndarray
    triangle: np.ndarray
    u: np.ndarray
    v: np.ndarray

    @property
    def hit(self) -> np.ndarray:
        return self.triangle >= 0

    def weights(self) -> np.ndarray:
        """``(N, 3)`` float32 barycentric weights of the three corners (0 on a miss)."""
        w = np.stack([1.0 - self.u - self.v, self.u, self.v], axis=-1).astype(np.float32)
        w[~self.hit] = 0.0
        return w


class RayScene:
    """An Embree scene of one triangle mesh (positions ``(V, 3)``, faces ``(F, 3)``).

    ``rays`` counts every ray cast, for rays-per-second figures.
    """

    def __init__(self, positions: np.ndarray, faces: np.ndarray):
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh

        self.positions = np.ascontiguousarray(positions, np.float32)
        self.faces = np.ascontiguousarray(faces, np.int32)
        p = np.asarray(positions, np.float64)
        lo, hi = (p.min(axis=0), p.max(axis=0)) if len(p) else (np.zeros(3), np.zeros(3))
        side = float((hi - lo).max())
        #: The mesh length that is 1 in Embree's frame, and the point that is its origin.
        self.scale = side if side > 0 else 1.0
        self.centre = 0.5 * (lo + hi)
        self._local = np.ascontiguousarray((p - self.centre) / self.scale, np.float32)
        self._scene = rtcs.EmbreeScene()
        self._mesh = TriangleMesh(self._scene, self._local, self.faces)
        self.rays = 0
        self._lock = threading.Lock()

    def _into(self, origins: np.ndarray, tfar: np.ndarray, start: int, stop: int):
        """Origins and ``tfar`` of the rays ``start:stop`` in Embree's frame (float32)."""
        o = ((np.asarray(origins[start:stop], np.float64) - self.centre) / self.scale)
        return (np.ascontiguousarray(o, np.float32),
                np.ascontiguousarray(tfar[start:stop] / np.float32(self.scale), np.float32))

    def intersect(self, origins: np.ndarray, directions: np.ndarray, tfar) -> Hits:
        """The nearest hit of each ray ``origins + t directions``, ``0 <= t <= tfar``
        (``tfar`` a scalar or one per ray; directions need not be unit: ``t`` is in their
        units)."""
        n = len(origins)
        t = np.full(n, np.inf, np.float32)
        tri = np.full(n, -1, np.int32)
        u = np.zeros(n, np.float32)
        v = np.zeros(n, np.float32)
        if n == 0:
            return Hits(t, tri, u, v)
        d = np.ascontiguousarray(directions, np.float32)
        far = np.broadcast_to(np.asarray(tfar, np.float32), (n,))

        def cast(start: int) -> None:
            stop = min(n, start + CHUNK)
            o, dists = self._into(origins, far, start, stop)
            res = self._scene.run(o, d[start:stop], dists=dists, output=1)
            prim = res["primID"]
            got = prim >= 0
            t[start:stop][got] = res["tfar"][got] * np.float32(self.scale)
            tri[start:stop] = np.where(got, prim, -1)
            u[start:stop][got] = res["u"][got]
            v[start:stop][got] = res["v"][got]

        self._map(n, cast)
        return Hits(t, tri, u, v)

    def _map(self, n: int, cast) -> None:
        run_blocks(cast, n, CHUNK)
        self._count(n)

    def _count(self, n: int) -> None:
        with self._lock:   # callers may cast from several threads at once
            self.rays += n

    def cast_local(self, origins: np.ndarray, directions: np.ndarray, tfar,
                   query: str) -> np.ndarray:
        """One call into Embree, on the calling thread, for rays already in its frame
        (``origins`` and ``directions`` ``(N, 3)`` float32, C-contiguous; ``tfar`` one
        float32 distance in that frame). ``query`` ``OCCLUDED``: int32 per ray, 0 where it
        meets the mesh within ``tfar``, -1 where not (Embree's occlusion query, which stops
        at any hit); ``DISTANCE``: float32 ``t`` of the nearest hit in Embree's frame,
        ``tfar`` where it meets nothing."""
        if not len(origins):
            return np.empty(0, np.int32 if query == "OCCLUDED" else np.float32)
        res = self._scene.run(origins, directions, dists=float(tfar), query=query)
        self._count(len(origins))
        return res

    def interpolate(self, hits: Hits, vertex_values: np.ndarray, faces: np.ndarray | None = None
                    ) -> np.ndarray:
        """Per-vertex values ``(V, D)`` at the hit points (0 on a miss), float32."""
        faces = self.faces if faces is None else faces
        w = hits.weights()
        tri = np.where(hits.hit, hits.triangle, 0)
        corners = faces[tri]                                      # (N, 3)
        vals = np.asarray(vertex_values, np.float32)
        out = (w[:, 0:1] * vals[corners[:, 0]] + w[:, 1:2] * vals[corners[:, 1]]
               + w[:, 2:3] * vals[corners[:, 2]])
        out[~hits.hit] = 0.0
        return out.astype(np.float32, copy=False)
