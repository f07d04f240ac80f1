#!/usr/bin/env bash
# Object-space methods (AO fields, proximity grids) on the shipped rigid-object scene: precompute
# time and file size per occluder, per-frame evaluation at 1280×720, and errors against the
# reference of the other objects over the animation.
#   bash bench/objects.sh OUT_DIR
set -euo pipefail
out=${1:?usage: bench/objects.sh OUT_DIR}
mkdir -p "$out"
cargo build --release -q
A=target/release/aokit
# shellcheck source=bench/machine.sh
source "$(dirname "$0")/machine.sh"
scene=assets/scenes/contact.json
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
{
  machine_info "$A"
} > "$out/machine.txt"
# Precompute per occluder, three runs each (the bunny: 35,947 vertices; spot: 2,930).
: > "$out/precompute.txt"
for mesh in assets/stanford-bunny.obj assets/spot.obj; do
  for row in "fields --preset 8" "fields --preset 16" "fields" "fields --preset 32-8bit" \
             "grid --preset 16" "grid" "grid --preset 32-simple" "grid --preset 64"; do
    for run in 1 2 3; do
      # shellcheck disable=SC2086
      $A precompute $row "$mesh" -o "$tmp/occluder.bin" --quiet >> "$out/precompute.txt"
    done
  done
done
# Per-frame evaluation of a 1280×720 view at t = 2 s (objects closest), 11 runs; the first row
# is the G-buffer alone.
$A bench screen "$scene" --time 2 --width 1280 --height 720 --repeat 11 \
  --methods "fields@8,fields@16,fields,grid@16,grid,grid@32-simple" > "$out/times_1280x720.jsonl"
# Errors per vertex over five frames of the animation (t = 0, 1, 2, 3, 4 s).
$A compare "$scene" --frames 5 --reference-samples 4096 --quiet \
  --methods "fields@8,fields@16,fields,fields@32-8bit,fields@32-unfiltered,fields@16:a0=0.25,fields@16:a0=1,fields@16:p=1,fields@16:p=4" \
  --json "$out/fields_vertices.json" > "$out/fields_vertices.md"
$A compare "$scene" --frames 5 --reference-samples 4096 --quiet \
  --methods "grid@16,grid,grid@64,grid@32-simple,grid:bits=16,grid:epsilon=0.003,grid:epsilon=0.004,grid:epsilon=0.007,grid:epsilon=0.01" \
  --json "$out/grid_vertices.json" > "$out/grid_vertices.md"
# Errors per pixel of the default view over three frames, with images and heat maps.
$A compare "$scene" --frames 3 --view --width 640 --height 360 --reference-samples 1024 --quiet \
  --max-distance 1000 --methods "fields@8,fields,grid,grid@32-simple" \
  --images "$out/images" --json "$out/pixels_640x360.json" > "$out/pixels_640x360.md"
echo "wrote $out"
