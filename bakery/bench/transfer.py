"""Benchmark of ``bakery transfer``: rays per second and a normal + AO bake from a high mesh
of about a million triangles, against Blender's Cycles selected-to-active bake of the same
pair with the same settings, in the same run (when ``bpy`` is installed; skipped cleanly
otherwise: see :mod:`bakery.bench.blender` for ``BAKERY_BPY_PYTHON``).

The pair: the high mesh a sphere of radius 1 displaced by a sum of sines (amplitude 0.03),
an icosphere of ``level`` subdivisions (8: 1,310,720 triangles) written as binary PLY; the
low mesh a UV sphere (64 x 32) as OBJ. Both tools bake a tangent-space normal map (8-bit
PNG, OpenGL green, per-pixel bitangent) and AO with ``ao_rays`` rays per texel out to 0.25,
rays reaching 0.06 in front of and behind the low surface, on 2 threads, each as a fresh
process timed whole (mesh import included). The two normal maps are compared where both
cover the texel (mean and 99th-percentile angle).

Rays per second (total, and per core: over :data:`bakery.ops.raycast.THREADS`) are those
of bakery's ray stages (projection and hemisphere, from its report), against a baseline
measured in the same run: the bare ``embreex`` binding (its ``EmbreeScene.run``, one call
per block of :data:`bakery.ops.raycast.CHUNK` rays, the blocks on the same threads) on the
same kind of work: the projection rays of an even subset of the covered texels (the same
rays bakery casts) and ``ao_rays`` cosine-distributed occlusion rays from each of their
hits (numpy's generator), out to the AO distance, in the same unit-box frame.

Two more sections: supersampling rows (:func:`supersampling`), and a multi-part asset
(:func:`multipart`): three nested parts baked into one atlas with bake groups
(``--match suffix``) against the same bake with no matching, against each part baked
alone (the error no matching makes: the parts steal each other's rays) and against
Cycles' selected-to-active bake of each part from its own high part.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from bakery.bench.common import measure_child, write_json

REACH = 0.06
AO_DISTANCE = 0.25
#: Rays of the bare-embreex baseline, at most (an even subset of the texels).
BASELINE_RAYS = 12_000_000
#: Sub-sample counts of the supersampling rows, and of their reference.
SAMPLE_ROWS = (1, 4, 16)
REFERENCE_SAMPLES = 64
#: The supersampling rows' chart: the low sphere's UVs squeezed into this rectangle
#: (scale, shift), off the texel grid, so that its rim cuts texels.
CHART = ((0.71, 0.67), (0.137, 0.171))
#: The multi-part section's parts: name, radius, centre and displacement frequencies; each
#: a low UV sphere and a high displaced icosphere (:func:`_bumpy_sphere`), nested like
#: layers of clothing on a body, 0.02 to 0.04 apart: within reach of each other.
PARTS = (("body", 1.0, (0.0, 0.0, 0.0), (9, 7, 23)),
         ("shirt", 1.03, (0.01, 0.0, 0.0), (11, 5, 19)),
         ("coat", 1.06, (0.02, 0.0, 0.0), (6, 13, 17)))
#: Displacement amplitude of the high parts (mesh units) and reach of their rays.
PART_AMPLITUDE = 0.025
PART_REACH = 0.06
#: Each part's chart is a row of the atlas, inset by this fraction of its cell.
PART_PAD = 1 / 32


def _uv_sphere() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The unit UV sphere of the low meshes (64 x 32 quads, each split in two, one triangle
    at the poles): positions (its normals too), faces and UVs (u around y, v up)."""
    u = np.linspace(0.0, 1.0, 65)
    v = np.linspace(0.0, 1.0, 33)
    uu, vv = np.meshgrid(u, v)
    theta, phi = np.pi * (1.0 - vv), 2 * np.pi * uu
    p = np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), np.sin(theta) * np.cos(phi)], -1)
    faces = []
    for j in range(32):
        for i in range(64):
            a = j * 65 + i
            if j:
                faces.append((a, a + 1, a + 66))
            if j != 31:
                faces.append((a, a + 66, a + 65))
    return p.reshape(-1, 3), np.array(faces), np.stack([uu, vv], -1).reshape(-1, 2)


