"""Golden comparisons for ``expect:`` entries, with the metric the output's kind calls for.

==========  ========================================================  =====================
metric      what is compared                                          tolerances (defaults)
==========  ========================================================  =====================
angle       normal maps (integer files decoded 2c - 1, float files    ``max_deg`` (0.5),
            signed): the angle between normals, over texels the       ``mean_deg`` (none)
            golden covers
ldr         integer images: per-texel max absolute difference on the  ``max_abs`` (1/255),
            0-1 scale; ``max_percent`` of texels may exceed it        ``max_percent`` (0)
abs         float data (signed included): per-texel max absolute      ``max_abs`` (1e-3),
            difference of the stored values                           ``max_percent`` (0)
hdr         float radiance: ``|log(1 + a) - log(1 + b)|`` (negative   ``max_log`` (1e-3),
            values clamped to 0) per channel                          ``max_percent`` (0)
mesh        meshes: vertex count, face count, largest vertex and      ``max_distance`` (1e-6
            UV distance; glTF TANGENTs (largest angle, signs) when    x diagonal), 1e-6 UV,
            the golden stores them                                    ``max_tangent_deg`` (0.01)
json        JSON numbers (spherical harmonics): the same structure,   ``max_abs`` (1e-6)
            the largest absolute difference of any number
==========  ========================================================  =====================

The metric follows the kind of data the op declares for the output
(:data:`bakery.registry.spec.KINDS`): normal maps ``angle``; meshes ``mesh``;
radiance and colour ``hdr`` in float files, ``ldr`` in integer ones; data and
signed data ``abs`` in float files, ``ldr`` in integer ones. An entry may name
another metric that suits the kind (:data:`SUITED`); a key the metric does not
read is refused when the recipe is validated (:func:`expect_problem`).

Every image a file holds is compared: each mip level, each cube face, each EXR
part (a level or face the output lacks or adds fails). On failure a difference
image (white = worst) is written for image metrics.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from bakery.values import EXTENSION_FORMATS, MESH_READ_EXTENSIONS, canonical_depth

if TYPE_CHECKING:   # numpy is imported where images are compared: validation stays light
    import numpy as np

#: Each metric and the tolerance keys it reads, with their defaults (None: see the table).
METRIC_KEYS: dict[str, dict[str, float | None]] = {
    "angle": {"max_deg": 0.5, "mean_deg": None},
    "ldr": {"max_abs": 1.0 / 255 + 1e-6, "max_percent": 0.0},
    "abs": {"max_abs": 1e-3, "max_percent": 0.0},
    "hdr": {"max_log": 1e-3, "max_percent": 0.0},
    "mesh": {"max_distance": None, "max_uv_distance": 1e-6, "max_tangent_deg": 0.01},
    "json": {"max_abs": 1e-6},
}
METRICS = tuple(METRIC_KEYS)
#: The metrics that suit each kind of output, the first the default for float files, the
#: second (when there is one) for integer files.
SUITED: dict[str, tuple[str, ...]] = {
    "normal": ("angle",), "object-normal": ("angle",), "mesh": ("mesh",), "json": ("json",),
    "radiance": ("hdr", "ldr", "abs"), "colour": ("hdr", "ldr", "abs"),
    "data": ("abs", "ldr"), "signed": ("abs", "ldr"),
}
#: The keys every ``expect:`` entry may have besides its metric's tolerances.
ENTRY_KEYS = ("golden", "metric")
#: Every key of an ``expect:`` entry: its type and what it says (``bakery schema``, docs).
EXPECT_KEYS: dict[str, tuple[type, str]] = {
    "golden": (str, "golden file, relative to the recipe"),
    "metric": (str, "angle, ldr, abs, hdr, mesh or json (default: from the output's kind)"),
    "max_deg": (float, "angle: largest angle between normals (degrees)"),
    "mean_deg": (float, "angle: largest mean angle between normals (degrees)"),
    "max_abs": (float, "ldr, abs, json: largest absolute difference (ldr: on the 0-1 scale)"),
    "max_percent": (float, "ldr, abs, hdr: percentage of texels allowed beyond the tolerance"),
    "max_log": (float, "hdr: largest |log(1 + a) - log(1 + b)|"),
    "max_distance": (float, "mesh: largest vertex distance (mesh units)"),
    "max_uv_distance": (float, "mesh: largest UV distance"),
    "max_tangent_deg": (float, "mesh: largest angle between glTF TANGENTs (degrees)"),
}
#: Formats of KTX2 / DDS files that store floats.
FLOAT_TEXTURE_FORMATS = ("rgba16f", "rgba32f", "bc6h")


def default_metric(kind: str, stores_float: bool) -> str:
    """The metric of an output holding ``kind`` in a float (or integer) file."""
    suited = SUITED[kind]
    return suited[0] if stores_float or len(suited) == 1 else suited[1]


def stores_float(path: Path, params: dict, format_choices: tuple[str, ...] = ()) -> bool:
    """Whether the image file ``path`` written with ``params`` (``depth``, ``format``) holds
    floats; ``format_choices`` are the op's ``format`` choices (``auto`` picks the second)."""
    ext = path.suffix.lower()
    if ext in (".ktx2", ".dds"):
        fmt = params.get("format", "auto")
        if fmt == "auto":
            fmt = format_choices[1] if len(format_choices) > 1 else "rgba8"
        return fmt in FLOAT_TEXTURE_FORMATS
    fmt = EXTENSION_FORMATS.get(ext)
    depth = params.get("depth")
    if depth is not None:
        return canonical_depth(depth) in ("half", "float")
    return fmt in ("openexr", "hdr")


