# Cube maps from a lat-long sky, back to lat-long, and a mirror-sphere preview.
version: 1
inputs:
  sky: ../demo/sky.exr
products:
  strip:
    op: cubemap
    equirect: sky
    size: 16
    layout: strip
    filter: area
    convention: gltf
    output: out/sky_strip.exr
    expect: {golden: ../goldens/examples/sky_strip.exr, max_log: 1.0e-3}
  parts:
    op: cubemap
    equirect: sky
    size: 16
    layout: exr-parts
    output: out/sky_parts.exr
  back:
    op: equirect
    cube: parts
    width: 64
    output: out/sky_back.exr
    expect: {golden: ../goldens/examples/sky_back.exr, max_log: 1.0e-3}
  sphere:
    op: preview
    cube: strip
    size: 64
    output: out/sphere.png
    expect: {golden: ../goldens/examples/sphere.png, max_abs: 0.02, max_percent: 0.5}