def _bumpy_sphere(level: int, radius: float, amplitude: float, freq: tuple) -> tuple:
    """An icosphere of ``level`` subdivisions displaced radially: radius ``radius +
    amplitude (sin(fx x) sin(fy y) + 0.5 sin(fz z))`` at the unit direction (x, y, z),
    ``freq`` (fx, fy, fz); its vertices and faces."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=level)
    d = np.asarray(ico.vertices)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    fx, fy, fz = freq
    r = radius + amplitude * (np.sin(fx * d[:, 0]) * np.sin(fy * d[:, 1]) +
                              0.5 * np.sin(fz * d[:, 2]))
    return d * r[:, None], np.asarray(ico.faces)


def make_pair(folder: Path, level: int) -> tuple[Path, Path, int]:
    """The low OBJ and high PLY of the module docstring; the high mesh's triangle count."""
    import trimesh

    from bakery.io.meshes import Mesh, save_mesh

    pos, faces, uvs = _uv_sphere()
    low = Mesh(pos, faces, uvs, pos.copy(), "low")
    save_mesh(folder / "low.obj", low)
    vertices, tris = _bumpy_sphere(level, 1.0, 0.03, (9, 7, 23))
    high = trimesh.Trimesh(vertices, tris, process=False)
    (folder / "high.ply").write_bytes(high.export(file_type="ply"))
    return folder / "low.obj", folder / "high.ply", len(tris)


def _write_obj(path: Path, parts: list) -> None:
    """An OBJ of named objects: ``parts`` holds ``(name, positions, faces, uvs, normals)``
    (``uvs`` and ``normals`` per vertex, or None)."""
    import io

    out, base = io.StringIO(), 1
    for name, pos, faces, uvs, normals in parts:
        out.write(f"o {name}\n")
        np.savetxt(out, pos, "v %.7f %.7f %.7f")
        if uvs is not None:
            np.savetxt(out, uvs, "vt %.7f %.7f")
        if normals is not None:
            np.savetxt(out, normals, "vn %.7f %.7f %.7f")
        f = np.asarray(faces) + base
        if uvs is not None and normals is not None:
            np.savetxt(out, np.repeat(f, 3, axis=1), "f %d/%d/%d %d/%d/%d %d/%d/%d")
        else:
            np.savetxt(out, f, "f %d %d %d")
        base += len(pos)
    path.write_text(out.getvalue())


def make_parts(folder: Path, level: int) -> dict:
    """The multi-part scene of :func:`multipart` in ``folder``: ``low.obj`` and ``high.obj``
    (every part, objects ``<name>_low`` / ``<name>_high``), ``low_<name>.obj`` and
    ``high_<name>.obj`` (each part alone), and the low mesh's UVs, faces and each low
    triangle's part index (to rasterise)."""
    low, high, part_of = [], [], []
    uvs_all, faces_all, base = [], [], 0
    sphere, sphere_faces, sphere_uvs = _uv_sphere()
    rows = len(PARTS)
    for k, (name, radius, centre, freq) in enumerate(PARTS):
        uvs = np.stack([PART_PAD + sphere_uvs[:, 0] * (1 - 2 * PART_PAD),
                        (k + PART_PAD + sphere_uvs[:, 1] * (1 - 2 * PART_PAD)) / rows], -1)
        lo = (f"{name}_low", sphere * radius + centre, sphere_faces, uvs, sphere.copy())
        vertices, tris = _bumpy_sphere(level, radius, PART_AMPLITUDE, freq)
        hi = (f"{name}_high", vertices + centre, tris, None, None)
        _write_obj(folder / f"low_{name}.obj", [lo])
        _write_obj(folder / f"high_{name}.obj", [hi])
        low.append(lo)
        high.append(hi)
        uvs_all.append(uvs)
        faces_all.append(sphere_faces + base)
        base += len(uvs)
        part_of.append(np.full(len(sphere_faces), k))
    _write_obj(folder / "low.obj", low)
    _write_obj(folder / "high.obj", high)
    return {"low": folder / "low.obj", "high": folder / "high.obj",
            "uvs": np.concatenate(uvs_all), "faces": np.concatenate(faces_all),
            "part_of": np.concatenate(part_of),
            "high_triangles": sum(len(h[2]) for h in high)}


