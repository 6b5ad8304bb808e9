# Meshes: unwrap, object-space normals of the mesh itself, displacement.
version: 1
inputs:
  pebble: ../demo/pebble.obj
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
