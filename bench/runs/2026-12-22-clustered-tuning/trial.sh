#!/bin/bash
# trial.sh CHAR MODEL FRAMES FEATURES PARAMS
A=/work/main/target/release/aokit
c=$1; m=$2; f=$3; feat=$4; p=$5
s=$(date +%s.%N)
o=$(AOKIT_CACHE_DIR=${CACHE:-/tmp/robot-cache} $A train $m $c --frames $f --features $feat --params "$p" -o /tmp/nc-runs/t.model --quiet 2>&1 | grep -o "held-back RMSE [0-9.]*" | head -1)
echo "$(basename $c) $m f$f $feat [$p]: $o ($(echo "$(date +%s.%N)-$s"|bc|cut -c1-5) s)"
