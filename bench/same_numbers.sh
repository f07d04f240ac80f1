#!/bin/bash
# Runs every method through bake, render, compare (vertices, frames, a view), a texture bake and
# the report's smoke suite with two aokit binaries, and says whether their numbers are the same:
# output files byte for byte, JSON with times (and fits of times) left out.
#   bench/same_numbers.sh OLD_AOKIT NEW_AOKIT [WORKDIR]
set -euo pipefail
old=$(realpath "$1"); new=$(realpath "$2"); work=${3:-$(mktemp -d)}
cd "$(dirname "$0")/.."
B=assets/stanford-bunny.obj; S=assets/scenes/contact.json; T=assets/spot.obj
strip() { python3 - "$1" <<'PY'
import json, sys
drop = ("exponent", "ratio", "rays_per_s", "threads", "command", "date", "memory_bytes", "peak_memory_bytes")
def strip(o):
    if isinstance(o, dict):
        return {k: strip(v) for k, v in o.items()
                if not (k.endswith("_s") or k.endswith("_ms") or "seconds" in k or k in drop)}
    if isinstance(o, list):
        return [strip(v) for v in o]
    return o
print(json.dumps(strip(json.load(open(sys.argv[1]))), indent=1, sort_keys=True))
PY
}
run() {
  local A=$1 O=$2; mkdir -p "$O"
  for m in reference discs hemiraster lightsphere; do
    extra=(); [ $m = reference ] && extra=(--samples 32)
    $A bake $B -o $O/bunny-$m.ply --method $m "${extra[@]}" -q --json > $O/bunny-$m.raw
    python3 -c 'import json,sys; print(json.dumps(json.loads(open(sys.argv[1]).read()), sort_keys=True))' $O/bunny-$m.raw > $O/tmp.json
    strip $O/tmp.json > $O/bunny-$m.json
  done
  for m in fields grid; do
    $A bake $S -o $O/contact-$m.ply --method $m -q
    $A render $S -o $O/contact-$m.png --method $m --width 96 --height 72 -q
    $A bake $S --frames 3 -o $O/frames-$m.ply --method $m -q
  done
  for m in reference gtao screen discs hemiraster lightsphere; do
    extra=(); [ $m = reference ] && extra=(--params samples=16)
    $A render $T -o $O/spot-$m.png --method $m --width 96 --height 72 -q "${extra[@]}"
  done
  $A bake $T -o $O/spot-tex.png --texture 64 --samples 16 -q
  $A bake $T -o $O/spot-tex-hemiraster.png --texture 64 --method hemiraster -q
  $A compare $S --reference-samples 64 --methods 'fields@8,grid@16,reference@preview' --json $O/c.raw --no-table -q; strip $O/c.raw > $O/compare-contact.json
  $A compare $S --frames 3 --reference-samples 32 --methods 'fields@8,grid@16' --json $O/c.raw --no-table -q; strip $O/c.raw > $O/compare-frames.json
  $A compare $B --reference-samples 64 --json $O/c.raw --no-table -q; strip $O/c.raw > $O/compare-bunny.json
  $A compare $T --view --width 64 --height 48 --reference-samples 32 --json $O/c.raw --no-table -q; strip $O/c.raw > $O/compare-view.json
  $A report --suite smoke -o $O/report -q > /dev/null; strip $O/report/results.json > $O/report.json
  rm -f $O/*.raw $O/tmp.json
  (cd $O && sha256sum *.ply *.png *.json $(find report/images -type f | sort)) > $O/sums.txt
}
run "$old" "$work/old"; run "$new" "$work/new"
if diff "$work/old/sums.txt" "$work/new/sums.txt"; then
  echo "same numbers: $(wc -l < "$work/new/sums.txt") files (outputs and JSON without times) in $work"
else
  echo "numbers differ (see the lines above; files in $work)"; exit 1
fi
