#!/usr/bin/env bash
# aokit's ray queries against Intel Embree's C API (bench/embree_peer.c: rtcOccluded1, 4/8/16
# packets and 1M streams, robust and default) on one ray file, 1 and 2 threads, every run kept.
#
#   bench/embree_c.sh [MESH] [RUNS] [RAYS_PER_VERTEX]
#
# Installs Debian's libembree-dev when missing. Raw outputs go to $OUT, by default
# bench/runs/DATE-embree-c-MESH/; the summary (min-max per mode, and aokit's bundles over
# Embree's best mode) is printed and kept there as summary.txt.
set -euo pipefail
cd "$(dirname "$0")/.."
mesh=${1:-assets/stanford-bunny.obj}
runs=${2:-5}
per_vertex=${3:-64}
if [ ! -f /usr/include/embree3/rtcore.h ]; then
  ${SUDO:-$( [ "$(id -u)" = 0 ] || echo sudo )} apt-get install -y libembree-dev
fi
cargo build --release -q -p aokit-cli
A=target/release/aokit
name=$(basename "$mesh"); name=${name%%.*}
out=${OUT:-bench/runs/$(date +%F)-embree-c-$name}
mkdir -p "$out"
# shellcheck source=bench/machine.sh
source bench/machine.sh
{ machine_info "$A"; echo "libembree-dev $(dpkg-query -W -f '${Version}' libembree-dev)"; } > "$out/machine.txt"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
cc -O3 -march=native -fopenmp bench/embree_peer.c -lembree3 -lm -o "$tmp/embree_peer"
"$A" bench rays "$mesh" -o "$tmp/rays.bin" --per-vertex "$per_vertex" > /dev/null
for t in 1 2; do
  "$A" bench trace "$mesh" "$tmp/rays.bin" --threads $t --repeat "$runs" --bundle > "$out/aokit_${t}t_bundle.json"
  "$A" bench trace "$mesh" "$tmp/rays.bin" --threads $t --repeat "$runs" > "$out/aokit_${t}t_single.json"
  "$tmp/embree_peer" "$mesh" "$tmp/rays.bin" $t "$runs" > "$out/embree_${t}t.jsonl"
done
python3 - "$out" <<'PY' | tee "$out/summary.txt"
import json, sys, pathlib
out = pathlib.Path(sys.argv[1])
def span(v):
    return f"{min(v) / 1e6:.2f}-{max(v) / 1e6:.2f}"
for t in (1, 2):
    bundle = json.loads((out / f"aokit_{t}t_bundle.json").read_text())
    single = json.loads((out / f"aokit_{t}t_single.json").read_text())
    rows = [json.loads(l) for l in (out / f"embree_{t}t.jsonl").read_text().splitlines()]
    counts = {bundle["occluded"], single["occluded"]} | {r["occluded"] for r in rows}
    print(f"{t} thread(s), {bundle['rays']} rays, occluded counts {sorted(counts)}")
    print(f"  aokit bundle  {span(bundle['rays_per_s'])} M rays/s")
    print(f"  aokit single  {span(single['rays_per_s'])}")
    for r in rows:
        print(f"  embree {r['mode']:<11} {'robust ' if r['robust'] else 'default'} {span(r['rays_per_s'])}")
    best = max(rows, key=lambda r: sorted(r["rays_per_s"])[len(r["rays_per_s"]) // 2])
    b = bundle["rays_per_s"]
    e = best["rays_per_s"]
    print(f"  bundle / best Embree mode ({best['mode']}, {'robust' if best['robust'] else 'default'}): "
          f"{min(b) / max(e):.2f}-{max(b) / min(e):.2f} (worst pairing - best pairing)")
PY