def expect_problem(entry: dict, kind: str, float_file: bool) -> tuple[str, str] | None:
    """``(key, message)`` for the first thing wrong with an ``expect:`` entry of an output
    holding ``kind`` (a float file or not), or None. Refused: a metric that does not exist or
    does not suit the kind, and a key the metric does not read."""
    metric = entry.get("metric")
    if metric is not None:
        if metric not in METRIC_KEYS:
            from bakery.values import did_you_mean

            hint = did_you_mean(metric.lower(), METRIC_KEYS) if isinstance(metric, str) else None
            return "metric", (f"unknown metric '{metric}': use one of "
                              f"{', '.join(SUITED[kind])}" + (f" ({hint})" if hint else ""))
        if metric not in SUITED[kind]:
            return "metric", (f"metric '{metric}' does not suit the output, which holds "
                              f"{kind if kind != 'data' else 'unsigned'} data: use "
                              f"{' or '.join(SUITED[kind])}")
    else:
        metric = default_metric(kind, float_file)
    for key in entry:
        if key not in ENTRY_KEYS and key not in METRIC_KEYS[metric]:
            reads = ", ".join(METRIC_KEYS[metric])
            return key, (f"'{key}' is not a tolerance of the {metric} metric (the one for "
                         f"this {kind} output), which reads {reads}")
    return None


@dataclass
class Comparison:
    ok: bool
    metric: str
    figures: dict = field(default_factory=dict)
    message: str = ""
    diff: np.ndarray | None = None


def compare(output: Path, expect: dict, kind: str) -> Comparison:
    """Compare ``output`` with ``expect['golden']`` under the entry's metric (else the one
    for ``kind``) and tolerances: every image of the file (levels, faces, parts)."""
    golden = Path(expect["golden"])
    metric = expect.get("metric")
    if not golden.exists():
        return Comparison(False, metric or "?",
                          message=f"golden {golden} does not exist (run with --update-goldens)")
    if not output.exists():
        return Comparison(False, metric or "?", message=f"output {output} was not written")
    if output.suffix.lower() in MESH_READ_EXTENSIONS or kind == "mesh":
        return _compare_meshes(output, golden, expect)
    if kind == "json" or output.suffix.lower() == ".json":
        return _compare_json(output, golden, expect)
    a_images, integer = _images(output)
    b_images, _ = _images(golden)
    metric = metric or default_metric(kind, not integer)
    if metric not in SUITED.get(kind, METRICS):
        return Comparison(False, metric, message=f"metric '{metric}' does not suit {kind} "
                          "data")
    if [label for label, _ in a_images] != [label for label, _ in b_images]:
        return Comparison(False, metric, message="the file holds "
                          f"{_labels(a_images)}, the golden {_labels(b_images)}")
    worst: Comparison | None = None
    for (label, a), (_, b) in zip(a_images, b_images):
        if a.shape != b.shape:
            return Comparison(False, metric, message=f"{label}: size {a.shape} differs from "
                              f"the golden's {b.shape}")
        cmp = _compare_arrays(metric, a, b, integer, expect)
        if not cmp.ok and len(a_images) > 1:
            cmp.message = f"{label}: {cmp.message}"
        if worst is None or (worst.ok and not cmp.ok) or (
                worst.ok == cmp.ok and _badness(cmp) > _badness(worst)):
            worst = cmp
    return worst


