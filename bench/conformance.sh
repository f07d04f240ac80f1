#!/usr/bin/env bash
# The conformance matrix on the full corpus, three seeds, one after another (BENCHMARKS.md,
# "Conformance matrix"): raw Markdown, JSON and `time -v` output per seed under OUT, then
# summary.md with min–max ranges over the seeds (bench/conformance_summary.py).
# Usage: bench/conformance.sh OUT [AOKIT]
set -euo pipefail
out=${1:?usage: bench/conformance.sh OUT [AOKIT]}
aokit=${2:-target/release/aokit}
here=$(dirname "$0")
mkdir -p "$out"
. "$here/machine.sh"
{ machine_info "$aokit"; echo "commit $(git rev-parse --short HEAD)"; } > "$out/machine.txt"
for seed in 0 1 2; do
  /usr/bin/time -v "$aokit" bench conformance --full --seed "$seed" --json "$out/full-seed$seed.json" \
    > "$out/full-seed$seed.md" 2> "$out/full-seed$seed.log"
done
python3 "$here/conformance_summary.py" "$out"/full-seed*.json > "$out/summary.md"
