"""A generated bad-input and fault corpus, run as a user's scripts would run bakery.

Every case is made at test time from small valid seeds: truncated and
bit-flipped images and meshes at several cut points, zero-byte files,
folders named like files, text with image extensions, decompression bombs
by header, NaN/Inf/1e30 values, degenerate meshes, YAML bombs and deep
nesting, outputs onto inputs, and (as root, where a tmpfs can be mounted) a
full disk. For each case: the exit code is of the expected class and never
1 (internal error) or a signal; a refusal names the file; no traceback; no
temporary file is left; every file that existed before is byte-identical
unless it is an output that completed.
"""

from __future__ import annotations

import os
import random
import shutil
import struct
import subprocess
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from support import uv_sphere

from bakery.io import images
from bakery.io.files import is_temp_name
from bakery.io.meshes import save_mesh

# ------------------------------------------------------------------ seeds


def _png_header_bomb(w: int, h: int) -> bytes:
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + \
            struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
            + chunk(b"IDAT", zlib.compress(b"\0" * 16)) + chunk(b"IEND", b""))


def _image_seeds(folder: Path) -> dict[str, bytes]:
    rng = np.random.default_rng(7)
    h = rng.random((16, 16, 1), dtype=np.float32)
    out = {}
    for name, kw in (("h8.png", {}), ("h16.png", {"depth": "uint16"}), ("h.exr", {}),
                     ("h.jpg", {}), ("h.tif", {}), ("h.hdr", {})):
        data = np.repeat(h, 3, axis=2) if name.endswith((".jpg", ".hdr")) else h
        images.write_image(folder / name, data, **kw)
        out[name] = (folder / name).read_bytes()
        (folder / name).unlink()
    return out


def _mesh_seeds(folder: Path) -> dict[str, bytes]:
    out = {}
    for name in ("m.obj", "m.glb", "m.ply"):
        save_mesh(folder / name, uv_sphere(12, 6))
        out[name] = (folder / name).read_bytes()
        (folder / name).unlink()
    return out


