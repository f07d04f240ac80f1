#!/usr/bin/env bash
# Inter-object AO of objects on a ground that occludes, from glTF scenes (bench/ground_scenes.py):
# AO fields and proximity grids at their defaults against the reference of the other objects,
# three runs each. Usage: bench/ground_scenes.sh OUT [AOKIT]
set -euo pipefail
out=${1:?usage: bench/ground_scenes.sh OUT [AOKIT]}
aokit=${2:-target/release/aokit}
mkdir -p "$out"
# The scene writer needs numpy: PYTHON names an interpreter that has it.
"${PYTHON:-python3}" "$(dirname "$0")/ground_scenes.py" "$out"
# shellcheck source=bench/machine.sh
source "$(dirname "$0")/machine.sh"
{
  machine_info "$aokit"
  git rev-parse --short HEAD
} > "$out/machine.txt"
for scene in contact-t0 contact-t2 tabletop workshop; do
  for run in 1 2 3; do
    "$aokit" compare "$out/$scene.glb" --methods fields,grid --json "$out/$scene-run$run.json" -q \
      > "$out/$scene-run$run.md"
  done
done
