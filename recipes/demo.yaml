# The demo bake: every capability once, from the small inputs in recipes/demo/.
#   bakery bake recipes/demo.yaml        (outputs in recipes/out/)
#   bakery test recipes/demo.yaml        (compare with recipes/goldens/demo/)
version: 1
vars:
  bump: 0.05
inputs:
  height: demo/height.png     # 256 x 256, 16-bit, tiling
  sky: demo/sky.exr           # 256 x 128 half-float lat-long, with a sun
  pebble: demo/pebble.obj     # a UV sphere squashed into a pebble (UV seam included)
products:
  tangent_normal:
    op: normal
    height: height
    scale: ${bump}
    border: wrap
    mips: true
    output: out/normal.png
    expect: {golden: goldens/demo/normal.png, max_deg: 0.5}
  pebble_uv:
    op: unwrap
    mesh: pebble
    resolution: 256
    preview: out/pebble_uv.png
    output: out/pebble_uv.obj
    expect: {golden: goldens/demo/pebble_uv.obj}
  object_normal:
    op: normal_object
    mesh: pebble_uv
    height: height
    scale: ${bump}
    border: wrap
    size: 128
    output: out/object_normal.png
    expect: {golden: goldens/demo/object_normal.png, max_deg: 1.0}
  displaced:
    op: displace
    mesh: pebble
    height: height
    scale: ${bump}
    subdivide: 0.2
    output: out/pebble_displaced.glb
    expect: {golden: goldens/demo/pebble_displaced.glb}
  sky_cube:
    op: cubemap
    latlong: sky
    size: 32
    layout: hcross
    mips: true
    output: out/sky.exr
    expect: {golden: goldens/demo/sky.exr, max_log: 1.0e-3}
  sky_latlong:
    op: latlong
    cube: sky_cube
    output: out/sky_latlong.exr
  preview:
    op: preview
    cube: sky_cube
    normal_map: tangent_normal
    size: 128
    exposure: -1
    output: out/preview.png
    expect: {golden: goldens/demo/preview.png, max_abs: 0.02, max_percent: 0.5}
