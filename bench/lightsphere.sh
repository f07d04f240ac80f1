#!/usr/bin/env bash
# The light sphere's preset grid on the bunny: directions 18/66/258/1026 × depth maps
# 256/512/1024, against the reference at 2048 rays (time and error, for the convergence curves).
#   bash bench/lightsphere.sh OUT_DIR
set -euo pipefail
out=${1:?usage: bench/lightsphere.sh OUT_DIR}
mkdir -p "$out"
cargo build --release -q
rows=""
for level in 1 2 3 4; do
  for res in 256 512 1024; do
    rows="$rows${rows:+,}lightsphere:level=$level;resolution=$res"
  done
done
target/release/aokit compare assets/stanford-bunny.obj --reference-samples 2048 --methods "$rows" \
  --json "$out/lightsphere_grid_bunny.json" --quiet > "$out/lightsphere_grid_bunny.md"
echo "wrote $out"