def _badness(cmp: Comparison) -> float:
    return float(cmp.figures.get("max_deg", cmp.figures.get("max", 0.0)))


def _labels(items) -> str:
    labels = [label for label, _ in items]
    return f"{len(labels)} image(s) ({', '.join(labels[:8])}{', ...' if len(labels) > 8 else ''})"


def _images(path: Path) -> tuple[list[tuple[str, np.ndarray]], bool]:
    """Every image ``path`` holds, labelled (``level 1 face nx``, ``part px``), as float32
    ``(H, W, C)`` (integer files on the 0-1 scale), and whether the file stores integers."""
    from bakery.io import images

    if images.is_texture_container(path):
        from bakery.io.textures import decode_texture

        tex = images.read_texture(path)
        levels = decode_texture(tex)
        out = [(f"level {i}" + (f" face {f}" if tex.faces > 1 else ""), img)
               for i, faces in enumerate(levels) for f, img in enumerate(faces)]
        return out, tex.format not in FLOAT_TEXTURE_FORMATS
    info = images.read_info(path)
    if info.subimages > 1:
        return [(f"part {name}", img) for name, img in images.read_subimages(path)], \
            info.is_integer
    levels = images.read_mip_levels(path) if path.suffix.lower() in (".exr", ".tif", ".tiff") \
        else [images.read_image(path)[0]]
    return [(f"level {i}", img) for i, img in enumerate(levels)] if len(levels) > 1 else \
        [("image", levels[0])], info.is_integer


def _compare_arrays(metric: str, a: np.ndarray, b: np.ndarray, integer: bool,
                    expect: dict) -> Comparison:
    import numpy as np

    defaults = METRIC_KEYS[metric]
    if metric == "angle":
        return _angle(a, b, integer, expect)
    if metric == "hdr":
        d = np.abs(np.log1p(np.maximum(a, 0)) - np.log1p(np.maximum(b, 0))).max(axis=-1)
        tol = float(expect.get("max_log", defaults["max_log"]))
    else:
        d = np.abs(a - b).max(axis=-1)
        tol = float(expect.get("max_abs", defaults["max_abs"]))
    return _judge(metric, d, tol, float(expect.get("max_percent", 0.0)))


def _judge(metric, d, tol, max_percent) -> Comparison:
    over = d > tol
    percent = 100.0 * float(over.mean())
    ok = percent <= max_percent
    figures = {"max": float(d.max()), "percent_over": percent, "tolerance": tol}
    msg = "" if ok else (f"{percent:.3f}% of texels differ by more than {tol:g} "
                         f"(allowed {max_percent:g}%); worst {d.max():.4g}")
    return Comparison(ok, metric, figures, msg, None if ok else d / max(float(d.max()), 1e-30))


def _angle(a, b, integer: bool, expect) -> Comparison:
    import numpy as np

    from bakery.ops.normals import reconstruct_z
    from bakery.ops.quantise import decode_unsigned
    from bakery.ops.vectors import angle_deg

    def normals(px):
        n = decode_unsigned(px[..., :3]) if integer else px[..., :3]
        return reconstruct_z(n[..., :2]) if n.shape[-1] == 2 else n   # X/Y maps (BC5)

    na, nb = normals(a), normals(b)
    valid = np.linalg.norm(nb, axis=-1) > 0.5
    if not valid.any():
        return Comparison(False, "angle", message="the golden holds no normals")
    ang = np.zeros(valid.shape, np.float32)
    ang[valid] = angle_deg(na[valid], nb[valid])
    max_deg, mean = float(ang[valid].max()), float(ang[valid].mean())
    tol = float(expect.get("max_deg", 0.5))
    ok = max_deg <= tol and ("mean_deg" not in expect or mean <= float(expect["mean_deg"]))
    msg = "" if ok else f"normals differ by up to {max_deg:.3f} deg (mean {mean:.4f}); " \
                        f"allowed {tol:g} deg" + (f", mean {expect['mean_deg']:g}"
                                                  if "mean_deg" in expect else "")
    return Comparison(ok, "angle", {"max_deg": max_deg, "mean_deg": mean}, msg,
                      None if ok else ang / max(max_deg, 1e-30))


