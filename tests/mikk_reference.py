"""The reference MikkTSpace (``mikktspace.c``, compiled by you) as a development oracle.

Nothing of the reference is shipped: set ``BAKERY_MIKKTSPACE_LIB`` to a shared library
built from the public reference, for example::

    gcc -O2 -shared -fPIC mikktspace.c -o libmikktspace.so

and the tests that compare bakery's port with it bit for bit run; without it they skip.
This module drives the library's documented C interface (``SMikkTSpaceInterface``)
through ctypes callbacks.
"""

from __future__ import annotations

import ctypes
import os

import numpy as np

_F = ctypes.POINTER(ctypes.c_float)


class _Context(ctypes.Structure):
    pass


_CTX = ctypes.POINTER(_Context)
_GET_N = ctypes.CFUNCTYPE(ctypes.c_int, _CTX)
_GET_V = ctypes.CFUNCTYPE(ctypes.c_int, _CTX, ctypes.c_int)
_GET_ATTR = ctypes.CFUNCTYPE(None, _CTX, _F, ctypes.c_int, ctypes.c_int)
_SET_BASIC = ctypes.CFUNCTYPE(None, _CTX, _F, ctypes.c_float, ctypes.c_int, ctypes.c_int)
_SET_FULL = ctypes.CFUNCTYPE(None, _CTX, _F, _F, ctypes.c_float, ctypes.c_float, ctypes.c_int,
                             ctypes.c_int, ctypes.c_int)


class _Interface(ctypes.Structure):
    _fields_ = [("getNumFaces", _GET_N), ("getNumVerticesOfFace", _GET_V),
                ("getPosition", _GET_ATTR), ("getNormal", _GET_ATTR),
                ("getTexCoord", _GET_ATTR), ("setTSpaceBasic", _SET_BASIC),
                ("setTSpace", _SET_FULL)]


_Context._fields_ = [("interface", ctypes.POINTER(_Interface)), ("user", ctypes.c_void_p)]


def library():
    """The compiled reference, or None when ``BAKERY_MIKKTSPACE_LIB`` is not set."""
    path = os.environ.get("BAKERY_MIKKTSPACE_LIB")
    if not path or not os.path.exists(path):
        return None
    lib = ctypes.CDLL(path)
    lib.genTangSpaceDefault.argtypes = [_CTX]
    lib.genTangSpaceDefault.restype = ctypes.c_int
    return lib


def reference_tangents(lib, positions, normals, uvs, polygons):
    """The reference's tangent ``(P, 4, 3)`` and sign ``(P, 4)`` float32 per polygon corner."""
    pos = np.ascontiguousarray(positions, np.float32)
    nrm = np.ascontiguousarray(normals, np.float32)
    tex = np.ascontiguousarray(uvs, np.float32)
    polys = np.asarray(polygons, np.int64)
    sizes = np.where(polys[:, 3] >= 0, 4, 3)
    tangent = np.zeros((len(polys), 4, 3), np.float32)
    sign = np.zeros((len(polys), 4), np.float32)

    def put(src, out, f, v, n):
        vert = polys[f, v]
        for k in range(n):
            out[k] = float(src[vert, k])

    def set_basic(_ctx, t, s, f, v):
        tangent[f, v] = (t[0], t[1], t[2])
        sign[f, v] = s

    callbacks = _Interface(
        _GET_N(lambda _c: len(polys)),
        _GET_V(lambda _c, f: int(sizes[f])),
        _GET_ATTR(lambda _c, out, f, v: put(pos, out, f, v, 3)),
        _GET_ATTR(lambda _c, out, f, v: put(nrm, out, f, v, 3)),
        _GET_ATTR(lambda _c, out, f, v: put(tex, out, f, v, 2)),
        _SET_BASIC(set_basic),
        _SET_FULL())
    context = _Context(ctypes.pointer(callbacks), None)
    assert lib.genTangSpaceDefault(ctypes.byref(context)) == 1
    return tangent, sign
