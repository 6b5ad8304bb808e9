"""Every golden check of the shipped recipes can fail: each golden, corrupted the way its
kind of data goes wrong (negative components zeroed, green flipped, one face rotated, a mip
level dropped, a region changed, a mesh vertex moved), is refused by the metric its output's
kind calls for; the golden itself, rewritten unchanged, passes."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from bakery.io import images
from bakery.io.meshes import load_mesh, save_mesh
from bakery.recipe import load_recipe
from bakery.recipe.check import compared_files
from bakery.regress import compare

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
RECIPE_FILES = [RECIPES / "demo.yaml", *sorted((RECIPES / "examples").glob("*.yaml"))]


def _entries():
    for path in RECIPE_FILES:
        recipe = load_recipe(path)
        for name, product in recipe.products.items():
            for expect in product.expect:
                yield pytest.param(product, expect, id=f"{path.stem}-{name}")


ENTRIES = list(_entries())


def _is_cube(product) -> bool:
    return product.op.name in ("cubemap", "ibl")


# ----------------------------------------------------------------------------- corruptions
# Each takes the golden and writes the corrupted copy to ``out`` (level files beside it
# when the golden has them); None when it does not apply to this golden.

def _rewrite_image(golden: Path, out: Path, change) -> bool:
    """Read every image of ``golden`` (a texture's levels and faces), let ``change`` alter
    the list ``levels[l][f]`` in place, write it back as the golden's own format."""
    if images.is_texture_container(golden):
        from bakery.io.textures import dds_bytes, decode_texture, encode_texture, ktx2_bytes

        tex = images.read_texture(golden)
        levels = decode_texture(tex)
        before = [[f.copy() for f in level] for level in levels]
        if change(levels, tex.format not in ("rgba16f", "rgba32f", "bc6h")) is False:
            return False
        for li, level in enumerate(levels):      # only what changed is encoded again
            for fi, face in enumerate(level):
                if not np.array_equal(face, before[li][fi]):
                    tex.levels[li][fi] = encode_texture(tex.format, [[face]]).levels[0][0]
        tex.levels = tex.levels[:len(levels)]
        out.write_bytes(ktx2_bytes(tex) if golden.suffix == ".ktx2" else dds_bytes(tex))
        return True
    px, info = images.read_image(golden)
    levels = [[px]]
    if change(levels, info.is_integer) is False:
        return False
    images.write_image(out, levels[0][0], depth=info.depth, alpha=info.channels in (2, 4))
    return True


def rewritten(golden, out, product):
    return _rewrite_image(golden, out, lambda levels, integer: None)


def zero_negatives(golden, out, product):
    def change(levels, integer):
        for level in levels:
            for f, face in enumerate(level):        # integer files store (n + 1) / 2
                level[f] = np.maximum(face, np.float32(0.5 if integer else 0.0))
    return _rewrite_image(golden, out, change)


def flip_green(golden, out, product):
    def change(levels, integer):
        for level in levels:
            for face in level:
                face[..., 1] = (1.0 - face[..., 1]) if integer else -face[..., 1]
    return _rewrite_image(golden, out, change)


def rotate_a_face(golden, out, product):
    if not _is_cube(product):
        return None
    layout = product.resolved_params.get("layout", "faces")

    def change(levels, integer):
        face = levels[0][1 if len(levels[0]) > 1 else 0]
        if len(levels[0]) > 1:                 # a texture's own faces
            face[...] = np.rot90(face).copy()
            return
        from bakery.ops.cube.layouts import assemble, split

        faces = split(face, layout)
        faces[1] = np.rot90(faces[1]).copy()
        face[...] = assemble(faces, layout)
        return
    return _rewrite_image(golden, out, change)


def drop_a_level(golden, out, product):
    if images.is_texture_container(golden):
        tex = images.read_texture(golden)
        if len(tex.levels) < 2:
            return None
        return _rewrite_image(golden, out, lambda levels, integer: levels.pop())
    levels = sorted(golden.parent.glob(f"{golden.stem}_mip*{golden.suffix}"))
    if not levels:
        return None
    shutil.copyfile(golden, out)
    for level in levels[:-1]:                   # the last level is not there
        shutil.copyfile(level, out.with_name(out.stem + level.stem[len(golden.stem):] +
                                             golden.suffix))
    return True


def change_a_region(golden, out, product):
    def change(levels, integer):
        face = levels[0][0]
        h, w = face.shape[:2]
        region = face[: max(1, h // 2), : max(1, w // 2)]
        region[...] = np.where(region > 0.5, region * 0.25, region + 0.5)
    return _rewrite_image(golden, out, change)


def move_a_vertex(golden, out, product):
    mesh = load_mesh(golden)
    span = float(np.linalg.norm(mesh.positions.max(0) - mesh.positions.min(0)))
    mesh.positions[0] += np.float32(0.01 * span)
    save_mesh(out, mesh)
    return True


CORRUPTIONS = {
    "normal": (zero_negatives, flip_green, drop_a_level),
    "object-normal": (zero_negatives, flip_green, drop_a_level),
    "radiance": (rotate_a_face, drop_a_level, change_a_region),
    "colour": (change_a_region,),
    "data": (change_a_region, drop_a_level),
    "signed": (change_a_region,),
    "mesh": (move_a_vertex,),
}


def _check(product, expect, golden: Path, out: Path):
    """The verdict of the entry on ``out`` (every level file beside it) against ``golden``."""
    kind = product.op.output_kind(product.resolved_params)
    family = [out] + sorted(out.parent.glob(f"{out.stem}_mip*{out.suffix}"))
    verdicts = [compare(o, {**expect, "golden": str(g)}, kind)
                for o, g in compared_files(out, golden, family)]
    return all(v.ok for v in verdicts), "; ".join(v.message for v in verdicts if v.message)


@pytest.mark.parametrize("product,expect", ENTRIES)
def test_a_corrupted_golden_fails_its_check(tmp_path, product, expect):
    golden = Path(expect["golden"])
    kind = product.op.output_kind(product.resolved_params)
    if kind != "mesh":
        out = tmp_path / ("same" + golden.suffix)
        rewritten(golden, out, product)
        for level in sorted(golden.parent.glob(f"{golden.stem}_mip*{golden.suffix}")):
            shutil.copyfile(level, out.with_name("same" + level.stem[len(golden.stem):] +
                                                 golden.suffix))
        ok, message = _check(product, expect, golden, out)
        assert ok, f"the golden rewritten unchanged fails: {message}"
    tried = 0
    for corrupt in CORRUPTIONS[kind]:
        folder = tmp_path / corrupt.__name__
        folder.mkdir()
        out = folder / ("bad" + golden.suffix)
        if not corrupt(golden, out, product):
            continue
        if corrupt is not drop_a_level:        # the other levels stay as they are
            for level in sorted(golden.parent.glob(f"{golden.stem}_mip*{golden.suffix}")):
                shutil.copyfile(level, out.with_name("bad" + level.stem[len(golden.stem):] +
                                                     golden.suffix))
        ok, message = _check(product, expect, golden, out)
        assert not ok, f"{corrupt.__name__}: the check passes a corrupted golden"
        if corrupt is move_a_vertex:
            assert "vertices move" in message
        tried += 1
    assert tried, "no corruption applies to this golden"
