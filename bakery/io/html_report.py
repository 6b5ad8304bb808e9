"""``--html DIR`` of ``bakery bake`` and ``bakery test``: a static page of pictures.

``DIR/index.html`` opens from disk (no server, no network, no external CSS or script) and
shows, per product, a PNG thumbnail (at most :data:`THUMB_SIDE` texels a side, written
into ``DIR``) of each output as read back from the file written, with the product's
figures and stage times from its report; for ``bakery test``, each failing golden's
expected, actual and difference images side by side, with the metric, its threshold and
the figures. Every ``<img>`` carries ``data-product`` (the product it shows) and
``data-file`` (the file drawn). How each kind of output is drawn (:func:`thumbnail`):

* normal maps (tangent and object space): the stored colours (float files: ``0.5 + 0.5 n``;
  an X/Y map, BC5, with its Z reconstructed);
* float radiance and colour: ``x 2^EXPOSURE_EV`` then Reinhard ``x / (1 + x)`` per channel,
  then the sRGB transfer function; integer files as stored;
* float data: clipped to 0..1; float signed data: ``0.5 + v / (2 m)``, ``m`` the largest
  ``|v|`` (stated per image); integer files as stored;
* cube maps (KTX2 / DDS cubes, EXR parts, ``_px`` ... face files, strips): level 0 as a
  horizontal cross; crosses as they are stored;
* KTX2 / DDS: level 0 decoded; meshes: their UV layout (as ``bakery unwrap --preview``
  draws it); JSON outputs are listed, not drawn.

Text from recipes (product names, paths, messages) is HTML-escaped. Thumbnails are named
``thumbNNNN-PRODUCT.png``; writing a page removes the files so named that it did not write
(an earlier page's) from ``DIR``.
"""

from __future__ import annotations

import html
import os
import re
from pathlib import Path

import numpy as np

import bakery
from bakery.errors import BakeryError, UsageError

#: Largest side of a thumbnail (texels).
THUMB_SIDE = 256
#: The names of the thumbnails a page writes (an earlier page's are removed as it is written).
THUMB_NAME = re.compile(r"thumb[0-9]{4,}-[A-Za-z0-9_.-]*\.png")
#: Exposure (EV: a factor of 2^EV) applied to float radiance before the Reinhard tone map.
EXPOSURE_EV = 0.0

_CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222;background:#fafafa}
h1{font-size:1.4em}h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:2em}
section.product{background:#fff;border:1px solid #ddd;border-radius:6px;padding:.6em 1em;
margin:1em 0}
section.product h3{margin:.2em 0;font-size:1.05em}
.status{font-weight:normal;color:#555}.failed,.fail{color:#b00020}.pass{color:#2e7d32}
.row{display:flex;flex-wrap:wrap;gap:1em;align-items:flex-start}
figure{margin:0;max-width:280px}figure img{image-rendering:pixelated;border:1px solid #ccc;
background:#888}
figcaption{font-size:.8em;color:#444;word-break:break-all}
table{border-collapse:collapse;font-size:.85em;margin:.4em 0}
td,th{border:1px solid #ddd;padding:.15em .5em;text-align:left}
.check{border-left:4px solid #ccc;padding-left:.8em;margin:.6em 0}
.check.fail{border-color:#b00020}.check.pass{border-color:#2e7d32}
.note{font-size:.85em;color:#555}
"""


def esc(value) -> str:
    return html.escape(str(value), quote=True)


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


# ------------------------------------------------------------------------------ thumbnails

def _shrink(img: np.ndarray, side: int = THUMB_SIDE) -> np.ndarray:
    """The box average of ``img`` ``(H, W, C)`` by the smallest integer factor that brings
    both sides to at most ``side`` (edges repeated to a whole block)."""
    h, w = img.shape[:2]
    f = max(1, -(-max(h, w) // side))
    if f == 1:
        return img
    ph, pw = -(-h // f) * f, -(-w // f) * f
    img = np.pad(img, ((0, ph - h), (0, pw - w), (0, 0)), mode="edge")
    return img.reshape(ph // f, f, pw // f, f, img.shape[2]).mean(axis=(1, 3))


def _rgb(img: np.ndarray) -> np.ndarray:
    """Three channels: grey for one, ``(r, g, 0)`` for two, the first three otherwise."""
    c = img.shape[2]
    if c == 1:
        return np.repeat(img, 3, axis=2)
    if c == 2:
        return np.concatenate([img, np.zeros_like(img[..., :1])], axis=2)
    return img[..., :3]


def _srgb(linear: np.ndarray) -> np.ndarray:
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _to_picture(img: np.ndarray, kind: str, integer: bool) -> tuple[np.ndarray, str]:
    """Display values 0..1 ``(h, w, 3)`` of a (shrunk) image of ``kind``, and how they were
    made (for the caption)."""
    img = np.nan_to_num(img.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    extra = " (alpha not shown)" if img.shape[2] == 4 else ""
    if kind in ("normal", "object-normal"):
        n = img if not integer else 2.0 * img - 1.0
        if n.shape[2] == 2:
            z = np.sqrt(np.clip(1.0 - (n ** 2).sum(axis=2, keepdims=True), 0.0, 1.0))
            n = np.concatenate([n, z], axis=2)
            how = "X/Y normals, Z reconstructed, as 0.5 + 0.5 n"
        else:
            how = "stored colours" if integer else "normals as 0.5 + 0.5 n"
        return np.clip(0.5 + 0.5 * _rgb(n), 0, 1), how + extra
    if integer:
        return np.clip(_rgb(img), 0, 1), "stored values" + extra
    if kind in ("radiance", "colour"):
        x = np.maximum(_rgb(img), 0.0) * np.float32(2.0 ** EXPOSURE_EV)
        return _srgb(x / (1.0 + x)), (f"exposure {EXPOSURE_EV:+g} EV, Reinhard x/(1+x), "
                                      "sRGB" + extra)
    if kind == "signed":
        m = float(np.abs(img).max()) or 1.0
        return np.clip(0.5 + _rgb(img) / (2 * m), 0, 1), f"0.5 + v / (2 x {m:.4g})" + extra
    return np.clip(_rgb(img), 0, 1), "clipped to 0..1" + extra


def _cube_cross(faces: np.ndarray) -> np.ndarray:
    from bakery.ops.cube.layouts import assemble

    return assemble(faces, "hcross")


def _image_of(path: Path, kind: str) -> tuple[np.ndarray, bool, str]:
    """Level 0 of an image file as float32 ``(H, W, C)`` (a cube map as a horizontal cross),
    whether the file stores integers, and what was drawn."""
    from bakery.io import images
    from bakery.io.cubes import read_cube
    from bakery.values import is_texture_container

    if not path.exists():                        # a cube in the faces layout
        faces, info, _ = read_cube(path, "faces")
        return _cube_cross(faces), info.is_integer, "cube faces, level 0, as a cross"
    if is_texture_container(path):
        from bakery.io.textures import Texture, decode_texture

        tex = images.read_texture(path)
        info = images.read_info(path)
        level0 = decode_texture(Texture(tex.format, tex.width, tex.height, tex.faces,
                                        tex.levels[:1]))[0]
        if tex.faces == 6:
            return (_cube_cross(np.stack(level0)), info.is_integer,
                    f"{tex.format} cube, level 0 decoded, as a cross")
        return level0[0], info.is_integer, f"{tex.format}, level 0 decoded"
    info = images.read_info(path)
    if info.subimages >= 6 and kind == "radiance":
        faces, _, _ = read_cube(path, "exr-parts")
        return _cube_cross(faces), info.is_integer, "cube parts, level 0, as a cross"
    px, info = images.read_image(path)
    h, w = px.shape[:2]
    if kind == "radiance" and (w == 6 * h or h == 6 * w):
        from bakery.ops.cube.layouts import split

        faces = split(px, "strip" if w == 6 * h else "vstrip")
        return _cube_cross(faces), info.is_integer, "cube strip as a cross"
    return px, info.is_integer, f"part 1 of {info.subimages}" if info.subimages > 1 else ""


def thumbnail(path: str | os.PathLike, kind: str) -> tuple[np.ndarray, str]:
    """A uint8 RGB ``(h, w, 3)`` picture (at most :data:`THUMB_SIDE` a side) of the output
    file ``path`` holding ``kind`` (a key of :data:`bakery.registry.spec.KINDS`), and a
    caption saying how it was drawn. Raises :class:`~bakery.errors.BakeryError` (or
    ``OSError``) for a file it cannot read."""
    path = Path(path)
    if kind == "mesh":
        from bakery.io.meshes import load_mesh
        from bakery.ops.uvlayout import uv_layout_picture

        mesh = load_mesh(path)
        if mesh.uvs is None:
            raise UsageError(f"{path} has no UVs to draw")
        pic = uv_layout_picture(mesh.positions, mesh.faces, mesh.uvs, mesh.normals,
                                THUMB_SIDE)
        how = f"UV layout ({mesh.n_vertices} vertices, {mesh.n_faces} triangles)"
    else:
        img, integer, what = _image_of(path, kind)
        pic, how = _to_picture(_shrink(img), kind, integer)
        how = ", ".join(t for t in (what, how) if t)
    return (np.clip(pic, 0, 1) * 255 + 0.5).astype(np.uint8), how


# ------------------------------------------------------------------------------ the folder

def _files_of(recipe, with_outputs: bool):
    """(what, path) of the files a page folder must not hold: the recipe, its inputs, its
    goldens and (``with_outputs``) its products' outputs."""
    from bakery.registry import MipFamily

    yield "the recipe", recipe.path
    for name, (path, _) in recipe.inputs.items():
        yield f"input '{name}'", path
    for name, product in recipe.products.items():
        for ref in product.inputs.values():
            if ref.kind == "path":
                yield f"an input of product '{name}'", ref.name
        for entry in product.expect:
            yield f"a golden of product '{name}'", entry["golden"]
        if with_outputs:
            for out in product.all_outputs:
                yield (f"an output of product '{name}'",
                       out.base if isinstance(out, MipFamily) else out)


def check_page_folder(folder, recipes, *, with_outputs: bool = True,
                      flag: str = "--html") -> None:
    """Refuse (:class:`UsageError`, exit 2, before anything is baked) a page folder that is
    a file or cannot be made (under a file, or an unwritable folder), or that is or holds
    the recipe, one of its inputs or goldens or (``with_outputs``)
    an output of one of ``recipes``: the page never writes among a recipe's files."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise UsageError(f"{flag} {folder} is a file, not a folder",
                         hint="give a folder for the page (for example out/report)")
    above = folder.absolute()
    while not above.exists() and above != above.parent:
        above = above.parent
    if not above.is_dir() or not os.access(above, os.W_OK | os.X_OK):
        raise UsageError(f"{flag} {folder}: the page folder cannot be made under {above} "
                         f"({'not a folder' if not above.is_dir() else 'not writable'})",
                         hint="give a folder you can write (for example out/report)")
    real = os.path.realpath(folder)
    for recipe in recipes:
        for what, path in _files_of(recipe, with_outputs):
            p = os.path.realpath(path)
            if p == real or p.startswith(real.rstrip(os.sep) + os.sep):
                raise UsageError(f"{flag} {folder} holds {what} ({path}): the page would be "
                                 "written among the recipe's files",
                                 hint="give the page a folder of its own (for example "
                                      "out/report)")


# ------------------------------------------------------------------------------ the page

class Page:
    """The page of one command (``title``), written to ``folder`` by :meth:`write`; its
    sections are added per recipe by :meth:`add_run` (a bake) or :meth:`add_test`."""

    def __init__(self, folder, title: str):
        self.folder = Path(folder)
        self.title = title
        self.parts: list[str] = []
        self.images = 0
        self.written: set[str] = set()

    def _mkdir(self) -> None:
        from bakery.errors import OutputError

        try:
            self.folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise OutputError(f"cannot make the page folder {self.folder}: "
                              f"{exc.strerror or exc}",
                              hint="give --html a folder you can write") from None

    # -- pictures
    def _figure(self, product: str, path, kind: str, label: str) -> str:
        """A ``<figure>`` with the thumbnail of ``path`` (written into the folder now), or a
        note saying why there is none."""
        from bakery.io import images

        if kind == "json":
            return (f'<figure data-product="{esc(product)}" data-file="{esc(path)}">'
                    f'<figcaption><b>{esc(label)}</b>: {esc(path)} (JSON, listed)'
                    "</figcaption></figure>")
        try:
            pic, how = thumbnail(path, kind)
        except (BakeryError, OSError, ValueError) as exc:
            return (f'<figure data-product="{esc(product)}" data-file="{esc(path)}">'
                    f'<figcaption><b>{esc(label)}</b>: {esc(path)}<br>no picture: '
                    f"{esc(exc)}</figcaption></figure>")
        self.images += 1
        safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", product)[:60]
        name = f"thumb{self.images:04d}-{safe}.png"
        self._mkdir()
        images.write_image(self.folder / name, pic, depth="uint8", colorspace="srgb")
        self.written.add(name)
        h, w = pic.shape[:2]
        return (f'<figure><img src="{esc(name)}" width="{w}" height="{h}" '
                f'alt="{esc(label)} of {esc(product)}" data-product="{esc(product)}" '
                f'data-file="{esc(path)}" data-role="{esc(label)}">'
                f"<figcaption><b>{esc(label)}</b>: {esc(path)}<br>{esc(kind)}; {esc(how)}"
                "</figcaption></figure>")

    def _outputs(self, product) -> str:
        kinds = {p.name: p.kind for p in product.op.params}
        items = [("output", product.output, product.op.output_kind(product.resolved_params))]
        items += [(name, path, kinds.get(name) or "data")
                  for name, path in product.extra_outputs.items() if path is not None]
        return '<div class="row">' + "".join(
            self._figure(product.name, path, kind, label) for label, path, kind in items) + \
            "</div>"

    # -- text
    @staticmethod
    def _table(title: str, values: dict) -> str:
        if not values:
            return ""
        return (f"<table><tr><th colspan=2>{esc(title)}</th></tr>" + "".join(
            f"<tr><td>{esc(k)}</td><td>{esc(_fmt(v))}</td></tr>" for k, v in values.items())
            + "</table>")

    def _report(self, report) -> str:
        if report is None:
            return '<p class="note">no report (nothing ran)</p>'
        total = report.finish()
        times = {k: f"{v:.3f} s" for k, v in report.timings.items()}
        times["total"] = f"{total:.3f} s"
        return '<div class="row">' + self._table("figures", report.figures) + \
            self._table("counts", report.counts) + self._table("stage times", times) + \
            "</div>" + "".join(f'<p class="note">warning: {esc(w)}</p>'
                               for w in report.warnings)

    def _product(self, recipe, outcome, checks=()) -> str:
        from bakery.recipe.run import Status

        product = recipe.products[outcome.name]
        on_disk = outcome.status in (Status.RAN, Status.CACHED, Status.UP_TO_DATE)
        body = [f'<section class="product" data-product="{esc(outcome.name)}">',
                (f'<h3>{esc(outcome.name)} <span class="status '
                f'{"failed" if outcome.status is Status.FAILED else ""}">'
                f"{esc(product.op.name)}: {esc(outcome.status)}"
                f"{f' in {outcome.seconds:.2f} s' if outcome.seconds else ''}"
                f" ({esc(outcome.reason)})</span></h3>")]
        if outcome.error:
            body.append(f'<pre class="failed">{esc(outcome.error)}</pre>')
        if on_disk:
            body.append(self._outputs(product))
        body.append(self._report(outcome.report))
        body += [self._check(product, c) for c in checks]
        body.append("</section>")
        return "\n".join(body)

    def _check(self, product, check) -> str:
        state = "UPDATED" if check.updated else "PASS" if check.ok else "FAIL"
        cls = "pass" if check.ok else "fail"
        figs = ", ".join(f"{k} = {_fmt(v)}" for k, v in check.figures.items())
        limits = ", ".join(f"{k} = {_fmt(v)}" for k, v in check.tolerances.items())
        out = [f'<div class="check {cls}" data-product="{esc(check.product)}">',
               (f'<p><b class="{cls}">{state}</b> golden {esc(check.golden)}; metric '
               f"<b>{esc(check.metric or '?')}</b>"
               f"{f'; threshold {esc(limits)}' if limits else ''}"
               f"{f'; figures {esc(figs)}' if figs else ''}</p>")]
        if check.message and not check.ok:
            out.append(f"<p>{esc(check.message)}</p>")
        if not check.ok and check.files:
            kind = product.op.output_kind(product.resolved_params)
            output, golden = check.files
            pics = [self._figure(check.product, golden, kind, "expected"),
                    self._figure(check.product, output, kind, "actual")]
            if check.diff_image:
                pics.append(self._figure(check.product, check.diff_image, "data",
                                         "difference"))
            else:
                pics.append('<p class="note">no difference image for this metric</p>')
            out.append('<div class="row">' + "".join(pics) + "</div>")
        out.append("</div>")
        return "\n".join(out)

    # -- sections
    def add_run(self, recipe, result) -> None:
        """A bake of ``recipe``: every product of ``result`` (a
        :class:`~bakery.recipe.run.RunResult`), its outputs drawn from the files on disk."""
        self.parts.append(f"<h2>{esc(recipe.path)}</h2>")
        self.parts += [self._product(recipe, o) for o in result.outcomes]

    def add_test(self, checks, result, recipe) -> None:
        """A ``bakery test`` of ``recipe`` (retargeted into its scratch folder, the outputs
        still there): every product of ``result`` with its checks."""
        self.parts.append(f"<h2>{esc(checks[0].recipe if checks else recipe.path)}</h2>"
                          '<p class="note">bakery test bakes in a scratch folder, removed when '
                          "the test ends: the paths shown there are gone, their thumbnails "
                          "stay.</p>")
        by_product: dict = {}
        for c in checks:
            by_product.setdefault(c.product, []).append(c)
        if result is None:
            return
        self.parts += [self._product(recipe, o, by_product.get(o.name, ()))
                       for o in result.outcomes]

    def write(self) -> str:
        """Write ``folder/index.html`` (atomically); returns its path."""
        from bakery.io.files import write_text

        exposure = (f"Float radiance is drawn at exposure {EXPOSURE_EV:+g} EV with the "
                    "Reinhard tone map x/(1+x) and the sRGB transfer function; thumbnails are "
                    f"at most {THUMB_SIDE} texels a side, box-averaged from the files as "
                    "written.")
        text = ("<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8>"
                f"<title>{esc(self.title)}</title><style>{_CSS}</style></head><body>\n"
                f"<h1>{esc(self.title)}</h1><p class=note>bakery {esc(bakery.__version__)}. "
                f"{esc(exposure)}</p>\n" + "\n".join(self.parts) + "\n</body></html>\n")
        self._mkdir()
        path = self.folder / "index.html"
        write_text(path, text)
        for old in os.listdir(self.folder):   # an earlier page's thumbnails
            if THUMB_NAME.fullmatch(old) and old not in self.written:
                from bakery.io.files import remove_quietly

                remove_quietly(self.folder / old)
        return str(path)