def _compare_json(output: Path, golden: Path, expect: dict) -> Comparison:
    """Two JSON documents: the same structure, every number within ``max_abs``."""
    import json

    def leaves(doc, at=""):
        if isinstance(doc, dict):
            for key in sorted(doc):
                yield from leaves(doc[key], f"{at}/{key}")
        elif isinstance(doc, list):
            for i, item in enumerate(doc):
                yield from leaves(item, f"{at}/{i}")
        else:
            yield at, doc

    try:
        a = list(leaves(json.loads(output.read_text(encoding="utf-8"))))
        b = list(leaves(json.loads(golden.read_text(encoding="utf-8"))))
    except (OSError, ValueError) as exc:
        return Comparison(False, "json", message=f"cannot read the JSON: {exc}")
    if [k for k, _ in a] != [k for k, _ in b]:
        return Comparison(False, "json", message="the JSON structure differs from the golden's")
    tol = float(expect.get("max_abs", METRIC_KEYS["json"]["max_abs"]))
    worst, where = 0.0, ""
    for (key, x), (_, y) in zip(a, b):
        if isinstance(x, (int, float)) and isinstance(y, (int, float)) and \
                not isinstance(x, bool) and not isinstance(y, bool):
            d = abs(float(x) - float(y))
            if not d <= worst:
                worst, where = d, key
        elif x != y:
            return Comparison(False, "json", message=f"{key}: {x!r} differs from {y!r}")
    ok = worst <= tol
    return Comparison(ok, "json", {"max": worst}, "" if ok else
                      f"{where}: numbers differ by {worst:.4g} (allowed {tol:g})")


def _compare_meshes(output: Path, golden: Path, expect: dict) -> Comparison:
    import numpy as np

    from bakery.io.meshes import load_mesh
    from bakery.ops.meshgeom import bbox_diagonal

    a, b = load_mesh(output), load_mesh(golden)
    if (a.n_vertices, a.n_faces) != (b.n_vertices, b.n_faces):
        return Comparison(False, "mesh", message=f"{a.n_vertices} vertices / {a.n_faces} faces, "
                          f"the golden has {b.n_vertices} / {b.n_faces}")
    dist = float(np.linalg.norm(a.positions - b.positions, axis=1).max())
    tol = float(expect.get("max_distance", 1e-6 * bbox_diagonal(b.positions)))
    uv = 0.0
    if (a.uvs is None) != (b.uvs is None):
        return Comparison(False, "mesh", message="one mesh has UVs and the other not")
    if a.uvs is not None:
        uv = float(np.abs(a.uvs - b.uvs).max())
    uv_tol = float(expect.get("max_uv_distance", 1e-6))
    ok = dist <= tol and uv <= uv_tol
    msg = "" if ok else f"vertices move up to {dist:.3g} (allowed {tol:.3g}), UVs up to " \
                        f"{uv:.3g} (allowed {uv_tol:g})"
    figures = {"max_distance": dist, "max_uv_distance": uv}
    tangent = _compare_tangents(output, golden, expect)
    if tangent is not None:
        t_ok, t_figures, t_msg = tangent
        figures.update(t_figures)
        ok = ok and t_ok
        msg = "; ".join(m for m in (msg, t_msg) if m)
    return Comparison(ok, "mesh", figures, msg)


def _compare_tangents(output: Path, golden: Path, expect: dict):
    """glTF TANGENTs of two meshes: the largest angle and the signs that differ; None when
    the golden stores none."""
    import numpy as np

    if golden.suffix.lower() not in (".glb", ".gltf"):
        return None
    from bakery.io.gltf import read_tangents

    b = read_tangents(golden)
    if b is None:
        return None
    a = read_tangents(output) if output.suffix.lower() in (".glb", ".gltf") else None
    if a is None or len(a) != len(b):
        return False, {}, "the golden stores tangents and the output does not (or fewer)"
    cos = np.einsum("ij,ij->i", a[:, :3], b[:, :3]) / np.maximum(
        np.linalg.norm(a[:, :3], axis=1) * np.linalg.norm(b[:, :3], axis=1), 1e-30)
    deg = float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max()) if len(a) else 0.0
    signs = int((np.sign(a[:, 3]) != np.sign(b[:, 3])).sum())
    tol = float(expect.get("max_tangent_deg", 0.01))
    ok = deg <= tol and signs == 0
    msg = "" if ok else (f"tangents turn up to {deg:.3g} deg (allowed {tol:g}), "
                         f"{signs} signs differ")
    return ok, {"max_tangent_deg": deg, "tangent_signs_differ": signs}, msg


def write_diff(path: Path, diff: np.ndarray) -> str:
    """A grey difference image (white = the worst texel) as PNG."""
    import numpy as np

    from bakery.io import images

    images.write_image(path, np.clip(diff, 0, 1).astype(np.float32), colorspace="data")
    return str(path)
