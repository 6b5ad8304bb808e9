"""A Wavefront OBJ reader that keeps what tangent frames need: quads, seams, parts.

bakery's own reader (numpy, no per-vertex Python loop) instead of trimesh's for ``.obj``:
trimesh triangulates quads on load, and MikkTSpace takes quads whole (a quad's two halves
share their frames). It reads ``v`` (x y z, a fourth weight or vertex colours ignored),
``vt`` (u v, a third coordinate ignored), ``vn``, ``f`` with ``v``, ``v/vt``, ``v//vn`` or
``v/vt/vn`` corners (negative indices count back from the last element read), and ``o`` /
``g`` names, which start a new part, and ``usemtl`` names, the material of the faces after
them (until the next ``usemtl``; faces before the first have none, as do those after a
``usemtl`` without a name). Lines of other kinds (``mtllib``, ``s``, ``l``, ``p``, comments)
are skipped.

Output: per corner of each face, its position, UV and normal indices (0-based; -1 where
the file gives none), the face sizes, each face's part and each face's material. Indices
are 64-bit: one beyond +-2^63 is refused as damaged, as is one beyond the elements the file
has.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np


class ObjError(ValueError):
    """The file is not valid OBJ text (the message says which line)."""


@dataclass
class ObjData:
    positions: np.ndarray      # (Vp, 3) float64
    uvs: np.ndarray            # (Vt, 2) float64
    normals: np.ndarray        # (Vn, 3) float64
    corners: np.ndarray        # (C, 3) int64: position, uv, normal index per corner (-1: none)
    sizes: np.ndarray          # (P,) corners per face
    face_part: np.ndarray      # (P,) part index of each face
    part_names: list
    colours: np.ndarray | None = None   # (Vp, 3) float64 "v x y z r g b" colours, as written
    #: (P,) index into ``material_names`` of each face's ``usemtl`` material, -1 for none;
    #: None when the file has no ``usemtl`` line
    face_material: np.ndarray | None = None
    material_names: list | None = None


def _numbers(text: str, dtype, count: int) -> np.ndarray:
    """``count`` numbers of ``dtype`` from whitespace-separated ``text``, parsed in C
    (``np.fromstring``: 5x faster than ``np.array(text.split())``); where the text holds
    anything else, the slow path, which raises ValueError as before."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)   # a short read: checked below
        try:
            out = np.fromstring(text, dtype=dtype, sep=" ")
        except ValueError:
            out = None
    if out is not None and out.size == count:
        return out
    return np.array(text.split(), dtype=dtype)   # OverflowError beyond int64: callers say so


def _floats(rows: list, width: int, kind: str) -> np.ndarray:
    """(N, width) numbers from the text after the keyword of each line (extra numbers,
    such as a vertex weight or colour, are ignored)."""
    if not rows:
        return np.zeros((0, width))
    try:
        joined = " ".join(rows)
        flat = _numbers(joined, np.float64, width * len(rows))
        if flat.size == width * len(rows):
            return flat.reshape(-1, width)
        parts = [r.split() for r in rows]
        short = [r for r in parts if len(r) < width]
        if short:
            raise ObjError(f"a '{kind}' line has fewer than {width} numbers: "
                           f"{' '.join(short[0])[:60]!r}")
        return np.array([r[:width] for r in parts], dtype=np.float64)
    except (ValueError, OverflowError):
        raise ObjError(f"a '{kind}' line holds something other than numbers") from None


# "\n" + keyword rather than a MULTILINE "^": the regex engine then scans for the literal
# (3x faster on large files); the text is given a leading "\n" so line 1 matches too
_LINE = {kind: re.compile(rf"\n{kind}[ \t]+([^\n]*)") for kind in ("v", "vt", "vn", "f")}
_PART = re.compile(r"\n[og](?:[ \t]+([^\n]*))?(?=\n|$)")
_ANY_PART = re.compile(r"\n[og][ \t\n]")
_MATERIAL = re.compile(r"\nusemtl(?:[ \t]+([^\n]*))?(?=\n|$)")


