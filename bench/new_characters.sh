#!/usr/bin/env bash
# Pose models on characters no default was chosen on: two skinned characters from Debian's
# assimp-testmodels (test/models/X of the assimp repository, BSD-3-Clause, the assimp team),
# converted to GLB by assimp's own exporter, run through `aokit compare` at every default.
#
#   bench/new_characters.sh [OUT_DIR]
#
# - BCN_Epileptic: a human body in three meshes (torso, head, legs) over one 54-joint skin,
#   one 3.3 s clip (a jump); 3,014 vertices.
# - Testwuson: a cartoon pig, 37 joints, clips Wuson_Run, Wuson_Walk and a still bind pose;
#   3,205 vertices.
#
# Then Testwuson cut twice by bench/subdivide_character.py (34,702 vertices), compared once with
# an empty cache: issue 18's 34k-vertex timing. That step needs numpy in $PYTHON (default
# python3) and is skipped without it.
#
# Installs assimp-utils when missing and downloads assimp-testmodels' .deb without installing
# it. Raw tables, JSON and stderr go to OUT_DIR (default bench/runs/DATE-new-characters).
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-bench/runs/$(date +%F)-new-characters}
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
{ machine_info "$A"; echo "assimp-testmodels $version"; } > "$out/machine.txt"
for name in BCN_Epileptic Testwuson; do
  sha256sum "$tmp/$name.glb" | sed "s|$tmp/||" >> "$out/characters.sha256"
  "$A" info "$tmp/$name.glb" > "$out/$name-info.txt"
  # Twice with one cache: the first run traces every pose, the second only what it cannot read.
  for run in 1 2; do
    start=$(date +%s.%N)
    "$A" compare "$tmp/$name.glb" --methods reference,linear,clustered --cache "$tmp/cache" \
      --json "$out/$name-$run.json" > "$out/$name-$run.md" 2> "$out/$name-$run.err"
    echo "$name run $run: $(echo "$(date +%s.%N) - $start" | bc) s" >> "$out/times.txt"
  done
done
python=${PYTHON:-python3}
if "$python" -c 'import numpy' 2> /dev/null; then
  "$python" bench/subdivide_character.py "$tmp/Testwuson.glb" 2 "$tmp/Wuson34k.glb" > /dev/null
  start=$(date +%s.%N)
  "$A" compare "$tmp/Wuson34k.glb" --methods reference,linear,clustered --cache "$tmp/cache34k" \
    --json "$out/Wuson34k.json" > "$out/Wuson34k.md" 2> "$out/Wuson34k.err"
  echo "Wuson34k run 1: $(echo "$(date +%s.%N) - $start" | bc) s" >> "$out/times.txt"
else
  echo "no numpy in $python: the 34k-vertex character skipped" >&2
fi
cat "$out/times.txt"
echo "wrote $out"
