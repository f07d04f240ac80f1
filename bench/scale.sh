#!/usr/bin/env bash
# Scale: a reference bake of a 10M-triangle binary PLY (bench/large_mesh.py's height field)
# against the bunny in the same run: load and BVH build seconds, rays per second, peak RSS.
#
#   bench/scale.sh [AOKIT_BINARY] [RUNS] [SAMPLES]
#
# Prints one JSON line per bake (aokit's --json plus "peak_rss_kb" from GNU time) into
# $OUT (default bench/runs/$(date +%F)-scale/), and the machine beside it.
set -euo pipefail
cd "$(dirname "$0")/.."
aokit=${1:-target/release/aokit}
runs=${2:-3}
samples=${3:-16}
out=${OUT:-bench/runs/$(date +%F)-scale}
mkdir -p "$out"
. bench/machine.sh
machine_info "$aokit" > "$out/machine.txt"
big=${TMPDIR:-/tmp}/aokit-terrain10m.ply
[ -f "$big" ] || python3 bench/large_mesh.py 2237 "$big"
for r in $(seq "$runs"); do
  for input in "$big" assets/stanford-bunny.obj; do
    /usr/bin/time -f '%M' -o "$out/rss.tmp" \
      "$aokit" bake "$input" --samples "$samples" -o "${TMPDIR:-/tmp}/aokit-scale-out.ply" --json -q \
      > "$out/line.tmp"
    python3 - "$out/line.tmp" "$out/rss.tmp" >> "$out/bakes.jsonl" <<'EOF'
import json, sys
line = json.loads(open(sys.argv[1]).read())
line["peak_rss_kb"] = int(open(sys.argv[2]).read().split()[-1])
line["bytes_per_triangle"] = line["peak_rss_kb"] * 1024 / line["triangles"]
print(json.dumps(line))
EOF
  done
done
rm -f "$out/rss.tmp" "$out/line.tmp"
python3 - "$out/bakes.jsonl" <<'EOF'
import json, sys
rows = [json.loads(l) for l in open(sys.argv[1])]
for name in sorted({r["input"] for r in rows}):
    rs = [r for r in rows if r["input"] == name]
    def span(key, f=lambda x: x):
        v = [f(r[key]) for r in rs]
        return f"{min(v):.3g}-{max(v):.3g}"
    print(f"{name}: {rs[0]['triangles']} triangles, {len(rs)} runs: load {span('load_seconds')} s, "
          f"prepare {span('prepare_seconds')} s, {span('rays_per_s', lambda x: x / 1e6)} M rays/s, "
          f"peak {span('bytes_per_triangle')} B/triangle")
EOF
