"""Rays against a triangle mesh, on Intel's Embree (through ``embreex``, the binding trimesh
uses), imported only by the mesh-to-mesh bakes.

Rays are cast in chunks of :data:`CHUNK` on up to :data:`THREADS` threads (embreex releases
the interpreter while Embree traverses). Each ray is independent, so results do not depend
on the chunking or the threads: the same rays give the same hits.

A hit is the nearest intersection with ``0 <= t <= tfar``, both faces of every triangle
counted (a caller that wants only front faces filters with the normals); its position on
the triangle is given by Embree's barycentrics ``(u, v)``: ``p = (1 - u - v) a + u b + v c``.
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
    from bakery.ops.parallel import run_blocks as run

    run(work, range(0, n, step), THREADS)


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
        self._scene = rtcs.EmbreeScene()
        self._mesh = TriangleMesh(self._scene, self.positions, self.faces)
        self.rays = 0
        self._lock = threading.Lock()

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
        o = np.ascontiguousarray(origins, np.float32)
        d = np.ascontiguousarray(directions, np.float32)
        far = np.ascontiguousarray(np.broadcast_to(np.asarray(tfar, np.float32), (n,)))

        def cast(start: int) -> None:
            stop = min(n, start + CHUNK)
            res = self._scene.run(o[start:stop], d[start:stop],
                                  dists=far[start:stop].copy(), output=1)
            prim = res["primID"]
            got = prim >= 0
            t[start:stop][got] = res["tfar"][got]
            tri[start:stop] = np.where(got, prim, -1)
            u[start:stop][got] = res["u"][got]
            v[start:stop][got] = res["v"][got]

        self._map(n, cast)
        return Hits(t, tri, u, v)

    def _map(self, n: int, cast) -> None:
        run_blocks(cast, n, CHUNK)
        with self._lock:   # callers may cast from several threads at once
            self.rays += n

    def occluded(self, origins: np.ndarray, directions: np.ndarray, tfar) -> np.ndarray:
        """Whether each ray meets the mesh within ``0 <= t <= tfar`` (bool): Embree's
        occlusion query, which stops at any hit."""
        n = len(origins)
        out = np.zeros(n, bool)
        o = np.ascontiguousarray(origins, np.float32)
        d = np.ascontiguousarray(directions, np.float32)
        far = np.broadcast_to(np.asarray(tfar, np.float32), (n,))

        def cast(start: int) -> None:
            stop = min(n, start + CHUNK)
            res = self._scene.run(o[start:stop], d[start:stop],
                                  dists=np.array(far[start:stop]), query="OCCLUDED")
            out[start:stop] = res >= 0

        if n:
            self._map(n, cast)
        return out

    def distance(self, origins: np.ndarray, directions: np.ndarray, tfar) -> np.ndarray:
        """The distance ``t`` to the nearest hit of each ray, ``tfar`` where it meets nothing
        within it (float32)."""
        n = len(origins)
        out = np.empty(n, np.float32)
        o = np.ascontiguousarray(origins, np.float32)
        d = np.ascontiguousarray(directions, np.float32)
        far = np.broadcast_to(np.asarray(tfar, np.float32), (n,))

        def cast(start: int) -> None:
            stop = min(n, start + CHUNK)
            out[start:stop] = self._scene.run(o[start:stop], d[start:stop],
                                              dists=np.array(far[start:stop]),
                                              query="DISTANCE")

        if n:
            self._map(n, cast)
        return out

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
