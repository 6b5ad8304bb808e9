# Meshes: unwrap, object-space normals of the mesh itself, displacement, MikkTSpace
# tangents written into a GLB, an object-space map brought back to tangent space, and
# maps baked from a high mesh (the pebble subdivided, with bumps and a groove) onto the
# pebble's UVs by ray casting; and a scene of two touching pebbles baked part by part
# (bake groups matched by name, 4 sub-samples a texel, margins across the UV seams).
version: 1
inputs:
  pebble: ../demo/pebble.obj
  pebble_high: ../demo/pebble_high.ply
  pebbles_low: ../demo/pebbles_low.obj      # parts big_low, small_low
  pebbles_high: ../demo/pebbles_high.obj    # parts big_high, small_high
  height: ../demo/height.png
products:
  uv:
    op: unwrap
    mesh: pebble
    resolution: 128
    output: out/pebble_uv.ply
  mesh_normals:
    op: normal_object
    mesh: uv
    size: 64
    axes: x,z,-y
    padding: -1
    depth: half
    output: out/pebble_object_normals.exr
    expect: {golden: ../goldens/examples/pebble_object_normals.exr, max_deg: 0.5}
  displaced:
    op: displace
    mesh: pebble
    height: height
    scale: 0.1
    midlevel: 0.5
    output: out/pebble_displaced.glb
    expect: {golden: ../goldens/examples/pebble_displaced.glb}
  tangent_mesh:
    op: tangents
    mesh: uv
    output: out/pebble_tangents.glb
    expect: {golden: ../goldens/examples/pebble_tangents.glb}
  bumped_object:
    op: normal_object
    mesh: uv
    height: height
    scale: 2.0
    border: wrap
    size: 64
    depth: float
    output: out/pebble_bumped_object.exr
  back_to_tangent:
    op: object_to_tangent
    object_map: bumped_object
    mesh: uv
    depth: half
    output: out/pebble_back_to_tangent.exr
    expect: {golden: ../goldens/examples/pebble_back_to_tangent.exr, max_deg: 0.1}
  from_high:
    op: transfer
    low: pebble
    high: pebble_high
    size: 128
    ao_rays: 32
    output: out/pebble_from_high_normal.png
    ao_output: out/pebble_from_high_ao.png
    curvature_output: out/pebble_from_high_curvature.png
    expect: {golden: ../goldens/examples/pebble_from_high_normal.png, metric: angle,
             max_deg: 1.0}
  from_high_ao:
    op: transfer
    map: ao
    low: pebble
    high: pebble_high
    size: 128
    ao_rays: 32
    output: out/pebble_ao.png
    expect: {golden: ../goldens/examples/pebble_ao.png, metric: ldr, max_abs: 0.02,
             max_percent: 0.5}
  pebbles:
    op: transfer
    low: pebbles_low
    high: pebbles_high
    match: suffix              # big_low <- big_high, small_low <- small_high
    size: 128
    samples: 4
    margin_mode: adjacent
    output: out/pebbles_normal.png
    ray_fail_output: out/pebbles_ray_fail.png
    id_output: out/pebbles_id.png
    expect: {golden: ../goldens/examples/pebbles_normal.png, metric: angle, max_deg: 1.0}
