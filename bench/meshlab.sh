#!/usr/bin/env bash
# MeshLab's depth-map AO filter (the light-sphere algorithm) against aokit's light sphere and
# hemispherical rasterization on the bunny, on the same machine in the same run.
#   bash bench/meshlab.sh OUT_DIR       (needs: pip install pymeshlab numpy; apt install xvfb)
# MeshLab renders its depth maps with OpenGL: here Mesa's llvmpipe under Xvfb, a software
# rasterizer on the same CPU cores. PyMeshLab's wheel has no Qt platform plugins; they come from
# the PyQt5-Qt5 5.15.2 wheel (PyMeshLab's own Qt version), downloaded to a temporary folder.
set -euo pipefail
out=${1:?usage: bench/meshlab.sh OUT_DIR}
mesh=assets/stanford-bunny.obj
mkdir -p "$out"
cargo build --release -q
A=target/release/aokit
# shellcheck source=bench/machine.sh
source "$(dirname "$0")/machine.sh"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
pip download -q --no-deps PyQt5-Qt5==5.15.2 -d "$tmp/qt"
python3 -m zipfile -e "$tmp"/qt/PyQt5_Qt5-*.whl "$tmp/qt/x"
ml_lib=$(python3 -c "import os, pymeshlab; print(os.path.join(os.path.dirname(pymeshlab.__file__), 'lib'))")
meshlab() {
  xvfb-run -a -s "-screen 0 1280x1024x24" env QT_PLUGIN_PATH="$tmp/qt/x/PyQt5/Qt5/plugins" \
    QT_XCB_GL_INTEGRATION=xcb_glx LD_LIBRARY_PATH="$ml_lib:$tmp/qt/x/PyQt5/Qt5/lib" \
    python3 bench/meshlab_peer.py "$@"
}
{
  machine_info "$A"
  python3 -c "import importlib.metadata as m; print('pymeshlab', m.version('pymeshlab'))"
} > "$out/machine.txt"
$A bake $mesh --samples 2048 -o "$tmp/ref.ply" --quiet
for views in 64 256 1024; do
  meshlab $mesh $views 512 "$tmp/ref.ply" 3 > "$out/meshlab_${views}x512.json"
done
# aokit's evaluation times (bake --json "seconds": the method's work, load excluded) ...
: > "$out/aokit_bake.txt"
for preset in lightsphere@66x512 lightsphere@258x512 lightsphere@1026x512 hemiraster@m32; do
  for i in 1 2 3; do
    $A bake $mesh --method "${preset%@*}" --preset "${preset#*@}" -o "$tmp/b.ply" --json --quiet >> "$out/aokit_bake.txt"
  done
done
# ... and their errors against the same 2048-ray reference as MeshLab's.
for preset in lightsphere@66x512 lightsphere@258x512 lightsphere@1026x512 hemiraster@m32; do
  $A bake $mesh --method "${preset%@*}" --preset "${preset#*@}" -o "$tmp/${preset#*@}.ply" --quiet
  python3 - "$tmp/${preset#*@}.ply" "$tmp/ref.ply" "$preset" >> "$out/aokit_errors.txt" <<'PY'
import sys, numpy as np
sys.path.insert(0, "bench")
from meshlab_peer import read_baked_ply
a, r = read_baked_ply(sys.argv[1]), read_baked_ply(sys.argv[2])
used = np.linalg.norm(r["n"], axis=1) > 0
print(sys.argv[3], "rmse", float(np.sqrt(np.mean((a["vis"][used] - r["vis"][used]) ** 2))))
PY
done
echo "wrote $out"