def read_obj(data: bytes, check_size=None) -> ObjData:
    """Parse OBJ text; :class:`ObjError` for damaged content.

    ``check_size(vertices, triangles)``, when given, is called with the number of ``v``
    lines and of triangles (n-gons fanned) before the arrays are made; it raises to refuse
    them."""
    text = "\n" + data.decode("utf-8", errors="replace").replace("\r\n", "\n").replace("\r", "\n")
    v_rows = _LINE["v"].findall(text)
    vt_rows = _LINE["vt"].findall(text)
    vn_rows = _LINE["vn"].findall(text)
    if check_size is not None:
        check_size(len(v_rows), 0)
    positions = _floats(v_rows, 3, "v")
    colours = _vertex_colours(v_rows)
    uvs = _floats(vt_rows, 2, "vt")
    normals = _floats(vn_rows, 3, "vn")
    has_parts = _ANY_PART.search(text) is not None
    has_materials = _MATERIAL.search(text) is not None
    starts = None                    # each face line's position, found when needed
    if has_parts or has_materials:
        part_marks = _marks(_PART, text) if has_parts else []
        material_marks = _marks(_MATERIAL, text) if has_materials else []
        f_rows, where = _sectioned_faces(text, [p for p, _ in part_marks + material_marks])
    else:
        f_rows = _LINE["f"].findall(text)
    joined = " \n".join(f_rows)
    tokens = joined.split()
    sizes = _row_sizes(joined, len(f_rows))
    if check_size is not None:
        check_size(len(v_rows), int(np.maximum(sizes - 2, 0).sum()))
    corners = _corner_indices(tokens)
    if has_parts:
        part_names, face_part = _parts(part_marks, where)
    else:
        part_names, face_part = [""], np.zeros(len(f_rows), np.int64)
    material_names = face_material = None
    if has_materials:
        material_names, face_material = _materials(material_marks, where)
    if len(corners) and corners.min() < 0:
        if starts is None:
            starts = np.array([m.start() for m in _LINE["f"].finditer(text)], np.int64)
        # negative indices count back from the elements read before the face line
        at = np.stack([_count_before(_LINE[k], text, starts) for k in ("v", "vt", "vn")], 1)
        at = np.repeat(at, sizes, axis=0)
        corners = np.where(corners < 0, corners + at + 1, corners)
    corners = corners - 1            # 1-based -> 0-based; "none" (0) becomes -1
    for k, (limit, kind) in enumerate([(len(positions), "vertex"), (len(uvs), "texture"),
                                       (len(normals), "normal")]):
        col = corners[:, k]
        if len(col) and (col.max() >= limit or col.min() < -1 or (k == 0 and col.min() < 0)):
            worst = int(col.max()) + 1 if col.max() >= limit else int(col.min()) + 1
            raise ObjError(f"a face refers to {kind} {worst} of the {limit} the file has")
    return ObjData(positions, uvs, normals, corners, sizes, face_part, part_names, colours,
                   face_material, material_names)


def _vertex_colours(v_rows: list) -> np.ndarray | None:
    """The colours of ``v x y z r g b`` lines (the extension MeshLab and ZBrush write):
    ``(N, 3)``, when every ``v`` line holds exactly six numbers; else None."""
    if not v_rows or len(v_rows[0].split()) != 6:
        return None
    try:
        flat = _numbers(" ".join(v_rows), np.float64, 6 * len(v_rows))
    except (ValueError, OverflowError):
        return None
    if flat.size != 6 * len(v_rows) or (_row_sizes(" \n".join(v_rows), len(v_rows)) != 6).any():
        return None
    return flat.reshape(-1, 6)[:, 3:6]


def _row_sizes(joined: str, n_rows: int) -> np.ndarray:
    """Tokens per row of ``joined`` (rows ended by " \\n"), counted without a Python loop."""
    if n_rows == 0:
        return np.zeros(0, np.int64)
    raw = np.frombuffer((joined + " \n").encode("utf-8", "replace"), np.uint8)
    blank = (raw == 32) | (raw == 9) | (raw == 10) | (raw == 13)
    starts = np.flatnonzero(~blank[1:] & blank[:-1]) + 1       # a token begins
    if raw.size and not blank[0]:
        starts = np.concatenate([[0], starts])
    rows = np.searchsorted(np.flatnonzero(raw == 10), starts)
    return np.bincount(rows, minlength=n_rows)[:n_rows].astype(np.int64)


