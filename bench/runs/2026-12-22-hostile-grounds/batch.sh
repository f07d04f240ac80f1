#!/bin/bash
cd /tmp/planar-trial
for n in "$@"; do ./run.sh $n > out/$n.log 2>&1; /tmp/np/bin/python summ.py $n | tee -a summary.txt; done
