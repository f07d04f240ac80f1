#!/usr/bin/env bash
# Hemispherical rasterization against the 256-ray reference on detailed characters (issue 19's
# target: within 2x the reference's time at the same or lower RMSE). Two characters of Debian's
# assimp-testmodels (BSD-3-Clause, the assimp team), converted to GLB by assimp and cut twice by
# bench/subdivide_character.py: BCN_Epileptic (42,788 vertices) and Testwuson (34,702), and the
# Stanford bunny shipped in assets/. Each `aokit compare` at the rest pose runs RUNS times, with
# a second binary BASE (an older build) alternating with it where given.
#
#   bench/hemiraster_characters.sh [OUT_DIR] [RUNS] [BASE]
#
# Needs assimp-utils (installed when missing) and numpy in $PYTHON (default python3).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-bench/runs/$(date +%F)-hemiraster-characters}
runs=${2:-3}
base=${3:-}
mkdir -p "$out"
cargo build --release -q -p aokit-cli
A=$PWD/target/release/aokit
# shellcheck source=bench/machine.sh
source bench/machine.sh
# shellcheck source=bench/assimp_characters.sh
source bench/assimp_characters.sh
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
version=$(assimp_characters "$tmp")
{
  machine_info "$A"
  echo "assimp-testmodels $version"
  if [ -n "$base" ]; then echo "base: $("$base" --version)"; fi
} > "$out/machine.txt"
python=${PYTHON:-python3}
for name in BCN_Epileptic Testwuson; do
  "$python" bench/subdivide_character.py "$tmp/$name.glb" 2 "$tmp/$name-2.glb" > /dev/null
done
cp assets/stanford-bunny.obj "$tmp/"
for mesh in BCN_Epileptic-2.glb Testwuson-2.glb stanford-bunny.obj; do
  for run in $(seq "$runs"); do
    for bin in "$A" $base; do
      tag=$([ "$bin" = "$A" ] && echo new || echo base)
      "$bin" compare "$tmp/$mesh" --methods reference:samples=256,hemiraster --reference-samples 1024 \
        > "$out/${mesh%.*}-$tag-$run.md" 2> /dev/null
      echo "$mesh $tag $run: $(grep -E '^\| (reference|hemiraster) ' "$out/${mesh%.*}-$tag-$run.md" |
        awk -F'|' '{printf "%s %s+%s s RMSE %s; ", $2, $5, $6, $8}')" | tee -a "$out/summary.txt"
    done
  done
done
echo "wrote $out"
