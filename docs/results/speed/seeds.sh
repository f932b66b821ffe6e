#!/bin/bash
BIN=${BIN:?set BIN to a folder holding pcmarl-mid (933d1ef) and pcmarl-final (66dea25)}
OUT=${OUT:-/tmp/speed-seeds}; rm -rf $OUT; mkdir -p $OUT
for s in 2 3 4; do
  for b in mid final; do
    $BIN/pcmarl-$b train --scenario simple_spread --flavour mpe2 --algorithm maddpg --quiet --threads 1 --seed $s --out $OUT/$b-$s > $OUT/$b-$s.log 2>&1 &
  done
  wait
  rm -f $OUT/*/checkpoint.safetensors
done
grep -h "mean all-agent" $OUT/*.log
