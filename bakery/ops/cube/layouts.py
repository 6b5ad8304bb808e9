"""Single-image cube layouts: crosses and strips, as DirectXTex's texassemble arranges them."""

from __future__ import annotations

import numpy as np

from bakery.errors import BakeError, named

# (column, row, rotated 180 degrees) of each face in each single-image layout
LAYOUT_CELLS = {
    "hcross": ((4, 3), [(2, 1, False), (0, 1, False), (1, 0, False), (1, 2, False),
                        (1, 1, False), (3, 1, False)]),
    "vcross": ((3, 4), [(2, 1, False), (0, 1, False), (1, 0, False), (1, 2, False),
                        (1, 1, False), (1, 3, False)]),
    "vcross-fnz": ((3, 4), [(2, 1, False), (0, 1, False), (1, 0, False), (1, 2, False),
                            (1, 1, False), (1, 3, True)]),
    "strip": ((6, 1), [(i, 0, False) for i in range(6)]),
    "vstrip": ((1, 6), [(0, i, False) for i in range(6)]),
}


def assemble(faces: np.ndarray, layout: str) -> np.ndarray:
    """One image of ``faces`` ``(6, N, N, C)`` in a cross or strip layout (empty cells 0), of
    the faces' own sample type."""
    (cols, rows), cells = LAYOUT_CELLS[layout]
    _, n, _, c = faces.shape
    img = np.zeros((rows * n, cols * n, c), faces.dtype)
    for f, (cx, cy, rot) in enumerate(cells):
        face = faces[f, ::-1, ::-1] if rot else faces[f]
        img[cy * n:(cy + 1) * n, cx * n:(cx + 1) * n] = face
    return img


def detect_layout(h: int, w: int) -> str:
    """The single-image layout implied by an aspect ratio (vcross for 3:4)."""
    for name, ((cols, rows), _) in LAYOUT_CELLS.items():
        if name == "vcross-fnz":
            continue
        if w * rows == h * cols and w % cols == 0:
            return name
    raise BakeError(f"a {w} x {h} image is neither a cross (4:3, 3:4) nor a strip (6:1, 1:6)",
                    hint=f"give {named('layout')}, or six face files with {named('layout')} faces")


def split(image: np.ndarray, layout: str) -> np.ndarray:
    """The six faces ``(6, N, N, C)`` of a cross or strip image: the inverse of :func:`assemble`."""
    (cols, rows), cells = LAYOUT_CELLS[layout]
    h, w, c = image.shape
    if w * rows != h * cols or w % cols:
        raise BakeError(f"a {w} x {h} image does not fit the {layout} layout ({cols}:{rows})",
                        hint=f"check {named('layout')}")
    n = w // cols
    faces = np.empty((6, n, n, c), np.float32)
    for f, (cx, cy, rot) in enumerate(cells):
        face = image[cy * n:(cy + 1) * n, cx * n:(cx + 1) * n]
        faces[f] = face[::-1, ::-1] if rot else face
    return faces
