# Cube maps from a lat-long sky, back to lat-long, and a mirror-sphere preview; the same
# cube as an engine-ready BC6H KTX2 with its whole mip chain, read back by latlong.
version: 1
inputs:
  sky: ../demo/sky.exr
products:
  strip:
    op: cubemap
    latlong: sky
    size: 16
    layout: strip
    filter: area
    longitude: gltf
    output: out/sky_strip.exr
    expect: {golden: ../goldens/examples/sky_strip.exr, max_log: 1.0e-3}
  parts:
    op: cubemap
    latlong: sky
    size: 16
    layout: exr-parts
    output: out/sky_parts.exr
  back:
    op: latlong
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
  engine_cube:
    op: cubemap
    latlong: sky
    size: 16
    mips: true
    format: bc6h
    output: out/sky_engine.ktx2
    expect: {golden: ../goldens/examples/sky_engine.ktx2, max_log: 1.0e-3}
  engine_back:
    op: latlong
    cube: engine_cube
    width: 64
    output: out/sky_engine_back.exr
  specular:
    op: ibl
    source: sky
    size: 16
    samples: 256
    sh: out/sky_sh.json
    output: out/sky_specular.ktx2
    expect: {golden: ../goldens/examples/sky_specular.ktx2, max_log: 1.0e-3}
  brdf_table:
    op: brdf
    size: 32
    samples: 256
    output: out/brdf.exr
    expect: {golden: ../goldens/examples/brdf.exr, max_abs: 1.0e-3}
