"""Regenerate the small demo inputs under recipes/demo/ (committed; run only to change them).

    python recipes/make_demo_inputs.py

height.png: 256 x 256 16-bit tiling height (rounded tiles, a dome, fine ripples).
sky.exr:    256 x 128 half-float lat-long sky (gradient, a sun of radiance 2000, ground).
pebble.obj: a squashed UV sphere (32 x 16 quads, lat-long UVs with a seam) for mesh bakes.
pebble_high.ply: the pebble's shape as a fine mesh (a 5-times subdivided icosahedron, 20,480
    triangles) with bumps and a groove displaced into it: the high mesh of bakery transfer.
pebbles_low.obj, pebbles_high.obj: two pebbles touching, a big one and a small one, as
    named parts (big_low / small_low, each on half of the atlas; big_high / small_high, a
    4-times subdivided icosahedron each): a multi-part scene for bake groups.
"""

from pathlib import Path

import numpy as np

from bakery.io import images

HERE = Path(__file__).resolve().parent / "demo"


def height(size=256) -> np.ndarray:
    t = (np.arange(size) + 0.5) / size
    u, v = np.meshgrid(t, 1 - t)
    tiles = 4
    fu, fv = (u * tiles) % 1.0, (v * tiles) % 1.0
    edge = np.minimum(np.minimum(fu, 1 - fu), np.minimum(fv, 1 - fv))
    tile = np.clip(edge / 0.08, 0, 1) ** 0.5 * 0.6
    dome = 0.3 * np.exp(-((u - 0.5) ** 2 + (v - 0.5) ** 2) / 0.02)
    ripple = 0.03 * np.sin(2 * np.pi * 16 * u) * np.sin(2 * np.pi * 12 * v)
    h = tile + dome + ripple
    return ((h - h.min()) / (h.max() - h.min())).astype(np.float32)


def sky(w=256, h=128) -> np.ndarray:
    x = (np.arange(w) + 0.5) / w
    y = (np.arange(h) + 0.5) / h
    theta = np.pi * y[:, None]             # 0 at the top (+Y)
    phi = 2 * np.pi * (0.5 - x[None, :])   # unity convention: u = 0.5 - atan2(z, x) / 2pi
    d = np.stack(np.broadcast_arrays(np.sin(theta) * np.cos(phi), np.cos(theta),
                                     np.sin(theta) * np.sin(phi)), -1)
    up = d[..., 1:2]
    sky_col = np.where(up > 0, np.array([0.3, 0.5, 1.0]) * (0.4 + 0.6 * up),
                       np.array([0.25, 0.2, 0.15]))
    sun_dir = np.array([0.5, 0.6, 0.62])
    sun_dir /= np.linalg.norm(sun_dir)
    sun = (d @ sun_dir > np.cos(np.radians(3.0)))[..., None] * 2000.0
    return (sky_col + sun).astype(np.float32)


def pebble(n_lon=32, n_lat=16):
    from bakery.io.meshes import Mesh

    u = np.linspace(0.0, 1.0, n_lon + 1)
    v = np.linspace(0.0, 1.0, n_lat + 1)
    uu, vv = np.meshgrid(u, v)
    theta, phi = np.pi * (1.0 - vv), 2 * np.pi * uu
    p = np.stack([np.sin(theta) * np.sin(phi), 0.6 * np.cos(theta),
                  0.8 * np.sin(theta) * np.cos(phi)], -1).reshape(-1, 3)
    faces = []
    for j in range(n_lat):
        for i in range(n_lon):
            a = j * (n_lon + 1) + i
            if j:
                faces.append((a, a + 1, a + n_lon + 2))
            if j != n_lat - 1:
                faces.append((a, a + n_lon + 2, a + n_lon + 1))
    return Mesh(np.round(p, 6), np.array(faces), np.stack([uu, vv], -1).reshape(-1, 2))


def pebble_high(level=5) -> bytes:
    """Binary PLY of the high pebble (no UVs, no normals: bakery computes them)."""
    import trimesh

    ico = trimesh.creation.icosphere(subdivisions=level)
    d = np.asarray(ico.vertices, np.float64)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    bumps = 0.025 * np.sin(11 * d[:, 0]) * np.sin(9 * d[:, 1] + 1.0) * np.cos(7 * d[:, 2])
    groove = -0.04 * np.exp(-(d[:, 1] / 0.08) ** 2)
    r = 1.0 + bumps + groove
    p = d * r[:, None] * np.array([1.0, 0.6, 0.8])
    mesh = trimesh.Trimesh(np.round(p, 6), ico.faces, process=False)
    return mesh.export(file_type="ply")


def _obj_part(name: str, positions, faces, uvs=None, base: int = 0) -> list[str]:
    """OBJ lines of one named part (``o name``), its face indices counted from ``base``."""
    lines = [f"o {name}"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in positions]
    if uvs is not None:
        lines += [f"vt {u:.6f} {v:.6f}" for u, v in uvs]
    k = "{0}/{0}" if uvs is not None else "{0}"
    lines += ["f " + " ".join(k.format(base + int(i) + 1) for i in f) for f in faces]
    return lines


#: The two pebbles of the multi-part scene: name, scale, centre (they touch near x = -0.05).
PEBBLES = (("big", 1.0, (-1.05, 0.0, 0.0)), ("small", 0.6, (0.55, 0.0, 0.0)))


def pebbles() -> tuple[str, str]:
    """OBJ texts of the multi-part scene: the low parts (16 x 8 pebbles, UVs squeezed into
    the left and right halves of the atlas) and the high parts."""
    import trimesh

    low, high = [], []
    base_low = base_high = 0
    for k, (name, scale, centre) in enumerate(PEBBLES):
        m = pebble(16, 8)
        uvs = m.uvs * np.array([0.48, 0.96]) + np.array([0.01 + 0.5 * k, 0.02])
        low += _obj_part(f"{name}_low", m.positions * scale + centre, m.faces, uvs, base_low)
        base_low += len(m.positions)
        h = trimesh.load(trimesh.util.wrap_as_stream(pebble_high(4)), file_type="ply",
                         process=False)
        high += _obj_part(f"{name}_high", np.asarray(h.vertices) * scale + centre, h.faces,
                          base=base_high)
        base_high += len(h.vertices)
    return "\n".join(low) + "\n", "\n".join(high) + "\n"


if __name__ == "__main__":
    HERE.mkdir(exist_ok=True)
    images.write_image(HERE / "height.png", height(), depth="uint16")
    images.write_image(HERE / "sky.exr", sky(), depth="half", colorspace="linear")
    from bakery.io.meshes import save_mesh

    save_mesh(HERE / "pebble.obj", pebble())
    (HERE / "pebble_high.ply").write_bytes(pebble_high())
    low, high = pebbles()
    (HERE / "pebbles_low.obj").write_text(low)
    (HERE / "pebbles_high.obj").write_text(high)
    print("wrote", *sorted(p.name for p in HERE.iterdir()))
