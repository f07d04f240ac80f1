#!/usr/bin/env bash
# Learned pose → AO models on the shipped characters: training time, model bytes against the
# training poses' AO, per-frame evaluation, and errors on held-out poses (times of the training
# clips no training or held-back pose uses; Fox's Run clip left out of training), for each
# pose-feature encoding.
#   bash bench/animated.sh OUT_DIR
set -euo pipefail
out=${1:?usage: bench/animated.sh OUT_DIR}
mkdir -p "$out"
cargo build --release -q
A=target/release/aokit
# shellcheck source=bench/machine.sh
source "$(dirname "$0")/machine.sh"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
{
  machine_info "$A"
} > "$out/machine.txt"
# Rows: each model with its default features (matrix for both), then the other
# encodings and a few parameters. With --frames the training set is fixed; the settings a row
# does not name are still chosen on held-back poses, as `aokit train` does.
rows="reference:samples=256,linear,linear:features=handles,linear:features=quaternion,linear:ridge=0.01,clustered,clustered:features=handles,clustered:features=quaternion,clustered:clusters=8,clustered:clusters=16,clustered:basis=4,clustered:vertex_clusters=64;basis=8"
# CesiumMan: one 2 s clip, 120 training poses, judged on 24 held-out times of it.
$A compare assets/animated/CesiumMan.glb --methods "$rows" --frames 120 \
  --reference-samples 2048 --cache "$tmp/cache" --quiet \
  --json "$out/cesiumman.json" > "$out/cesiumman.md"
# Fox: trained on Survey and Walk (120 poses each), judged on held-out times of them and on Run.
$A compare assets/animated/Fox.glb --methods "$rows" --train-clips Survey,Walk --test-clip Run \
  --frames 120 --reference-samples 2048 --cache "$tmp/cache" --quiet \
  --json "$out/fox.json" > "$out/fox.md"
# Training from the command line (reference AO of the training poses included).
for model in linear clustered; do
  $A train "$model" assets/animated/CesiumMan.glb --frames 120 -o "$tmp/man.$model" --quiet >> "$out/train.txt"
  $A train "$model" assets/animated/Fox.glb --clips Survey,Walk --frames 120 -o "$tmp/fox.$model" --quiet >> "$out/train.txt"
done
echo "wrote $out"
