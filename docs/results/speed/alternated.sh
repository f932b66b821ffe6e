#!/bin/bash
# Alternated measurements of release builds, one after the other on one machine: BIN holds
# pcmarl-NAME for every NAME in BUILDS; pcmarl-b0 (fc685ff) has no --threads option and runs on
# one thread. 2026-12-15 (first log): BUILDS="b0 mid final" (fc685ff, 933d1ef, 66dea25);
# 2026-12-15 (second log): BUILDS="b0 final new" (fc685ff, 66dea25, 804349d);
# 2026-12-15 (third log): BUILDS="b0 new cur" (fc685ff, 804349d, e255d93);
# 2026-12-15 (fourth log): BUILDS="b0 new exp" (fc685ff, 804349d, b5264c0);
# 2026-12-20 (another machine, AMD EPYC): BUILDS="b0 cur head" (fc685ff, d278c68, 7969386) and
# BUILDS="b0 cur final" (fc685ff, d278c68, ea843d4).
# 2026-12-21 (another machine, AMD EPYC without AVX-512): BUILDS="b0 cur new" (fc685ff, 9795af2,
# eb11017).
# 2026-12-21 (the same machine, a later session): BUILDS="b0 prev head" (fc685ff, eb11017,
# af297ef), FULL="b0 head".
# 2026-12-21 (the same machine, a third session): BENCH=0 FULL="b0 head" (fc685ff, af297ef):
# the full runs only.
# Bench lines: round_ms (fastest block; mean; median round, from 2026-12-21's later session) and
# act_us (one step's soft actions, likewise).
set -u
BIN=${BIN:?set BIN to a folder holding pcmarl-NAME for each NAME of BUILDS}
BUILDS=${BUILDS:-b0 mid final}
FULL=${FULL:-$BUILDS}
BENCH=${BENCH:-1}  # 0: the full runs only
OUT=${OUT:-/tmp/speed}; rm -rf $OUT; mkdir -p $OUT; cd $OUT
echo "== start $(date -u +%T)"
for rep in $([ "$BENCH" = 0 ] || echo 1 2); do
  for b in $BUILDS; do
    bin=$BIN/pcmarl-$b
    for args in "--critics 1" "--critics 3" "--critics 4" "--critics 1 --buffer 1000000"; do
      for t in 1 2; do
        if [ $b = b0 ] && [ $t = 2 ]; then continue; fi
        th=""; [ $b != b0 ] && th="--threads $t"
        echo "-- bench update $b $args threads $t rep $rep"
        $bin bench update $args $th --rounds 200 2>&1 | tail -3
      done
    done
  done
done
for rep in $([ "$BENCH" = 0 ] || echo 1 2); do
  for b in b0 ${BUILDS##* }; do
    echo "-- bench env $b rep $rep"; $BIN/pcmarl-$b bench env 2>&1 | tail -3
  done
done
for rep in 1 2; do
  for b in $FULL; do
    echo "-- full maddpg $b rep $rep $(date -u +%T)"
    $BIN/pcmarl-$b train --scenario simple_spread --flavour mpe2 --algorithm maddpg --quiet --out $OUT/maddpg-$b-$rep 2>&1 | tail -4
    rm -f $OUT/maddpg-$b-$rep/*.ckpt $OUT/maddpg-$b-$rep/checkpoint* 2>/dev/null; du -sh $OUT/maddpg-$b-$rep | tail -1
  done
done
for rep in 1 2; do
  for b in $FULL; do
    echo "-- default $b rep $rep $(date -u +%T)"
    $BIN/pcmarl-$b train --quiet --out $OUT/default-$b-$rep 2>&1 | tail -4
    rm -f $OUT/default-$b-$rep/*.ckpt $OUT/default-$b-$rep/checkpoint* 2>/dev/null
  done
done
echo "== end $(date -u +%T)"