def _marks(pattern, text: str) -> list[tuple[int, str]]:
    """``(position, name)`` of each part or ``usemtl`` line of ``pattern`` in ``text``
    (its leading newline's position; the name stripped, "" for none)."""
    return [(m.start(), (m.group(1) or "").strip()) for m in pattern.finditer(text)]


def _sectioned_faces(text: str, marks: list) -> tuple[list, np.ndarray]:
    """The face rows of ``text`` and, for each, a position in the text that lies in the
    same section between the part and ``usemtl`` lines at ``marks`` (positions) as the
    face line (the start of its section): the text is cut at those lines and each piece's
    face lines found at once, with no object made per face."""
    cuts = sorted({0, *marks})
    rows: list = []
    counts = []
    for a, b in zip(cuts, [*cuts[1:], len(text)], strict=True):
        found = _LINE["f"].findall(text, a, b)
        rows += found
        counts.append(len(found))
    return rows, np.repeat(np.asarray(cuts, np.int64), counts)


def _count_before(pattern, text: str, starts: np.ndarray) -> np.ndarray:
    where = np.array([m.start() for m in pattern.finditer(text)], np.int64)
    return np.searchsorted(where, starts)


def _parts(marks: list, face_starts: np.ndarray) -> tuple[list, np.ndarray]:
    """Part names (of the ``o`` / ``g`` lines at ``marks`` that have faces after them) and
    each face's part."""
    if not marks:
        return [""], np.zeros(len(face_starts), np.int64)
    where = np.array([0] + [p for p, _ in marks], np.int64)
    names = [""] + [n for _, n in marks]
    section = np.searchsorted(where, face_starts, side="right") - 1
    used, face_part = np.unique(section, return_inverse=True)
    return [names[i] for i in used], face_part.astype(np.int64)


def _materials(marks: list, face_starts: np.ndarray) -> tuple[list, np.ndarray]:
    """The ``usemtl`` names (of the lines at ``marks``) faces use, in order of first use,
    and each face's index into them, -1 for a face before the first ``usemtl`` or after one
    without a name."""
    names = [""] + [n for _, n in marks]
    where = np.array([-1] + [p for p, _ in marks], np.int64)
    section = np.searchsorted(where, face_starts, side="right") - 1
    used: dict = {}
    table = np.full(len(names), -1, np.int64)
    for k in np.unique(section):    # ascending: the sections in file order, as the faces
        if names[k]:
            table[k] = used.setdefault(names[k], len(used))
    return list(used), table[section]


def _corner_indices(tokens: list) -> np.ndarray:
    """(C, 3) 1-based indices from corner tokens; 0 where a slot is empty."""
    if not tokens:
        return np.zeros((0, 3), np.int64)
    joined = " ".join(tokens)
    slashes = joined.count("/")
    first = tokens[0].count("/")
    n = len(tokens)
    try:
        if slashes == first * n:
            if first == 0:
                out = np.zeros((n, 3), np.int64)
                out[:, 0] = _numbers(joined, np.int64, n)
                return out
            if first == 1:
                out = np.zeros((n, 3), np.int64)
                out[:, :2] = _numbers(joined.replace("/", " "), np.int64, 2 * n).reshape(-1, 2)
                return out
            doubles = joined.count("//")
            if first == 2 and doubles == 0:
                return _numbers(joined.replace("/", " "), np.int64, 3 * n).reshape(-1, 3)
            if first == 2 and doubles == n:
                ac = _numbers(joined.replace("//", " "), np.int64, 2 * n).reshape(-1, 2)
                out = np.zeros((n, 3), np.int64)
                out[:, 0], out[:, 2] = ac[:, 0], ac[:, 1]
                return out
        # mixed forms: one token at a time
        out = np.zeros((n, 3), np.int64)
        for i, tok in enumerate(tokens):
            for k, part in enumerate(tok.split("/")[:3]):
                if part:
                    out[i, k] = int(part)
        return out
    except ValueError:
        raise ObjError("a face line holds something other than vertex indices") from None
    except OverflowError:
        raise ObjError("a face line holds an index beyond +-2^63") from None