def _mutations(data: bytes, seed: int) -> list[tuple[str, bytes]]:
    """Truncations at several cut points and bit flips (fixed seeds: the same corpus each run)."""
    n = len(data)
    cuts = sorted({0, 1, 8, 33, n // 4, n // 2, n - 1})
    out = [(f"cut{c}", data[:c]) for c in cuts if c < n]
    rng = random.Random(seed)
    for k in range(6):
        d = bytearray(data)
        for _ in range(1 + k * 3):
            i = rng.randrange(n)
            d[i] ^= 1 << rng.randrange(8)
        out.append((f"flip{k}", bytes(d)))
    return out


@dataclass
class Case:
    name: str
    files: dict            # relative path -> bytes (or None for a folder)
    argv: list
    codes: tuple           # allowed exit codes
    names: str | None = None   # a refusal must name this file
    may_change: tuple = ()     # files the case may legitimately move or rewrite


def _cases(seed_dir: Path) -> list[Case]:
    cases: list[Case] = []
    imgs = _image_seeds(seed_dir)
    meshes = _mesh_seeds(seed_dir)
    for i, (name, data) in enumerate(sorted(imgs.items())):
        stem, ext = os.path.splitext(name)
        for tag, bad in _mutations(data, i):
            bad_name = f"{stem}_{tag}{ext}"
            cases.append(Case(f"normal/{bad_name}", {bad_name: bad},
                              ["normal", bad_name, "-o", "out.exr"], (0, 4, 5), bad_name))
            cases.append(Case(f"info/{bad_name}", {bad_name: bad}, ["info", bad_name],
                              (0, 4), bad_name))
        cases.append(Case(f"text/{name}", {f"t{ext}": b"this is not an image\n"},
                          ["normal", f"t{ext}", "-o", "out.exr"], (4,), f"t{ext}"))
        cases.append(Case(f"folder/{name}", {f"d{ext}": None},
                          ["normal", f"d{ext}", "-o", "out.exr"], (4,), f"d{ext}"))
    # every byte of the headers, its top bit flipped (EXR headers hold text and offsets)
    for seed, span in (("h.exr", 320), ("h16.png", 64), ("h.tif", 64), ("h.jpg", 64)):
        ext = os.path.splitext(seed)[1]
        for i in range(min(span, len(imgs[seed]))):
            d = bytearray(imgs[seed])
            d[i] ^= 0x80
            cases.append(Case(f"header{ext}/{i}", {f"f{ext}": bytes(d)}, ["info", f"f{ext}"],
                              (0, 4), f"f{ext}"))
    ktx2 = b"\xabKTX 20\xbb\r\n\x1a\n" + struct.pack("<9I", 37, 1, 16, 16, 0, 0, 1, 1, 0)
    for tag, bad in [("header", ktx2), *_mutations(ktx2 + bytes(64), 50)]:
        cases.append(Case(f"ktx2/{tag}", {f"k_{tag}.ktx2": bad},
                          ["normal", f"k_{tag}.ktx2", "-o", "out.exr"], (4,), f"k_{tag}.ktx2"))
    for w, h in ((100000, 100000), (20000, 20000), (1, 10 ** 9)):
        cases.append(Case(f"bomb/{w}x{h}", {"b.png": _png_header_bomb(w, h)},
                          ["normal", "b.png", "-o", "out.png"], (4,), "b.png"))
    cases.append(Case("budget", {"h.exr": imgs["h.exr"]},
                      ["--max-samples", "100", "normal", "h.exr", "-o", "o.png"], (4,), "h.exr"))
    for i, (name, data) in enumerate(sorted(meshes.items())):
        stem, ext = os.path.splitext(name)
        for tag, bad in _mutations(data, 100 + i):
            bad_name = f"{stem}_{tag}{ext}"
            cases.append(Case(f"mesh/{bad_name}", {bad_name: bad},
                              ["normal", "--space", "object", "--mesh", bad_name, "-o", "o.png",
                               "--size", "16"], (0, 4, 5), bad_name))
        cases.append(Case(f"mesh-text/{name}", {f"t{ext}": b"garbage \x00\xff\xfe text"},
                          ["unwrap", f"t{ext}", "-o", "u.obj"], (4,), f"t{ext}"))
    cases += _value_cases(imgs, meshes)
    cases += _recipe_cases(imgs)
    cases += _clobber_cases(imgs, meshes)
    return cases


def _exr(values: np.ndarray) -> bytes:
    """A float EXR holding ``values`` as they are, NaN and Inf included (bakery refuses to
    write those, so OpenImageIO writes them here)."""
    import tempfile

    import OpenImageIO as oiio

    values = np.ascontiguousarray(values, np.float32)
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / "v.exr"
        out = oiio.ImageOutput.create(str(p))
        out.open(str(p), oiio.ImageSpec(values.shape[1], values.shape[0], values.shape[2],
                                        "float"))
        out.write_image(values)
        out.close()
        return p.read_bytes()


def _obj(text: str) -> bytes:
    return text.encode()


def _value_cases(imgs, meshes) -> list[Case]:
    nan = np.full((8, 8, 1), 0.5, np.float32)
    nan[2:4, 2:4] = np.nan
    nan[5, 5] = np.inf
    allnan = np.full((8, 8, 1), np.nan, np.float32)
    huge = np.zeros((8, 8, 1), np.float32)
    huge[4:] = 1e30
    env_nan = np.ones((8, 16, 3), np.float32)
    env_nan[0, :] = np.nan
    tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nf 1/1 2/2 3/3\n"
    return [
        Case("nan-heights", {"n.exr": _exr(nan)}, ["normal", "n.exr", "-o", "o.png"], (0,)),
        Case("nan-heights-error", {"n.exr": _exr(nan)},
             ["normal", "n.exr", "-o", "o.png", "--on-nonfinite", "error"], (4,), "n.exr"),
        Case("all-nan", {"a.exr": _exr(allnan)}, ["normal", "a.exr", "-o", "o.png"], (5,)),
        Case("1e30-heights", {"b.exr": _exr(huge)}, ["normal", "b.exr", "-o", "o.png"], (0, 5)),
        Case("1e30-scale", {"h.exr": imgs["h.exr"]},
             ["normal", "h.exr", "-o", "o.png", "--scale", "1e30"], (2, 5)),
        Case("nan-env", {"e.exr": _exr(env_nan)}, ["cubemap", "e.exr", "-o", "c.exr", "--size",
                                                    "4", "--layout", "hcross"], (0,)),
        Case("nan-normal-map", {"e.exr": _exr(np.ones((8, 48, 3))), "n.exr": _exr(
            np.dstack([nan, nan, nan]))},
            ["preview", "e.exr", "-o", "p.png", "--size", "16", "--normal-map", "n.exr"], (0, 4)),
        Case("one-triangle", {"t.obj": _obj(tri)},
             ["normal", "--space", "object", "--mesh", "t.obj", "-o", "o.png", "--size", "8"], (0,)),
        Case("degenerate-faces", {"d.obj": _obj("v 0 0 0\nv 0 0 0\nv 0 0 0\nvt 0 0\nvt 0 0\n"
                                                 "vt 0 0\nf 1/1 2/2 3/3\nf 1/1 3/3 2/2\n")},
             ["normal", "--space", "object", "--mesh", "d.obj", "-o", "o.png", "--size", "8"],
             (0, 4, 5)),
        Case("uv-1e34", {"u.obj": _obj(tri.replace("vt 1 0", "vt 1.9e34 0"))},
             ["normal", "--space", "object", "--mesh", "u.obj", "-o", "o.png", "--size", "8"],
             (4,), "u.obj"),
        Case("uv-nan", {"u.obj": _obj(tri.replace("vt 1 0", "vt nan 0"))},
             ["normal", "--space", "object", "--mesh", "u.obj", "-o", "o.png", "--size", "8",
              "--if-no-uvs", "refuse"], (4,), "u.obj"),
        Case("position-nan", {"p.obj": _obj(tri.replace("v 1 0 0", "v nan 0 0"))},
             ["unwrap", "p.obj", "-o", "u.obj"], (4,), "p.obj"),
        Case("face-index-out-of-range", {"f.obj": _obj(tri + "f 1/1 2/2 9/3\n")},
             ["normal", "--space", "object", "--mesh", "f.obj", "-o", "o.png", "--size", "8"],
             (0, 4), "f.obj"),
        Case("lines-only", {"l.obj": _obj("v 0 0 0\nv 1 0 0\nl 1 2\n")},
             ["unwrap", "l.obj", "-o", "u.obj"], (4,), "l.obj"),
        Case("ten-gon", {"g.obj": _obj("".join(f"v {np.cos(a):.4f} {np.sin(a):.4f} 0\n" for a in
                                               np.linspace(0, 6, 10)) + "f " +
                                       " ".join(str(i) for i in range(1, 11)) + "\n")},
             ["unwrap", "g.obj", "-o", "u.obj"], (0, 5)),
        # MikkTSpace compares every pair of corners at one position: refused, not minutes
        Case("ngon-100000", {"g.obj": _big_ngon(100_000)}, ["tangents", "g.obj", "-o", "t.glb"],
             (5,), "g.obj"),
        Case("stacked-300000", {"s.obj": _obj(tri.replace("f 1/1 2/2 3/3\n", "")
                                              + "f 1/1 2/2 3/3\n" * 300_000)},
             ["tangents", "s.obj", "-o", "t.glb"], (5,), "s.obj"),
        Case("stacked-300000-raster", {"s.obj": _obj(tri.replace("f 1/1 2/2 3/3\n", "")
                                                     + "f 1/1 2/2 3/3\n" * 300_000)},
             ["normal", "--space", "object", "--mesh", "s.obj", "-o", "o.png", "--size", "256"],
             (5,), "s.obj"),
        *_gltf_cases(),
    ]


def _big_ngon(n: int) -> bytes:
    """One n-gon on the unit circle with UVs (no unwrap needed)."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    xy = np.stack([np.cos(a), np.sin(a)], 1)
    text = "".join(f"v {x:.6f} {y:.6f} 0\nvt {0.5 + x / 2:.6f} {0.5 + y / 2:.6f}\n"
                   for x, y in xy)
    return (text + "f " + " ".join(f"{i}/{i}" for i in range(1, n + 1)) + "\n").encode()


def _gltf_cases() -> list[Case]:
    """Hostile glTF fields (each once a crash, a hang or an internal error): exit 4 naming
    the file."""
    import base64
    import json

    blob = (np.array([[0, 1, 0], [1, 1, 0], [0, 0, 0]], np.float32).tobytes()
            + np.array([0, 1, 2], np.uint16).tobytes() + b"\0\0")

    def doc(**edits) -> dict:
        d = {"asset": {"version": "2.0"}, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
             "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
             "buffers": [{"byteLength": len(blob), "uri": "data:;base64,"
                          + base64.b64encode(blob).decode()}],
             "bufferViews": [{"buffer": 0, "byteLength": 36},
                             {"buffer": 0, "byteOffset": 36, "byteLength": 6}],
             "accessors": [{"bufferView": 0, "componentType": 5126, "count": 3,
                            "type": "VEC3"},
                           {"bufferView": 1, "componentType": 5123, "count": 3,
                            "type": "SCALAR"}]}
        for key, value in edits.items():
            kind, index, field = key.split("__")
            d[kind][int(index)][field] = value
        return d
    texts = {
        "stride-negative": json.dumps(doc(bufferViews__0__byteStride=-1048576)),
        "stride-1": json.dumps(doc(bufferViews__0__byteStride=1)),
        "stride-4": json.dumps(doc(bufferViews__0__byteStride=4)),
        "count-1e400": json.dumps(doc(accessors__0__count=1)).replace(
            '"count": 1', '"count": 1e400', 1),
        "count-2e9": json.dumps(doc(accessors__0__count=2_000_000_000)),
        "count-3e8-zeros": json.dumps(doc(accessors__0__bufferView=None)).replace(
            '"bufferView": null, ', "").replace('"count": 3', '"count": 300000000', 1),
        "position-vec2": json.dumps(doc(accessors__0__type="VEC2")),
        "view-offset-negative": json.dumps(doc(bufferViews__1__byteOffset=-4096)),
        "deep-json": json.dumps(doc()).replace('"asset"', '"extras": ' + "[" * 100000
                                               + "]" * 100000 + ', "asset"', 1),
        "buffer-dev-zero": json.dumps(doc(buffers__0__uri="/dev/zero")),
        "buffer-dotdot": json.dumps(doc(buffers__0__uri="%2e%2e/secret.bin")),
    }
    return [Case(f"gltf/{name}", {"m.gltf": text.encode()},
                 ["tangents", "m.gltf", "-o", "t.glb"], (4,), "m.gltf")
            for name, text in texts.items()]


def _recipe(body: str) -> bytes:
    return ("version: 1\n" + body).encode()


def _recipe_cases(imgs) -> list[Case]:
    laughs = "".join(f"{c}: &{c} [" + ",".join([f"*{p}"] * 9 if p else ['"lol"'] * 9) + "]\n"
                     for c, p in zip("abcdefghi", [None, *"abcdefgh"], strict=True))
    base = "inputs: {h: h.png}\nproducts:\n"
    h = {"h.png": imgs["h8.png"]}
    bodies = {
        "billion-laughs": laughs + "products: {}\n",
        "recursive-alias": "x: &x [*x]\nproducts: {}\n",
        "deep-nesting": "x: " + "[" * 1000 + "]" * 1000 + "\nproducts: {}\n",
        "deep-mapping": "x: " + "{a: " * 200 + "1" + "}" * 200 + "\nproducts: {}\n",
        "op-list": base + "  a: {op: [normal], height: h, output: o.png}\n",
        "op-mapping": base + "  a: {op: {x: 1}, height: h, output: o.png}\n",
        "int-name": base + "  1: {op: normal, height: h, output: o.png}\n",
        "null-name": base + "  ~: {op: normal, height: h, output: o.png}\n",
        "nul-in-path": base + '  a: {op: normal, height: h, output: "o\\0.png"}\n',
        "long-name": base + f"  a: {{op: normal, height: h, output: {'x' * 300}.png}}\n",
        "long-path": base + f"  a: {{op: normal, height: h, output: {'/'.join(['d' * 200] * 25)}"
                            ".png}\n",
        "output-onto-input": base + "  a: {op: normal, height: h, output: h.png}\n",
        "output-onto-recipe": base + "  a: {op: normal, height: h, output: r.yaml}\n",
        "two-documents": base + "  a: {op: normal, height: h, output: o.png}\n---\nversion: 1\n",
        "list-top": None,
        "scalar-param-list": base + "  a: {op: normal, height: h, scale: [1], output: o.png}\n",
        "mips-onto-input": "inputs: {h: o_mip1.png}\nproducts:\n"
                           "  a: {op: normal, height: h, mips: true, output: o.png}\n",
        "spectral-clamp": base + "  a: {op: normal, height: h, kernel: spectral, output: o.png}\n",
        "bad-face-names": "inputs: {e: e.exr}\nproducts:\n  a: {op: cubemap, latlong: e, size: 4,"
                          " face_names: 'a,b', output: c.exr}\n",
    }
    cases = []
    for name, body in bodies.items():
        text = b"- 1\n- 2\n" if body is None else _recipe(body)
        files = {**h, "r.yaml": text}
        if name == "mips-onto-input":
            files = {"o_mip1.png": imgs["h8.png"], "r.yaml": text}
        cases.append(Case(f"recipe/{name}", files, ["bake", "r.yaml"], (3,), "r.yaml"))
    recipe_ok = _recipe(base + "  a: {op: normal, height: h, output: out/a.png}\n")
    for name, content in (("null", b"null"), ("list", b"[]"), ("number", b"42"),
                          ("string-entry", b'{"format": 2, "files": {}, "products": {"a": "x"}}'),
                          ("deep", b"[" * 20000 + b"]" * 20000), ("binary", bytes(range(256)))):
        state = ".r.yaml.bakery-state.json"
        cases.append(Case(f"state/{name}", {**h, "r.yaml": recipe_ok, state: content},
                          ["bake", "r.yaml"], (0,), may_change=(state,)))
    cases.append(Case("recipe/two-spellings", {**h, "r.yaml": _recipe(
        base + "  a: {op: normal, height: h, output: out/x.png}\n"
               "  b: {op: normal, height: h, scale: 2, output: out/../out/x.png}\n")},
        ["bake", "r.yaml"], (3,), "r.yaml"))
    cases.append(Case("recipe/outside", {**h, "r.yaml": _recipe(
        base + "  a: {op: normal, height: h, output: ../x.png}\n")}, ["bake", "r.yaml"], (3,),
        "r.yaml"))
    cases.append(Case("recipe/set-outside", {**h, "r.yaml": _recipe(
        "vars: {d: out}\n" + base + "  a: {op: normal, height: h, output: '${d}/x.png'}\n")},
        ["bake", "r.yaml", "--set", "d=../.."], (3,), "r.yaml"))
    cases.append(Case("recipe/quiet-failure", {"h.png": b"not a png", "r.yaml": _recipe(
        base + "  a: {op: normal, height: h, output: out/a.png}\n")},
        ["bake", "r.yaml", "-q"], (4,), "h.png"))
    cases.append(Case("recipe/nul-bytes", {"r.yaml": b"version: 1\x00\nproducts: {}\n"},
                      ["bake", "r.yaml"], (3,), "r.yaml"))
    cases.append(Case("recipe/binary", {"r.yaml": bytes(range(256)) * 4}, ["bake", "r.yaml"],
                      (3,), "r.yaml"))
    return cases


def _clobber_cases(imgs, meshes) -> list[Case]:
    h = {"h.png": imgs["h8.png"]}
    m = {"m.obj": meshes["m.obj"]}
    return [
        Case("clobber/output", h, ["normal", "h.png", "-o", "h.png"], (2,), "h.png"),
        Case("clobber/dotdot", {**h, "d/x": b""}, ["normal", "h.png", "-o", "d/../h.png"], (2,),
             "h.png"),
        Case("clobber/report-input", h, ["normal", "h.png", "-o", "o.png", "--report", "h.png"],
             (2,), "h.png"),
        Case("clobber/report-output", h, ["normal", "h.png", "-o", "o.png", "--report", "o.png"],
             (2,), "o.png"),
        Case("clobber/unwrap", m, ["unwrap", "m.obj", "-o", "m.obj"], (2,), "m.obj"),
        Case("clobber/coverage", {**h, **m}, ["normal", "h.png", "--space", "object", "--mesh",
                                              "m.obj", "-o", "o.png", "--coverage", "o.png"],
             (2,), "o.png"),
        Case("clobber/coverage-input", {**h, **m},
             ["normal", "h.png", "--space", "object", "--mesh", "m.obj", "-o", "o.png",
              "--coverage", "m.obj"], (2, 6), "m.obj"),
        Case("clobber/mip", {"n_mip2.png": imgs["h8.png"]},
             ["normal", "n_mip2.png", "-o", "n.png", "--mips"], (2,), "n_mip2.png"),
        Case("cube-not-a-layout", {"e.exr": _exr(np.ones((8, 16, 3)))},
             ["preview", "e.exr", "-o", "p.png", "--size", "16"], (4,), "e.exr"),
        Case("clobber/cube-face", {"c_px.exr": imgs["h.exr"]},
             ["latlong", "c.exr", "-o", "c_px.exr"], (2,), "c_px.exr"),
        Case("output-is-folder", {**h, "o.png": None}, ["normal", "h.png", "-o", "o.png"], (6,),
             "o.png"),
        Case("output-under-file", {**h, "f": b"x"}, ["normal", "h.png", "-o", "f/o.png"], (6,),
             "f"),
        Case("name-250-bytes", h, ["normal", "h.png", "-o", "n" * 246 + ".png"], (0,)),
        Case("name-256-bytes", h, ["normal", "h.png", "-o", "n" * 252 + ".png"], (2,), "256"),
        Case("unwrap-degenerate", {"d.obj": b"v 0 0 0\nv 0 0 0\nv 0 0 0\nf 1 2 3\n"},
             ["unwrap", "d.obj", "-o", "u.obj"], (0, 4, 5), "d.obj"),
    ]


# ------------------------------------------------------------------ running a case

def _snapshot(folder: Path) -> dict:
    out = {}
    for p in folder.rglob("*"):
        if p.is_file() and not p.is_symlink():
            out[p.relative_to(folder).as_posix()] = p.read_bytes()
    return out


SEEDS: list[Case] = []


def _all_cases(tmp_path_factory) -> list[Case]:
    if not SEEDS:
        SEEDS.extend(_cases(tmp_path_factory.mktemp("seeds")))
    return SEEDS


def test_corpus(tmp_path_factory, run_cli_fd, monkeypatch):
    """Every case of the corpus (one test, so the seeds are made once; failures are listed)."""
    cases = _all_cases(tmp_path_factory)
    assert len(cases) >= 500
    problems, refused, completed = [], 0, 0
    for case in cases:
        work = tmp_path_factory.mktemp("case")
        for rel, data in case.files.items():
            path = work / rel
            if data is None:
                path.mkdir(parents=True, exist_ok=True)
            else:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_bytes(data)
        before = _snapshot(work)
        monkeypatch.chdir(work)
        monkeypatch.delenv("BAKERY_MAX_SAMPLES", raising=False)
        res = run_cli_fd(*case.argv)
        code, err = res.code, res.err
        what = f"{case.name}: exit {code}"
        if code not in case.codes:
            problems.append(f"{what}, expected {case.codes}: {err.strip()[:300]}")
        if "Traceback" in err or "internal error" in err:
            problems.append(f"{what}: {err.strip()[:300]}")
        if code and case.names and case.names not in err:
            problems.append(f"{what}: the message does not name {case.names}: {err.strip()[:200]}")
        left = [p.name for p in work.rglob("*") if is_temp_name(p.name)]
        if left:
            problems.append(f"{what}: temporary files left: {left}")
        after = _snapshot(work)
        for rel, data in before.items():
            if after.get(rel) != data and rel not in case.may_change:
                problems.append(f"{what}: {rel} changed")
        refused += code != 0
        completed += code == 0
        shutil.rmtree(work, ignore_errors=True)
    print(f"corpus: {len(cases)} cases, {refused} refused cleanly, {completed} completed")
    assert not problems, "\n".join(problems)


def test_historic_crashes_are_clean_refusals_in_a_fresh_process(tmp_path):
    """Inputs that once killed the process (garbled GLB, UV 1.9e34): a child process shows it."""
    save_mesh(tmp_path / "m.glb", uv_sphere(12, 6))
    data = bytearray((tmp_path / "m.glb").read_bytes())
    rng = random.Random(1)
    for _ in range(20):
        i = rng.randrange(len(data) // 2, len(data))
        data[i] = rng.randrange(256)
    (tmp_path / "g.glb").write_bytes(bytes(data))
    (tmp_path / "u.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1.9e34 0\nvt 0 1\n"
                                    "f 1/1 2/2 3/3\n")
    for mesh in ("g.glb", "u.obj"):
        res = subprocess.run([sys.executable, "-m", "bakery", "normal", "--space", "object",
                              "--mesh", mesh, "-o", "o.png", "--size", "32"], cwd=tmp_path,
                             capture_output=True, text=True, check=False)
        assert res.returncode in (0, 4), (mesh, res.returncode, res.stderr)
        assert "Traceback" not in res.stderr


# ------------------------------------------------------------------ a full disk

def _mount_tmpfs(path: Path, size: str) -> bool:
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    path.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                         capture_output=True, check=False)
    return res.returncode == 0


@pytest.fixture
def full_disk(tmp_path):
    disk = tmp_path / "disk"
    if not _mount_tmpfs(disk, "192k"):
        pytest.skip("needs root and a mountable tmpfs to fill a disk")
    yield disk
    subprocess.run(["umount", "-l", str(disk)], check=False)


@pytest.mark.parametrize("args", [
    ["normal", "{src}/h.png", "-o", "{disk}/out.png"],
    ["normal", "{src}/h.png", "-o", "{disk}/out.png", "--depth", "16", "--mips"],
    ["normal", "{src}/h.png", "-o", "{disk}/out.exr", "--depth", "float"],
    ["normal", "{src}/h.png", "-o", "{disk}/out.jpg", "--allow-lossy"],
    ["normal", "{src}/h.png", "-o", "{disk}/out.tif", "--depth", "16"],
    ["cubemap", "{src}/e.exr", "-o", "{disk}/out.hdr", "--size", "96", "--layout", "hcross"],
    ["cubemap", "{src}/e.exr", "-o", "{disk}/out.exr", "--size", "96", "--layout", "exr-parts"],
    ["cubemap", "{src}/e.exr", "-o", "{disk}/out.png", "--size", "96", "--layout", "faces"],
    ["normal", "{src}/h.png", "-o", "{src}/o.png", "--report", "{disk}/out.json"],
    ["unwrap", "{src}/m.obj", "-o", "{disk}/out.obj"],
])
def test_a_full_disk_never_destroys_the_older_file(tmp_path, full_disk, run_cli, args):
    src = tmp_path / "src"
    src.mkdir()
    rng = np.random.default_rng(3)
    images.write_image(src / "h.png", rng.random((384, 384, 1), dtype=np.float32), depth="uint16")
    images.write_image(src / "e.exr", rng.random((96, 192, 3), dtype=np.float32))
    save_mesh(src / "m.obj", uv_sphere(96, 48))
    argv = [a.format(src=src, disk=full_disk) for a in args]
    target = Path(next(a for a in argv if "{disk}" not in a and str(full_disk) in a))
    old = b"the older good file"
    older = [target] if "faces" not in args else [target.with_name(f"out_{f}.png")
                                                   for f in ("px", "nx")]
    for p in older:
        p.write_bytes(old)
    room = 0 if "--report" in args else 20 << 10   # some writes start, then fail
    with open(full_disk / "filler", "wb", buffering=0) as f:
        try:
            f.write(b"\0" * ((192 << 10) - room))
        except OSError:
            pass
    res = run_cli(*argv)
    assert res.code == 6, res.err
    assert "Traceback" not in res.err
    for p in older:
        assert p.read_bytes() == old, f"{p} was damaged"
    assert not [p for p in full_disk.iterdir() if is_temp_name(p.name)]
