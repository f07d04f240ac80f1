#!/usr/bin/env bash
# Hemispherical rasterization on the bunny against the reference at 2048 rays: the presets
# (mask 16/32/64, far field on and off), then sweeps of the near radius and the plane table
# (time and error, for the convergence curves of BENCHMARKS.md).
#   bash bench/hemiraster.sh OUT_DIR
set -euo pipefail
out=${1:?usage: bench/hemiraster.sh OUT_DIR}
mkdir -p "$out"
cargo build --release -q
A=target/release/aokit
mesh=assets/stanford-bunny.obj
$A compare $mesh --reference-samples 2048 --quiet \
  --methods "hemiraster@m16,hemiraster@m32,hemiraster@m64,hemiraster@m16-full,hemiraster@m32-full,hemiraster@m64-full" \
  --json "$out/hemiraster_presets_bunny.json" > "$out/hemiraster_presets_bunny.md"
rows=""
for r in 0.01 0.02 0.03 0.05 0.1; do rows="$rows${rows:+,}hemiraster:near_radius=$r"; done
for t in 17 33 65 129; do rows="$rows,hemiraster:plane_table=$t"; done
for f in 0.005 0.01 0.05; do rows="$rows,hemiraster:far_ratio=$f"; done
$A compare $mesh --reference-samples 2048 --quiet --methods "$rows" \
  --json "$out/hemiraster_sweeps_bunny.json" > "$out/hemiraster_sweeps_bunny.md"
echo "wrote $out"
