#!/bin/bash
# usage: run.sh NAME [extra aokit args]; writes out/NAME.md, out/NAME.json, out/NAME.time
n=$1; shift
cd /tmp/planar-trial
/usr/bin/time -v -o out/$n.time timeout 150 /tmp/planar-trial/aokit compare scenes/$n.glb --methods fields,grid --not-receiver ${NOTREC:-ground} --json out/$n.json -q "$@" > out/$n.md 2> out/$n.err
rc=$?
echo "== $n rc=$rc wall=$(grep Elapsed out/$n.time | awk '{print $NF}') maxrss_kB=$(grep Maximum out/$n.time | awk '{print $NF}')"
cat out/$n.md | grep -v '^$'; head -c 600 out/$n.err
