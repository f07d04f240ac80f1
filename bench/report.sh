#!/usr/bin/env bash
# The comparison report on its default suite, and the part of it the README shows:
#   bash bench/report.sh OUT_DIR
# writes the whole report (index.html, results.json, images, plots) to OUT_DIR, puts Table 1
# into README.md, and copies results.json, table1.md, the plots and a few pictures into
# docs/report/ (what the README links; a test checks README, table1.md and results.json agree).
set -euo pipefail
out=${1:?usage: bench/report.sh OUT_DIR}
cargo build --release -q
A=target/release/aokit
# shellcheck source=bench/machine.sh
source "$(dirname "$0")/machine.sh"
$A report --suite default -o "$out" --readme README.md > /dev/null
machine_info "$A" > "$out/machine.txt"
rm -rf docs/report && mkdir -p docs/report/plots
cp "$out/results.json" "$out/table1.md" "$out/machine.txt" docs/report/
cp "$out"/plots/*.svg docs/report/plots/
for pair in scene-all:reference scene-all:hemiraster view-scene:reference view-scene:gtao; do
  t=${pair%%:*} m=${pair##*:}
  cp "$out/images/$t/$m.png" "docs/report/$t-$m.png"
  [ "$m" = reference ] || cp "$out/images/$t/$m.error.png" "docs/report/$t-$m.error.png"
done
echo "wrote $out and docs/report/"
