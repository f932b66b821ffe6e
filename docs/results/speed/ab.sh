#!/bin/bash
# usage: BIN=DIR ab.sh REPS "bench update args" BUILD...
# Runs `DIR/pcmarl-BUILD bench update ARGS` for every build in turn, REPS times, and prints per
# build the median rounds and the fastest blocks (ms) in the order they ran ("-" where a build
# prints no median round).
set -u
BIN=${BIN:?set BIN to a folder holding pcmarl-BUILD for each BUILD}
reps=$1; args=$2; shift 2
for r in $(seq "$reps"); do for b in "$@"; do
  l=$("$BIN/pcmarl-$b" bench update $args 2>&1 | grep round_ms)
  fast=$(echo "$l" | awk '{print $2}')
  med=$(echo "$l" | grep -o 'median round: [0-9.]*' | awk '{print $3}')
  echo "$b ${med:--} $fast"
done; done | awk '{m[$1]=m[$1]" "$2; f[$1]=f[$1]" "$3} END {for (k in m) print k" | med"m[k]" | fast"f[k]}'