def supersampling(low: Path, high: Path, folder: Path, size: int, repeat: int = 3,
                  say=None) -> dict:
    """Rows of ``--samples`` :data:`SAMPLE_ROWS`: the object-space normal map (float EXR)
    of the pair with the low sphere's UVs squeezed into the :data:`CHART` rectangle,
    baked in this process (kernels warmed first), best wall time of ``repeat`` bakes
    (and of their raster, sample and ray stages: the part that grows with the samples;
    the rest is loading the meshes and building the scene), its ratio to the one-sample
    bake's, and the angle (RMS, max; degrees) to a
    :data:`REFERENCE_SAMPLES`-sample bake over the chart-edge texels (those whose 64
    sub-sample points are partly in the chart) and the inner ones."""
    from bakery.bakes.transfer import bake_transfer
    from bakery.io import images
    from bakery.io.meshes import load_mesh, save_mesh
    from bakery.ops import raster
    from bakery.registry import OPS

    say = say or (lambda _m: None)
    mesh = load_mesh(low)
    scale, shift = (np.asarray(a) for a in CHART)
    mesh.uvs = mesh.uvs * scale + shift
    chart = folder / "low_chart.obj"
    save_mesh(chart, mesh)
    fine = round(REFERENCE_SAMPLES ** 0.5)
    r = raster.rasterize(mesh.uvs, mesh.faces, size * fine, size * fine, conservative=False)
    frac = r.coverage.reshape(size, fine, size, fine).mean(axis=(1, 3))
    edge, inner = (frac > 0) & (frac < 1), frac == 1

    def bake(samples: int) -> tuple[float, float, np.ndarray]:
        out = folder / f"ss{samples}.exr"
        params = OPS["transfer"].parameters(map="object-normal", size=size, samples=samples,
                                            depth="float", padding=0, max_front=REACH,
                                            max_rear=REACH)
        best, rays = np.inf, np.inf
        for _ in range(repeat if samples != REFERENCE_SAMPLES else 1):
            t = time.perf_counter()
            rep = bake_transfer(params, output=out, low=chart, high=high, cage=None,
                                texture=None)
            best = min(best, time.perf_counter() - t)
            rays = min(rays, sum(rep.timings.get(k, 0.0) for k in
                                 ("raster", "samples", "projection", "hemisphere")))
        return best, rays, images.read_image(out)[0]

    bake(1)                                            # warm-up: kernels, imports
    _, _, ref = bake(REFERENCE_SAMPLES)
    rows = []
    for samples in SAMPLE_ROWS:
        seconds, sampling, img = bake(samples)
        deg = np.degrees(np.arccos(np.clip(np.sum(img * ref, -1), -1.0, 1.0)))
        rows.append({"samples": samples, "best_s": seconds, "sampling_s": sampling,
                     "edge_rms_deg": float(np.sqrt(np.mean(deg[edge] ** 2))),
                     "edge_max_deg": float(deg[edge].max()),
                     "inner_rms_deg": float(np.sqrt(np.mean(deg[inner] ** 2)))})
        say(f"--samples {samples}: {seconds:.2f}s, chart-edge error "
            f"{rows[-1]['edge_rms_deg']:.3f} deg RMS")
    for row in rows:
        row["ratio"] = row["best_s"] / rows[0]["best_s"]
        row["sampling_ratio"] = row["sampling_s"] / rows[0]["sampling_s"]
    return {"size": size, "repeat": repeat, "edge_texels": int(edge.sum()),
            "reference_samples": REFERENCE_SAMPLES, "rows": rows}


