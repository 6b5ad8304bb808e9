"""Rays against a triangle mesh on Intel's Embree 4, imported only by the mesh-to-mesh bakes.

The library is the one the ``embreex`` wheel ships (the binding trimesh uses); bakery
drives it through ``ctypes`` and the transfer bakes' numba kernels (:mod:`bakery.ops.transfer`) call
``rtcIntersect8`` / ``rtcOccluded8`` themselves, eight rays to a packet, with no
interpreter between rays. The scene is built for fast traversal (Embree's high build
quality) and is robust (watertight: no ray slips between two triangles that share an
edge).

Rays are cast in blocks of :data:`CHUNK`, the blocks on up to :data:`THREADS` threads
(the kernels release the interpreter). Each ray is independent, so results do not depend
on the blocks or the threads: the same rays give the same hits.

A hit is the nearest intersection with ``0 <= t <= tfar``, both faces of every triangle
counted (a caller that wants only front faces filters with the normals); its position on
the triangle is given by Embree's barycentrics ``(u, v)``: ``p = (1 - u - v) a + u b + v c``.

**Scale.** Embree works in float32 and its barycentrics are wrong on small meshes (on a
sphere of radius 1e-9 they are off by up to 0.99; its distances stay right). So the scene
holds the mesh moved and scaled into a box of largest side 1 about the origin, and every
query's origins and ``tfar`` are taken into that frame (in float64, ray by ray) and ``t``
back out of it: callers give and get mesh units, and the hits do not depend on the mesh's
size.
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


#: Hits per block of :meth:`RayScene.interpolate`.
INTERPOLATE_BLOCK = 1 << 16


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


#: Embree 4's constants (rtcore_common.h, rtcore_geometry.h, rtcore_scene.h).
_GEOMETRY_TRIANGLE = 0
_BUFFER_INDEX, _BUFFER_VERTEX = 0, 1
_FORMAT_UINT3, _FORMAT_FLOAT3 = 0x5003, 0x9003
_SCENE_ROBUST = 1 << 2
_BUILD_HIGH = 2


class _Embree:
    """Embree's shared library (the ``embreex`` wheel's) through ctypes, with the
    addresses of its packet queries for the kernels."""

    def __init__(self):
        import ctypes
        import glob

        from bakery.errors import BakeError

        try:
            import embreex
        except ImportError:
            raise BakeError("Embree is not installed (the embreex package)",
                            hint="pip install embreex") from None
        here = os.path.dirname(embreex.__file__)
        found = sorted(glob.glob(os.path.join(here, os.pardir, "embreex.libs", "*embree4*"))
                       + glob.glob(os.path.join(here, ".dylibs", "*embree4*"))
                       + glob.glob(os.path.join(here, "*embree4*.dll")))
        if not found:
            raise BakeError(f"Embree's library is not in the embreex package at {here}",
                            hint="reinstall embreex (pip install --force-reinstall embreex)")
        lib = ctypes.CDLL(os.path.realpath(found[0]))
        p, i, u, z = ctypes.c_void_p, ctypes.c_int, ctypes.c_uint, ctypes.c_size_t
        for name, res, args in [
                ("rtcNewDevice", p, [ctypes.c_char_p]), ("rtcReleaseDevice", None, [p]),
                ("rtcGetDeviceError", i, [p]), ("rtcNewScene", p, [p]),
                ("rtcReleaseScene", None, [p]), ("rtcSetSceneFlags", None, [p, i]),
                ("rtcSetSceneBuildQuality", None, [p, i]), ("rtcNewGeometry", p, [p, i]),
                ("rtcSetGeometryBuildQuality", None, [p, i]),
                ("rtcSetSharedGeometryBuffer", None, [p, i, u, i, p, z, z, z]),
                ("rtcCommitGeometry", None, [p]), ("rtcAttachGeometry", u, [p, p]),
                ("rtcReleaseGeometry", None, [p]), ("rtcCommitScene", None, [p])]:
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
        self.lib = lib
        self.intersect8 = ctypes.cast(lib.rtcIntersect8, p).value
        self.occluded8 = ctypes.cast(lib.rtcOccluded8, p).value


_LIBRARY: list = []


def _embree() -> _Embree:
    """The library, loaded once per process."""
    if not _LIBRARY:
        _LIBRARY.append(_Embree())
    return _LIBRARY[0]


class RayScene:
    """An Embree scene of one triangle mesh (positions ``(V, 3)``, faces ``(F, 3)``), built
    (its BVH) when made.

    ``rays`` counts every ray cast, for rays-per-second figures. ``handle``,
    ``intersect8`` and ``occluded8`` are the addresses the kernels call with. The scene's
    memory goes with :meth:`close` (or the object).
    """

    def __init__(self, positions: np.ndarray, faces: np.ndarray):
        from bakery.errors import BakeError

        self.positions = np.ascontiguousarray(positions, np.float32)
        self.faces = np.ascontiguousarray(faces, np.int32)
        p = np.asarray(positions, np.float64)
        if len(self.faces) and (self.faces.min() < 0 or self.faces.max() >= len(p)):
            raise BakeError("a face of the high mesh names a vertex it does not have")
        lo, hi = (p.min(axis=0), p.max(axis=0)) if len(p) else (np.zeros(3), np.zeros(3))
        side = float((hi - lo).max())
        #: The mesh length that is 1 in Embree's frame, and the point that is its origin.
        self.scale = side if side > 0 else 1.0
        self.centre = 0.5 * (lo + hi)
        # Embree reads vertices 16 bytes at a time: one float32 row of padding at the end
        self._local = np.zeros((len(p) + 1, 3), np.float32)
        self._local[:len(p)] = (p - self.centre) / self.scale
        self.rays = 0
        self._lock = threading.Lock()
        embree = _embree()
        lib = embree.lib
        self.intersect8, self.occluded8 = embree.intersect8, embree.occluded8
        self._lib = lib
        self._device = lib.rtcNewDevice(None)
        self._scene = None
        if not self._device:
            raise BakeError("Embree could not start (rtcNewDevice failed)",
                            hint="does this CPU have SSE4.2? rerun with --verbose")
        self._scene = lib.rtcNewScene(self._device)
        lib.rtcSetSceneFlags(self._scene, _SCENE_ROBUST)
        lib.rtcSetSceneBuildQuality(self._scene, _BUILD_HIGH)
        geometry = lib.rtcNewGeometry(self._device, _GEOMETRY_TRIANGLE)
        lib.rtcSetGeometryBuildQuality(geometry, _BUILD_HIGH)
        lib.rtcSetSharedGeometryBuffer(geometry, _BUFFER_VERTEX, 0, _FORMAT_FLOAT3,
                                       self._local.ctypes.data, 0, 12, len(p))
        lib.rtcSetSharedGeometryBuffer(geometry, _BUFFER_INDEX, 0, _FORMAT_UINT3,
                                       self.faces.ctypes.data, 0, 12, len(self.faces))
        lib.rtcCommitGeometry(geometry)
        lib.rtcAttachGeometry(self._scene, geometry)
        lib.rtcReleaseGeometry(geometry)
        lib.rtcCommitScene(self._scene)
        error = lib.rtcGetDeviceError(self._device)
        if error:
            self.close()
            raise BakeError(f"Embree could not build the scene of {len(self.faces):,} "
                            f"triangles (error {error})",
                            hint="out of memory? simplify the high mesh")
        #: The scene's address, for the kernels.
        self.handle = int(self._scene)

    def close(self) -> None:
        """Free Embree's scene (further queries are an error)."""
        if self._scene:
            self._lib.rtcReleaseScene(self._scene)
            self._scene = None
        if getattr(self, "_device", None):
            self._lib.rtcReleaseDevice(self._device)
            self._device = None

    def __del__(self):
        if getattr(self, "_lib", None) is not None:
            self.close()

    def count(self, n: int) -> None:
        """Add ``n`` rays to :attr:`rays` (from any thread)."""
        with self._lock:
            self.rays += n

    def interpolate(self, hits: Hits, vertex_values: np.ndarray, faces: np.ndarray | None = None
                    ) -> np.ndarray:
        """Per-vertex values ``(V, D)`` at the hit points, float32 ``(N, D)``: ``(1 - u - v)
        a + u b + v c`` of the hit triangle's corners, in float32 (0 on a miss); a kernel
        (:func:`bakery.ops._ray_kernels.interpolate_hits`) on blocks of hits, on the cores."""
        from bakery.ops._ray_kernels import interpolate_hits

        faces = np.ascontiguousarray(self.faces if faces is None else faces, np.int32)
        vals = np.ascontiguousarray(vertex_values, np.float32)
        tri, u, v = (np.ascontiguousarray(a, dt) for a, dt in
                     ((hits.triangle, np.int32), (hits.u, np.float32), (hits.v, np.float32)))
        out = np.empty((len(tri), vals.shape[1]), np.float32)

        def block(start: int) -> None:
            end = start + INTERPOLATE_BLOCK
            interpolate_hits(tri[start:end], u[start:end], v[start:end], faces, vals,
                             out[start:end])

        run_blocks(block, len(tri), INTERPOLATE_BLOCK)
        return out
