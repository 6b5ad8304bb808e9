"""The cube's face table: texel directions, the face a direction falls in, texel solid angles.

Faces +X, -X, +Y, -Y, +Z, -Z (index 0 to 5); face texel ``(x, y)`` of an
``N x N`` face has ``sc = 2 (x + 0.5) / N - 1``, ``tc = 2 (y + 0.5) / N - 1``
(row 0 at tc near -1) and looks along the direction of docs/conventions.md
section 6 (see :mod:`bakery.ops.cube`).
"""

from __future__ import annotations

import numpy as np

from bakery.values import MAX_SIDE as MAX_FACE_SIZE  # noqa: F401 -- largest face accepted

FACES = ("+X", "-X", "+Y", "-Y", "+Z", "-Z")


def face_directions(face: int, n: int, sc: np.ndarray | None = None,
                    tc: np.ndarray | None = None) -> np.ndarray:
    """Unnormalised directions ``(..., 3)`` float32 of face ``face``.

    Without ``sc``/``tc``, the ``N x N`` texel centres; otherwise the given
    face coordinates (any shape, broadcast together).
    """
    if sc is None or tc is None:
        t = (2.0 * (np.arange(n, dtype=np.float32) + 0.5) / n - 1.0).astype(np.float32)
        sc, tc = t[None, :], t[:, None]
    sc, tc = np.broadcast_arrays(np.asarray(sc, np.float32), np.asarray(tc, np.float32))
    one = np.ones_like(sc)
    table = {
        0: (one, -tc, -sc),
        1: (-one, -tc, sc),
        2: (sc, one, tc),
        3: (sc, -one, -tc),
        4: (sc, -tc, one),
        5: (-sc, -tc, -one),
    }
    return np.stack(table[face], axis=-1).astype(np.float32, copy=False)


def direction_to_face(d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Face index (int8), sc and tc (float32) of directions ``(..., 3)``: the inverse table.

    The face is the component of largest magnitude; ties go to X before Y
    before Z, positive before negative being decided by the sign. A zero
    vector maps to the centre of +Z.
    """
    d = np.asarray(d, np.float32)
    x, y, z = d[..., 0], d[..., 1], d[..., 2]
    ax, ay, az = np.abs(x), np.abs(y), np.abs(z)
    is_x = (ax >= ay) & (ax >= az)
    is_y = ~is_x & (ay >= az)
    face = np.where(is_x, np.where(x >= 0, 0, 1),
                    np.where(is_y, np.where(y >= 0, 2, 3), np.where(z >= 0, 4, 5))).astype(np.int8)
    major = np.where(is_x, ax, np.where(is_y, ay, az))
    zero = major == 0
    face[zero] = 4
    inv = np.float32(1.0) / np.where(zero, np.float32(1.0), major)
    # numerators from the table (sc, tc): +X (-z, -y), -X (z, -y), +Y (x, z), -Y (x, -z),
    # +Z (x, -y), -Z (-x, -y); |major| is divided out below
    pos = np.where(is_x, x, np.where(is_y, y, z)) >= 0
    sc_num = np.where(is_x, np.where(pos, -z, z), np.where(is_y | pos, x, -x))
    tc_num = np.where(is_y, np.where(pos, z, -z), -y)
    sc = np.clip(sc_num * inv, -1.0, 1.0).astype(np.float32, copy=False)
    tc = np.clip(tc_num * inv, -1.0, 1.0).astype(np.float32, copy=False)
    sc[zero] = 0.0
    tc[zero] = 0.0
    return face, sc, tc


#: rows of the corner function computed at a time by :func:`texel_solid_angles`
_OMEGA_BLOCK_ROWS = 128


def texel_solid_angles(n: int, dtype=np.float64) -> np.ndarray:
    """Solid angle (steradians, ``(N, N)`` of ``dtype``) of each texel of an ``N x N`` face.

    Exact: the area on the unit sphere of the projected square, from
    ``f(a, b) = atan2(a b, sqrt(a^2 + b^2 + 1))``. The six faces sum to 4 pi.
    Computed in float64 a block of rows at a time (temporaries of a block only), then
    stored as ``dtype``.
    """
    e = 2.0 * np.arange(n + 1, dtype=np.float64) / n - 1.0
    a = e[None, :]
    out = np.empty((n, n), dtype)
    prev = None
    for r0 in range(0, n + 1, _OMEGA_BLOCK_ROWS):
        b = e[r0:r0 + _OMEGA_BLOCK_ROWS, None]
        f = np.arctan2(a * b, np.sqrt(a * a + b * b + 1.0))
        rows = f if prev is None else np.concatenate([prev, f])
        first = r0 - (0 if prev is None else 1)     # corner row index of rows[0]
        d = rows[1:, 1:] - rows[1:, :-1] - rows[:-1, 1:] + rows[:-1, :-1]
        out[first:first + len(d)] = d
        prev = f[-1:]
    return out
