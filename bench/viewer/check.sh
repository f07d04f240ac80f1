#!/usr/bin/env bash
# Opens a baked GLB in a real glTF viewer — three.js's GLTFLoader in headless Chromium — lit by
# ambient light only, once as loaded and once with its aoMap removed, and reports how many pixels
# the occlusion texture darkens. Needs Debian's chromium (apt-get install chromium) and npm.
#   bash bench/viewer/check.sh BAKED.glb OUT_DIR
set -euo pipefail
glb=${1:?usage: check.sh BAKED.glb OUT_DIR}
out=${2:?usage: check.sh BAKED.glb OUT_DIR}
here=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$out"
[ -d "$here/node_modules/three" ] || npm install --prefix "$here" --no-audit --no-fund --silent three@0.170.0
cp "$glb" "$here/spot.glb"
python3 -m http.server 8765 --bind 127.0.0.1 --directory "$here" > /dev/null 2>&1 &
server=$!
trap 'kill $server; rm -f "$here/spot.glb"' EXIT
sleep 1
for ao in 1 0; do
  profile=$(mktemp -d)
  timeout 90 chromium --headless --no-sandbox --disable-gpu --use-angle=swiftshader --enable-unsafe-swiftshader \
    --disable-quic --no-first-run --disable-background-networking --disable-component-update --disable-sync \
    --user-data-dir="$profile" --window-size=512,512 --virtual-time-budget=20000 \
    --screenshot="$out/ao$ao.png" "http://127.0.0.1:8765/index.html?ao=$ao" > /dev/null 2>&1
  rm -rf "$profile"
done
python3 - "$out" <<'PY'
import sys
import numpy as np
from PIL import Image
out = sys.argv[1]
a = np.asarray(Image.open(f"{out}/ao1.png").convert("L"), dtype=float)
b = np.asarray(Image.open(f"{out}/ao0.png").convert("L"), dtype=float)
print({"mean_grey_with_ao": round(a.mean(), 2), "mean_grey_without": round(b.mean(), 2),
       "pixels_darker_by_more_than_8": int(((b - a) > 8).sum()), "pixels_brighter_by_more_than_8": int(((a - b) > 8).sum())})
PY
