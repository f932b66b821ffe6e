#!/bin/bash
# A third repetition of both full runs, alternated: BIN holds pcmarl-b0 (fc685ff) and pcmarl-head.
set -u
BIN=${BIN:?}; OUT=${OUT:-/tmp/speed-rep3}; rm -rf $OUT; mkdir -p $OUT; cd $OUT
echo "== start $(date -u +%T)"
for b in b0 head; do
  echo "-- full maddpg $b rep 3 $(date -u +%T)"
  $BIN/pcmarl-$b train --scenario simple_spread --flavour mpe2 --algorithm maddpg --quiet --out $OUT/maddpg-$b-3 2>&1 | tail -4
  rm -f $OUT/maddpg-$b-3/checkpoint*
done
for b in b0 head; do
  echo "-- default $b rep 3 $(date -u +%T)"
  $BIN/pcmarl-$b train --quiet --out $OUT/default-$b-3 2>&1 | tail -4
  rm -f $OUT/default-$b-3/checkpoint*
done
echo "== end $(date -u +%T)"
