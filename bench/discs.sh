#!/usr/bin/env bash
# The disc method's benchmarks for BENCHMARKS.md: per-frame time on the deforming bunny, the
# scaling sweep, and the pass-scheme / shadow-form sweep against the reference on the meshes.
#   bash bench/discs.sh OUT_DIR     (the sweep also uses ../shared/meshes when present)
set -euo pipefail
out=${1:?usage: bench/discs.sh OUT_DIR}
mkdir -p "$out"
cargo build --release -q
A=target/release/aokit
for th in 1 2 4; do
  $A bench discs assets/stanford-bunny.obj --frames 30 --threshold $th > "$out/frame_threshold$th.json"
done
$A bench discs-scaling > "$out/scaling.json" 2> /dev/null
rows="discs:passes=1;combine=last,discs:passes=2;combine=last,discs:passes=2;combine=average,discs:passes=3;combine=last,discs:passes=8;combine=damped,discs:passes=1;combine=last;form=frontface,discs:passes=2;combine=last;form=frontface,discs:passes=2;combine=last;threshold=2,discs:passes=2;combine=last;threshold=4"
meshes="assets/stanford-bunny.obj assets/spot.obj"
for m in teapot cow homer fandisk; do
  [ -f "../shared/meshes/$m.obj" ] && meshes="$meshes ../shared/meshes/$m.obj"
done
for m in $meshes; do
  $A compare "$m" --reference-samples 2048 --methods "$rows" --json "$out/schemes_$(basename "$m" .obj).json" --quiet > /dev/null
done
echo "wrote $out"
