"""Lat-long (equirectangular) images to cube maps and back.

Conventions (docs/conventions.md sections 6 and 7):

* Faces in the order +X, -X, +Y, -Y, +Z, -Z (index 0 to 5). Face texel
  ``(x, y)`` of an ``N x N`` face has ``sc = 2 (x + 0.5) / N - 1`` and
  ``tc = 2 (y + 0.5) / N - 1`` (row 0 at tc near -1) and looks along

  ====  ==================
  +X    ( 1, -tc, -sc)
  -X    (-1, -tc,  sc)
  +Y    ( sc,  1,  tc)
  -Y    ( sc, -1, -tc)
  +Z    ( sc, -tc,  1)
  -Z    (-sc, -tc, -1)
  ====  ==================

* A lat-long image of ``W x H``: ``u = (x + 0.5) / W``, ``v_img = (y + 0.5) / H``
  from the top; the top row looks to +Y: ``v_img = acos(d.y) / pi``. Longitude
  by ``longitude`` (:data:`LONGITUDES`): ``unity`` ``u = 0.5 - atan2(d.z, d.x) / 2pi``
  (the default), ``gltf`` ``0.5 + atan2(d.z, d.x) / 2pi``, ``openexr``
  ``0.5 - atan2(d.x, d.z) / 2pi``, ``cmft`` ``0.5 + atan2(d.x, d.z) / 2pi``; u modulo 1.
* ``rotate`` (degrees) turns the environment about +Y, counter-clockwise seen
  from above (+X towards -Z): the value seen along ``d`` is the source's value
  along ``d`` turned by ``-rotate``.
* Sampling the source is bilinear between texel centres; longitude wraps; above
  the first row centre (and below the last) the sample blends towards the mean
  of that row, the value at the pole, so the poles have neither NaN nor a pinch.
* The taps are compiled numba kernels (``_latlong_kernels``, ``_lookup_kernels``,
  loaded only by the functions that bake) run a block of rows per call on the
  cores. Lat-long taps compute in float64 with lerps of the form
  ``a + t (b - a)``, so a constant environment gives exactly constant faces;
  cube lookups are float32; results are stored as float32 and do not depend
  on the thread count.

Modules, one subject each: ``faces`` (the face table), ``latlong`` (lat-long
geometry and sampler), ``from_latlong`` (lat-long to cube, filters),
``sampler`` (seamless cube lookups, cube to lat-long), ``energy`` (means,
energy error, mips), ``layouts`` (crosses and strips), ``preview`` (the
mirror sphere). Their public names are gathered here.
"""

from bakery.ops.cube.energy import cube_mean, cube_mips, energy_error, face_sum, latlong_mean
from bakery.ops.cube.faces import (
                                   FACES,
                                   MAX_FACE_SIZE,
                                   direction_to_face,
                                   face_directions,
                                   texel_solid_angles,
)
from bakery.ops.cube.from_latlong import (
    area_plan,
    auto_filter,
    latlong_to_cube,
    latlong_to_cube_faces,
)
from bakery.ops.cube.latlong import (
                                   ASPECT_TOLERANCE,
                                   DEFAULT_LONGITUDE,
                                   LatLongSampler,
                                   check_latlong_shape,
                                   direction_to_latlong,
                                   latlong_texel_directions,
                                   latlong_to_direction,
)
from bakery.ops.cube.layouts import LAYOUT_CELLS, assemble, detect_layout, split
from bakery.ops.cube.preview import reflect, render_preview
from bakery.ops.cube.sampler import CubeSampler, cube_to_latlong, sample_cube
from bakery.values import FACE_SUFFIXES, FILTERS, LAYOUTS, LONGITUDES, Filter, Layout, Longitude

__all__ = [
                                   "ASPECT_TOLERANCE",
                                   "DEFAULT_LONGITUDE",
                                   "FACES",
                                   "FACE_SUFFIXES",
                                   "FILTERS",
                                   "LAYOUTS",
                                   "LAYOUT_CELLS",
                                   "LONGITUDES",
                                   "MAX_FACE_SIZE",
                                   "CubeSampler",
                                   "Filter",
                                   "LatLongSampler",
                                   "Layout",
                                   "Longitude",
                                   "area_plan",
                                   "assemble",
                                   "auto_filter",
                                   "check_latlong_shape",
                                   "cube_mean",
                                   "cube_mips",
                                   "cube_to_latlong",
                                   "detect_layout",
                                   "direction_to_face",
                                   "direction_to_latlong",
                                   "energy_error",
                                   "face_directions",
                                   "face_sum",
                                   "latlong_mean",
                                   "latlong_texel_directions",
                                   "latlong_to_cube",
                                   "latlong_to_cube_faces",
                                   "latlong_to_direction",
                                   "reflect",
                                   "render_preview",
                                   "sample_cube",
                                   "split",
                                   "texel_solid_angles",
]
