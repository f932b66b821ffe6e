#!/bin/bash
# usage: BIN=DIR ab.sh REPS "bench update args" BUILD...
# Runs `DIR/pcmarl-BUILD bench update ARGS` for every build in turn, REPS times, and prints per
# build the median rounds and the fastest blocks (ms) in the order they ran ("-" where a build
# prints no median round), then, for every build after the first, the median over the
# repetitions of its median round divided by the first build's in the same repetition: builds
# that ran a few seconds apart share the machine's spell, so the ratio is steadier than either.
set -u
BIN=${BIN:?set BIN to a folder holding pcmarl-BUILD for each BUILD}
reps=$1; args=$2; shift 2
for r in $(seq "$reps"); do for b in "$@"; do
  l=$("$BIN/pcmarl-$b" bench update $args 2>&1 | grep round_ms)
  fast=$(echo "$l" | awk '{print $2}')
  med=$(echo "$l" | grep -o 'median round: [0-9.]*' | awk '{print $3}')
  echo "$r $b ${med:--} $fast"
done; done | awk -v first="$1" '
  { m[$2] = m[$2] " " $3; f[$2] = f[$2] " " $4; med[$1, $2] = $3; if (!($2 in seen)) { seen[$2]; order[++n] = $2 } if ($1 > reps) reps = $1 }
  END {
    for (i = 1; i <= n; i++) print order[i] " | med" m[order[i]] " | fast" f[order[i]]
    for (i = 2; i <= n; i++) {
      k = 0
      for (r = 1; r <= reps; r++)
        if (med[r, first] != "-" && med[r, order[i]] != "-" && med[r, first] > 0)
          q[++k] = med[r, order[i]] / med[r, first]
      if (k == 0) continue
      # insertion sort, then the median
      for (a = 2; a <= k; a++) { v = q[a]; for (b = a - 1; b >= 1 && q[b] > v; b--) q[b + 1] = q[b]; q[b + 1] = v }
      mid = (k % 2) ? q[(k + 1) / 2] : (q[k / 2] + q[k / 2 + 1]) / 2
      printf "%s / %s, median round: median ratio %.3f over %d repetitions (%.3f to %.3f)\n", order[i], first, mid, k, q[1], q[k]
    }
  }'
