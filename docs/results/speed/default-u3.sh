#!/bin/bash
# Alternated, after alternated.sh: bench update at U = 3 (the default's critics), bench env, and
# a third default run per build. BIN holds pcmarl-b0 (fc685ff, one thread), pcmarl-cur and
# pcmarl-new. 2026-12-21 (AMD EPYC without AVX-512): cur = 9795af2, new = eb11017.
set -u
BIN=${BIN:?set BIN to a folder holding pcmarl-b0, pcmarl-cur and pcmarl-new}; OUT=${OUT:-/tmp/speed3}; rm -rf $OUT; mkdir -p $OUT; cd $OUT
echo "== start $(date -u +%T)"
for rep in 1 2; do
  for b in b0 cur new; do
    for t in 1 2; do
      if [ $b = b0 ] && [ $t = 2 ]; then continue; fi
      th=""; [ $b != b0 ] && th="--threads $t"
      echo "-- bench update $b --critics 3 threads $t rep $rep"
      $BIN/pcmarl-$b bench update --critics 3 $th --rounds 200 2>&1 | tail -2
    done
  done
  for b in b0 new; do echo "-- bench env $b rep $((rep + 2))"; $BIN/pcmarl-$b bench env 2>&1 | tail -1; done
done
for b in b0 cur new; do
  echo "-- default $b rep 3 $(date -u +%T)"
  $BIN/pcmarl-$b train --quiet --out $OUT/default-$b-3 2>&1 | tail -4
done
echo "== end $(date -u +%T)"
