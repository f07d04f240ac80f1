#!/usr/bin/env bash
# Runs every benchmark of BENCHMARKS.md and writes the raw outputs to a folder.
#   bash bench/run.sh OUT_DIR [MESH]        (needs: pip install embreex numpy; bpy optional)
set -euo pipefail
out=${1:?usage: bench/run.sh OUT_DIR [MESH]}
mesh=${2:-assets/stanford-bunny.obj}
mkdir -p "$out"
cargo build --release -q
A=target/release/aokit
# shellcheck source=bench/machine.sh
source "$(dirname "$0")/machine.sh"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
{
  machine_info "$A"
  python3 -c "import importlib.metadata as m; print('embreex', m.version('embreex'), 'numpy', m.version('numpy'))"
} > "$out/machine.txt"
$A bench rays "$mesh" -o "$tmp/rays_inf.bin" > /dev/null
$A bench rays "$mesh" -o "$tmp/rays_01.bin" --tmax-fraction 0.1 > /dev/null
for f in rays_inf rays_01; do
  for t in 1 2; do
    $A bench trace "$mesh" "$tmp/$f.bin" --threads $t --repeat 5 > "$out/aokit_${f}_${t}t_single.json"
    $A bench trace "$mesh" "$tmp/$f.bin" --threads $t --repeat 5 --bundle > "$out/aokit_${f}_${t}t_bundle.json"
  done
  python3 bench/embree_peer.py rays "$mesh" "$tmp/$f.bin" > "$out/embree_${f}.json"
done
: > "$out/bake.txt"
for i in 1 2 3 4 5 6 7; do
  /usr/bin/time -f "wall %e" $A bake "$mesh" -o "$tmp/b.ply" --json --quiet >> "$out/bake.txt" 2>&1
done
# Texture bake of spot (UV-mapped), 1024² at 64 rays per texel, and Blender's for scale.
: > "$out/texture.txt"
for i in 1 2 3; do
  /usr/bin/time -f "wall %e" $A bake assets/spot.obj --texture 1024 --samples 64 -o "$tmp/spot.glb" --json --quiet >> "$out/texture.txt" 2>&1
done
if python3 -c "import bpy" 2>/dev/null; then
  python3 bench/blender_bake.py assets/spot.obj 1024 64 "$tmp/blender.png" 2 2>/dev/null | tail -n 1 > "$out/blender_texture.json"
fi
$A bake "$mesh" -o "$tmp/b4096.ply" --samples 4096 --json --quiet > "$out/bake4096.json"
python3 bench/embree_peer.py agree "$tmp/b4096.ply" 4096 "$mesh" 4096 > "$out/agree.json"
echo "wrote $out"