def _bakery(argv: list) -> None:
    """``bakery ARGV`` in this process (:func:`bakery.cli.main`); RuntimeError on failure."""
    from bakery.cli import main

    try:
        main([str(a) for a in argv])
    except SystemExit as exc:
        if exc.code:
            raise RuntimeError(f"bakery {' '.join(map(str, argv))}: exit {exc.code}") from None


def _normals(path: Path) -> np.ndarray:
    from bakery.io import images
    from bakery.ops.normals import decode_normal_map

    return decode_normal_map(images.read_image(path)[0][..., :3], is_integer=True)[0]


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angles (degrees) between the unit normals ``a`` and ``b`` (float32 arrays, the
    angle in float64 from the cross and dot products: 0 where they are equal)."""
    a, b = a.astype(np.float64), b.astype(np.float64)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1),
                                 np.einsum("...i,...i->...", a, b)))


def multipart(folder: Path, size: int, level: int, repeat: int = 3, python=None,
              say=None) -> dict:
    """The multi-part section: the scene of :func:`make_parts` (:data:`PARTS`, high
    icospheres of ``level`` subdivisions), a ``size``^2 tangent-space normal map (8-bit
    PNG) of every part in one atlas, rays :data:`PART_REACH` each way.

    Timed: ``bakery transfer ... --match suffix`` (each low part from its own high part)
    and, as the baseline, the same bake with no matching (every low texel against the
    whole high scene), each the whole command in this process (mesh import included),
    alternated, best of ``repeat`` after a warm-up bake (wall time, and apart the CPU
    time of this process's threads: the steadier figure on a loaded machine). Errors (angle, degrees) over the
    texels whose centre a low triangle covers, against the group-isolated reference: each
    part baked alone from its own files. With ``python`` (an interpreter with ``bpy``),
    Cycles' selected-to-active bake of the same atlas, one bake per part (its low object
    active, its high object selected, into the one image), each run a fresh process, the
    best of ``repeat`` by Blender's own import and bake times, compared with the matched
    bake over the same texels."""
    from bakery.ops import raster

    say = say or (lambda _m: None)
    scene = make_parts(folder, level)
    common = ["--size", size, "--max-front", PART_REACH, "--max-rear", PART_REACH, "-q"]

    def bake(out: Path, *extra, low=scene["low"], high=scene["high"]) -> tuple:
        t, cpu = time.perf_counter(), time.process_time()
        _bakery(["transfer", low, high, "-o", out, *common, *extra])
        return time.perf_counter() - t, time.process_time() - cpu

    matched, plain = folder / "parts_match.png", folder / "parts_none.png"
    bake(plain)                                        # warm-up: kernels, imports
    best = {"match": (np.inf, np.inf), "none": (np.inf, np.inf)}
    for _ in range(repeat):
        for key, args in (("match", (matched, "--match", "suffix")), ("none", (plain,))):
            best[key] = tuple(map(min, best[key], bake(*args)))
    say(f"multi-part: --match suffix {best['match'][0]:.2f}s, no matching "
        f"{best['none'][0]:.2f}s")

    r = raster.rasterize(scene["uvs"], scene["faces"], size, size, conservative=False)
    covered = r.coverage
    part = scene["part_of"][np.maximum(r.triangle, 0)]
    reference = np.zeros((size, size, 3), np.float32)
    for k, (name, *_rest) in enumerate(PARTS):
        alone = folder / f"parts_{name}.png"
        bake(alone, low=folder / f"low_{name}.obj", high=folder / f"high_{name}.obj")
        mine = covered & (part == k)
        reference[mine] = _normals(alone)[mine]
    ours = _normals(matched)
    errors = {}
    for key, path in (("match", matched), ("none", plain)):
        deg = _angles((_normals(path) if key == "none" else ours)[covered],
                      reference[covered])
        errors[key] = {"mean_deg": float(deg.mean()), "p99_deg": float(np.percentile(deg, 99)),
                       "over_1deg": float((deg > 1.0).mean())}
    out = {"size": size, "repeat": repeat, "parts": len(PARTS),
           "high_triangles": scene["high_triangles"], "covered_texels": int(covered.sum()),
           "match_s": best["match"][0], "none_s": best["none"][0],
           "ratio": best["match"][0] / best["none"][0], "match_cpu_s": best["match"][1],
           "none_cpu_s": best["none"][1], "cpu_ratio": best["match"][1] / best["none"][1],
           "match_vs_isolated": errors["match"],
           "none_vs_isolated": errors["none"]}
    say(f"multi-part against each part alone: --match {errors['match']['mean_deg']:.3f} deg "
        f"mean, no matching {errors['none']['mean_deg']:.3f} deg mean "
        f"({100 * errors['none']['over_1deg']:.1f}% of texels off by more than 1 deg)")
    if python is None:
        out["cycles"] = None
        return out
    from bakery.bench.blender import cycles_bake

    c = None
    for _ in range(repeat):                     # each a fresh process; the best kept
        try:
            run = cycles_bake(python, scene["low"], scene["high"], size,
                              folder / "cycles_parts", reach=PART_REACH,
                              margin=max(1, size // 128),
                              groups=[(f"{n}_low", [f"{n}_high"]) for n, *_rest in PARTS])
        except RuntimeError as exc:
            out["cycles"] = {"error": str(exc)[-500:]}
            say("Cycles failed (multi-part): " + out["cycles"]["error"])
            return out
        run["in_process_s"] = run["import_s"] + run["normal_s"]
        if c is None or run["in_process_s"] < c["in_process_s"]:
            c = run
    c["repeat"] = repeat
    deg = _angles(ours[covered], _normals(folder / "cycles_parts" / "normal.png")[covered])
    c["normal_vs_bakery"] = {"mean_deg": float(deg.mean()),
                             "p99_deg": float(np.percentile(deg, 99))}
    out["cycles"] = c
    say(f"Cycles {c['version']} multi-part: {c['wall_s']:.2f}s whole process (import "
        f"{c['import_s']:.2f}, {len(PARTS)} normal bakes {c['normal_s']:.2f})")
    return out


def _compare(ours: Path, theirs: Path) -> dict:
    from bakery.io import images
    from bakery.ops.normals import decode_normal_map

    a, _info_a = images.read_image(ours)
    b, _info_b = images.read_image(theirs)
    na, _ = decode_normal_map(a[..., :3], is_integer=True)
    nb, _ = decode_normal_map(b[..., :3], is_integer=True)
    # both cover: neither is the background (bakery pads with flat normals, Blender's
    # margin copies texels; compare the charts' interiors: not exactly flat in both)
    flat = np.array([0.0, 0.0, 1.0], np.float32)
    both = (np.abs(na - flat).sum(-1) > 1e-3) & (np.abs(nb - flat).sum(-1) > 1e-3)
    cos = np.clip(np.einsum("...i,...i->...", na[both], nb[both]), -1.0, 1.0)
    ang = np.degrees(np.arccos(cos))
    return {"compared_texels": int(both.sum()), "mean_deg": float(ang.mean()),
            "p99_deg": float(np.percentile(ang, 99))}


def bare_embreex(low: Path, high: Path, size: int, ao_rays: int, offset: float) -> dict:
    """The baseline of the module docstring: rays, seconds and rays per second of the bare
    ``embreex`` calls (scene build excluded), on :data:`bakery.ops.raycast.THREADS`
    threads."""
    from embreex import rtcore_scene as rtcs
    from embreex.mesh_construction import TriangleMesh

    from bakery.io.meshes import load_mesh
    from bakery.ops import raster
    from bakery.ops.parallel import run_blocks
    from bakery.ops.raycast import CHUNK, THREADS
    from bakery.ops.vectors import unit_vectors

    lo_mesh, hi_mesh = load_mesh(low), load_mesh(high)
    r = raster.rasterize(lo_mesh.uvs, lo_mesh.faces, size, size)
    texel = np.flatnonzero(r.coverage.ravel())
    stride = max(1, -(-len(texel) * (2 + ao_rays) // BASELINE_RAYS))
    texel = texel[::stride]
    fc = lo_mesh.faces
    p = raster.interpolate(r, lo_mesh.positions.astype(np.float32)[fc]).reshape(-1, 3)[texel]
    n = unit_vectors(raster.interpolate(r, lo_mesh.normals.astype(np.float32)[fc])
                     .reshape(-1, 3)[texel])
    pos = np.asarray(hi_mesh.positions, np.float64)
    centre = 0.5 * (pos.min(0) + pos.max(0))
    scale = float((pos.max(0) - pos.min(0)).max())
    scene = rtcs.EmbreeScene()
    TriangleMesh(scene, ((pos - centre) / scale).astype(np.float32), hi_mesh.faces)
    scene.run(np.zeros((1, 3), np.float32), np.ones((1, 3), np.float32))   # builds the BVH

    def local(x):
        return ((np.asarray(x, np.float64) - centre) / scale).astype(np.float32)

    def cast(o, d, far, **kw):
        def block(s):
            results[s // CHUNK] = scene.run(o[s:s + CHUNK], d[s:s + CHUNK], dists=far, **kw)
        results = [None] * (-(-len(o) // CHUNK))
        t = time.perf_counter()
        run_blocks(block, range(0, len(o), CHUNK), THREADS)
        return time.perf_counter() - t, results

    reach = float(np.float32((REACH + offset) / scale))
    t_front, front = cast(local(p - n * offset), n, reach, output=1)
    t_back, _ = cast(local(p + n * offset), np.ascontiguousarray(-n), reach, output=1)
    tfar = np.concatenate([b["tfar"] for b in front]) * scale - offset
    prim = np.concatenate([b["primID"] for b in front])
    hit = np.where((prim >= 0)[:, None], p + n * tfar[:, None], p)
    rng = np.random.default_rng(0)
    u1, u2 = rng.random((2, len(p), ao_rays), np.float32)
    rr, phi = np.sqrt(u1), 2 * np.pi * u2
    helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    t_axis = unit_vectors(np.cross(n, helper).astype(np.float32))
    b_axis = np.cross(n, t_axis)
    d = ((rr * np.cos(phi))[..., None] * t_axis[:, None] + (rr * np.sin(phi))[..., None]
         * b_axis[:, None] + np.sqrt(1 - u1)[..., None] * n[:, None]).astype(np.float32)
    o = np.repeat(local(hit + n * offset), ao_rays, axis=0)
    t_ao, _ = cast(o, d.reshape(-1, 3), float(np.float32(AO_DISTANCE / scale)),
                   query="OCCLUDED")
    rays = 2 * len(p) + len(o)
    seconds = t_front + t_back + t_ao
    return {"rays": rays, "seconds": seconds, "rays_per_second": rays / seconds,
            "texel_stride": stride, "threads": THREADS}


def run(size: int = 2048, level: int = 8, ao_rays: int = 16, progress=None,
        samples_size: int = 256, repeat: int = 3, parts_size: int = 1024,
        parts_level: int = 7) -> dict:
    """The benchmark of the module docstring; the multi-part section (:func:`multipart`)
    at ``parts_size``^2 with high parts of ``parts_level`` subdivisions (0: skipped)."""
    from bakery.bench.blender import blender_python, cycles_bake
    from bakery.ops.raycast import THREADS

    say = progress or (lambda _m: None)
    out: dict = {"benchmark": "transfer", "size": size, "ao_rays": ao_rays,
                 "threads": THREADS}
    with tempfile.TemporaryDirectory(prefix="bakery-bench-transfer-") as tmp:
        folder = Path(tmp)
        t = time.perf_counter()
        low, high, tris = make_pair(folder, level)
        out["high_triangles"] = tris
        say(f"made the pair ({tris:,} triangles) in {time.perf_counter() - t:.1f}s")
        cmd = [sys.executable, "-m", "bakery", "transfer", str(low), str(high), "-o",
               str(folder / "normal.png"), "--map", f"ao={folder / 'ao.png'}", "--size",
               str(size), "--ao-rays", str(ao_rays), "--ao-distance", str(AO_DISTANCE),
               "--max-front", str(REACH), "--max-rear", str(REACH), "--report",
               str(folder / "report.json"), "-q"]
        out["bakery_s"] = measure_child(cmd)["wall_s"]   # measured as Cycles' run is
        rep = json.loads((folder / "report.json").read_text())
        out["bakery_rays"] = rep["counts"]["rays"]
        out["bakery_rays_per_second"] = rep["figures"]["rays_per_second"]
        out["bakery_timings"] = rep["timings"]
        out["bakery_miss_rate"] = rep["figures"]["miss_rate"]
        out["bakery_ao_stderr_mean"] = rep["figures"]["ao_stderr_mean"]
        say(f"bakery: {out['bakery_s']:.2f}s whole command, "
            f"{out['bakery_rays_per_second'] / 1e6:.2f} M rays/s")
        out["bare_embreex"] = bare_embreex(low, high, size, ao_rays,
                                           rep["settings"]["ray_offset"])
        say(f"bare embreex: {out['bare_embreex']['rays_per_second'] / 1e6:.2f} M rays/s "
            f"on {out['bare_embreex']['rays']:,} rays")
        out["supersampling"] = supersampling(low, high, folder, samples_size, repeat, say)
        python = blender_python()
        if parts_size:
            parts = folder / "parts"
            parts.mkdir()
            out["multipart"] = multipart(parts, parts_size, parts_level, repeat, python, say)
        if python is None:
            out["cycles"] = None
            say("Blender (bpy) not installed: set BAKERY_BPY_PYTHON; Cycles column skipped")
            return out
        cyc = folder / "cycles"
        try:
            c = cycles_bake(python, low, high, size, cyc, ao_rays=ao_rays, reach=REACH,
                            ao_distance=AO_DISTANCE)
        except RuntimeError as exc:
            out["cycles"] = {"error": str(exc)[-500:]}
            say("Cycles failed: " + out["cycles"]["error"])
            return out
        wall = c["wall_s"]
        c["normal_vs_bakery"] = _compare(folder / "normal.png", cyc / "normal.png")
        out["cycles"] = c
        say(f"Cycles {c['version']}: {wall:.2f}s whole process (import {c['import_s']:.2f}, "
            f"normal {c['normal_s']:.2f}, AO {c['ao_s']:.2f})")
    return out


def render(result: dict) -> str:
    threads = result.get("threads", 2)
    rate = result["bakery_rays_per_second"]
    lines = [(f"transfer benchmark: {result['size']}^2 normal + AO ({result['ao_rays']} rays), "
             f"high mesh {result['high_triangles']:,} triangles, {threads} threads, "
              "fresh processes"),
             (f"bakery   {result['bakery_s']:8.2f} s whole command  "
             f"({result['bakery_rays']:,} rays, "
             f"{rate / 1e6:.2f} M rays/s in the ray stages, {rate / threads / 1e6:.2f} M "
             f"per core; AO standard error {result['bakery_ao_stderr_mean']:.3f} mean)")]
    bare = result.get("bare_embreex")
    if bare:
        lines.append(f"embreex  bare calls on the same work: {bare['rays_per_second'] / 1e6:.2f} M "
                     f"rays/s, {bare['rays_per_second'] / bare['threads'] / 1e6:.2f} M per core "
                     f"({bare['rays']:,} rays, every {bare['texel_stride']} texels); "
                     f"bakery's time per ray / bare embreex's "
                     f"{bare['rays_per_second'] / rate:.2f}")
    ss = result.get("supersampling")
    if ss:
        lines.append(f"supersampling: {ss['size']}^2 object-space normals, a chart with "
                     f"{ss['edge_texels']:,} edge texels; best of {ss['repeat']} bakes in "
                     f"process; error: angle to a {ss['reference_samples']}-sample bake")
        for row in ss["rows"]:
            lines.append(f"  --samples {row['samples']:<3} {row['best_s']:7.3f} s  ratio "
                         f"{row['ratio']:5.2f} (raster + rays {row['sampling_s']:.3f} s, ratio "
                         f"{row['sampling_ratio']:5.2f})  chart-edge error {row['edge_rms_deg']:.3f} deg "
                         f"RMS ({row['edge_max_deg']:.2f} max), inner "
                         f"{row['inner_rms_deg']:.3f} deg RMS")
    mp = result.get("multipart")
    if mp:
        lines += _render_multipart(mp)
    c = result.get("cycles")
    if c is None or "error" in c:
        lines.append(_cycles_missing(c, "Cycles  "))
    else:
        cmp = c["normal_vs_bakery"]
        lines.append(f"Cycles   {c['wall_s']:8.2f} s whole process ({c['version']}: import "
                     f"{c['import_s']:.2f}, normal {c['normal_s']:.2f}, AO {c['ao_s']:.2f})  "
                     f"ratio bakery/Cycles {result['bakery_s'] / c['wall_s']:.2f}")
        lines.append(f"normal maps differ by {cmp['mean_deg']:.2f} deg mean, "
                     f"{cmp['p99_deg']:.2f} deg p99 over {cmp['compared_texels']:,} texels")
    return "\n".join(lines)


def _cycles_missing(c: dict | None, label: str) -> str:
    """The line of a Cycles row that did not run: skipped without bpy, or its error."""
    if c is None:
        return f"{label} skipped (bpy not installed: BAKERY_BPY_PYTHON)"
    return f"{label} failed: {c['error']}"


def _render_multipart(mp: dict) -> list:
    none, match = mp["none_vs_isolated"], mp["match_vs_isolated"]
    lines = [(f"multi-part: {mp['parts']} parts, {mp['size']}^2 tangent-space normals in "
              f"one atlas, high parts {mp['high_triangles']:,} triangles; whole command in "
              f"process, best of {mp['repeat']}; error: angle to each part baked alone, "
              f"over {mp['covered_texels']:,} texels"),
             (f"  --match suffix {mp['match_s']:7.3f} s  ratio {mp['ratio']:5.2f} to no "
              f"matching ({mp['none_s']:.3f} s); CPU {mp['match_cpu_s']:.3f} s, ratio "
              f"{mp['cpu_ratio']:.2f} ({mp['none_cpu_s']:.3f} s)"),
             (f"  error --match {match['mean_deg']:.3f} deg mean ({match['p99_deg']:.3f} "
              f"p99); no matching {none['mean_deg']:.3f} deg mean ({none['p99_deg']:.2f} "
              f"p99, {100 * none['over_1deg']:.1f}% of texels off by more than 1 deg: the "
              f"steal)")]
    c = mp.get("cycles")
    if c is None or "error" in c:
        lines.append(_cycles_missing(c, "  Cycles"))
    else:
        cmp = c["normal_vs_bakery"]
        lines.append(f"  Cycles {c['version']}, one selected-to-active bake per part, best "
                     f"of {c['repeat']}: {c['in_process_s']:.3f} s import + bakes (import {c['import_s']:.3f}, "
                     f"bakes {c['normal_s']:.3f}; {c['wall_s']:.2f} s, CPU {c['cpu_s']:.2f} s whole "
                     f"process)  ratio "
                     f"bakery --match/Cycles {mp['match_s'] / c['in_process_s']:.2f}; normal "
                     f"maps differ by {cmp['mean_deg']:.2f} deg mean, {cmp['p99_deg']:.2f} "
                     f"deg p99")
    return lines


def plot(result: dict, path: str) -> bool:
    from bakery.bench.common import axes_plot

    def draw(ax):
        names, vals = ["bakery"], [result["bakery_s"]]
        c = result.get("cycles")
        if c and "wall_s" in c:
            names.append("Cycles")
            vals.append(c["wall_s"])
        ax.barh(names, vals)
        ax.set_xlabel("seconds (whole process)")

    return axes_plot(path, draw, size=(6, 2.5))


__all__ = ["plot", "render", "run", "write_json"]
