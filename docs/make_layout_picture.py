"""Regenerate docs/cube_layouts.png, the README's picture of the cube layouts.

    pip install '.[bench]'   # matplotlib
    python docs/make_layout_picture.py

Each face shows a direction-coloured environment ((d + 1) / 2 as RGB, with
a 10-degree latitude/longitude grid) baked by bakery itself, labelled with
its face name, in bakery's hcross and vcross-fnz layouts.
"""

from pathlib import Path

import numpy as np

from bakery.ops import cube as cm

N = 64


def labelled_environment(w=512, h=256):
    d = cm.latlong_texel_directions(w, h).astype(np.float64)
    img = (d + 1) / 2
    lat = np.degrees(np.arccos(np.clip(d[..., 1], -1, 1)))
    lon = np.degrees(np.arctan2(d[..., 2], d[..., 0]))
    grid = (np.abs((lat + 5) % 10 - 5) < 0.4) | (np.abs((lon + 5) % 10 - 5) < 0.4)
    img[grid] *= 0.6
    return img.astype(np.float32)


def main():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    faces, _ = cm.latlong_to_cube(labelled_environment(), N)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6), gridspec_kw={"width_ratios": [4, 3]})
    for ax, layout in zip(axes, ("hcross", "vcross-fnz"), strict=True):
        img = cm.assemble(faces, layout)
        ax.imshow(np.clip(img, 0, 1), interpolation="nearest")
        _, cells = cm.LAYOUT_CELLS[layout]
        for f, (cx, cy, rot) in enumerate(cells):
            label = cm.FACES[f] + ("\n(turned 180)" if rot else "")
            ax.text((cx + 0.5) * N, (cy + 0.5) * N, label, ha="center", va="center",
                    color="black", fontsize=10, weight="bold")
        ax.set_title(f"--layout {layout}")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("bakery cube layouts: each face coloured by its directions, (d + 1) / 2 as RGB")
    fig.tight_layout()
    out = Path(__file__).with_name("cube_layouts.png")
    fig.savefig(out, dpi=90)
    print("wrote", out)


if __name__ == "__main__":
    main()
