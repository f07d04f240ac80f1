#!/usr/bin/env bash
# Image-space methods on the demo scene (the bunny on its ground plane, `aokit demo`): per-frame
# times at 1280×720, then per-pixel errors against the reference at 1024 rays on the same view
# at 640×360, with the images and heat maps.
#   bash bench/screen.sh OUT_DIR
set -euo pipefail
out=${1:?usage: bench/screen.sh OUT_DIR}
mkdir -p "$out"
cargo build --release -q
A=target/release/aokit
# shellcheck source=bench/machine.sh
source "$(dirname "$0")/machine.sh"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
$A demo -o "$tmp/demo" --quiet
scene="$tmp/demo/demo.glb"
{
  machine_info "$A"
} > "$out/machine.txt"
# Two views: the default framing (the whole scene with its ground; about a tenth of the frame
# sees the scene) and the close view `aokit demo` renders its picture from, at 16:9 (about half
# the frame). Every row renders its own G-buffer; the `gbuffer` row is that alone.
rows="gtao@low,gtao@medium,gtao@medium-raw,gtao@high,screen@hf16,screen@hf16:denoise=0,screen@hf16:denoise=0;samples=1,screen@hf16:spheres=256,screen@hf32,screen"
$A bench screen "$scene" --width 1280 --height 720 --repeat 15 --methods "$rows" > "$out/times_1280x720.jsonl"
$A bench screen "$scene" --width 1280 --height 720 --repeat 15 \
  --eye=0.1505,0.2470,0.3026 --target=-0.0168,0.1102,-0.0015 --methods "$rows" > "$out/times_1280x720_close.jsonl"
$A compare "$scene" --view --width 640 --height 360 --reference-samples 1024 --quiet \
  --methods "gtao@low,gtao@medium,gtao@high,gtao@ultra,gtao@medium:normalize=0,gtao@medium:falloff=0.615,gtao@medium-raw,screen@hf16,screen@hf32,screen,screen@clamp,screen@sum,screen@eq14,screen@all-pixels,screen:spheres=64,screen:spheres=1024" \
  --images "$out/images" --json "$out/errors_640x360.json" > "$out/errors_640x360.md"
# The shipped rigid-object scene at t = 2 s (objects close together), same error rows.
$A compare assets/scenes/contact.json --time 2 --view --width 640 --height 360 --reference-samples 1024 --quiet \
  --methods "gtao@low,gtao@medium,gtao@high,screen@hf16,screen@hf32,screen,screen@clamp,screen@eq14" \
  --images "$out/contact_images" --json "$out/contact_t2_640x360.json" > "$out/contact_t2_640x360.md"
echo "wrote $out"
