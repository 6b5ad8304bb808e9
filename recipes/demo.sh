#!/usr/bin/env bash
# A tour of the single commands on the inputs shipped under recipes/demo/, outputs in
# demo-out/ (or $1). The same kinds of bake as recipes/demo.yaml (the README's demo
# command), at other sizes: this shows the CLI, it is not a copy of the recipe.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
out="${1:-demo-out}"
mkdir -p "$out"
bakery normal "$here/demo/height.png" -o "$out/normal.png" --scale 0.05 --border wrap --mips
bakery cubemap "$here/demo/sky.exr" -o "$out/sky.exr" --size 64 --layout hcross --mips
bakery latlong "$out/sky.exr" -o "$out/sky_latlong.exr"
bakery preview "$out/sky.exr" -o "$out/preview.png" --size 256 --normal-map "$out/normal.png" --exposure -1
bakery unwrap "$here/demo/pebble.obj" -o "$out/pebble_unwrapped.obj" --resolution 256 --preview "$out/pebble_uv.png"
bakery normal "$here/demo/height.png" --space object --mesh "$here/demo/pebble.obj" -o "$out/pebble_object_normal.png" --scale 0.05 --border wrap
bakery displace "$here/demo/pebble.obj" "$here/demo/height.png" -o "$out/pebble_displaced.obj" --scale 0.05 --subdivide 0.1
bakery info "$out/normal.png"
echo "demo: wrote $(ls "$out" | wc -l) files to $out/"
