#!/usr/bin/env bash
# Builds docs/results/recommended from the runs trained for it and the committed reports of the
# runs it shares with other grids (see README.md beside this file):
#   docs/results/recommended/build.sh RUNS_TABLE3
# RUNS_TABLE3: the run directories of experiments/recommended/table3.toml trained so far (the
# `--only` runs of README.md); its own report goes to table3/new-runs (with windows.csv, so
# later seeds can be added to it without these directories).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../../.."
PCMARL="${PCMARL:-target/release/pcmarl}"
R=docs/results
OUT=$R/recommended
runs="${1:?usage: build.sh RUNS_TABLE3 (run directories, or a report directory with windows.csv)}"
"$PCMARL" report "$runs" --out "$OUT/table3/new-runs"
new="$OUT/table3/new-runs/metrics_runs.csv"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
# Table 3: MADDPG from the literal grid (no smoothing, so the same settings), MADDPG-3PC from the
# smoothing study's simplex rows, MADDPG-2PC and -4PC (and 3PC seeds 4-5 of cooperative
# navigation) trained for this page.
mkdir -p "$tmp/table3" "$tmp/table5"
python3 tools/join_metrics.py --experiment table3 --out "$tmp/table3/metrics_runs.csv" \
    --take "$R/table3/metrics_runs.csv|*|MADDPG" \
    --take "$R/smoothing/metrics_runs.csv|simple_spread|3PC simplex ς0.2|MADDPG-3PC" \
    --take "$R/smoothing/scenarios/metrics_runs.csv|*|3PC simplex ς0.2|MADDPG-3PC" \
    --take "$new|*|MADDPG-2PC" \
    --take "$new|*|MADDPG-4PC" \
    --maybe "$new|*|MADDPG-3PC"
"$PCMARL" report "$tmp/table3" --out "$OUT/table3"
# Table 5: MADDPG and wo/ps (no smoothing) from the literal grid, MADDPG-3PC as in Table 3.
python3 tools/join_metrics.py --experiment table5 --out "$tmp/table5/metrics_runs.csv" \
    --take "$R/table5/metrics_runs.csv|*|MADDPG" \
    --take "$R/table5/metrics_runs.csv|*|MADDPG-3PC wo/ps" \
    --take "$R/smoothing/metrics_runs.csv|simple_spread|3PC simplex ς0.2|MADDPG-3PC" \
    --take "$R/smoothing/scenarios/metrics_runs.csv|*|3PC simplex ς0.2|MADDPG-3PC" \
    --maybe "$new|*|MADDPG-3PC"
"$PCMARL" report "$tmp/table5" --out "$OUT/table5"
# Every claim under both readings, side by side.
for t in table3 table5; do
  python3 tools/claims_side_by_side.py "$R/$t/claims.csv" "$OUT/$t/claims.csv" \
      --names "literal (element-wise noise)" "recommended (simplex noise)" > "$tmp/claims_$t.md"
  mv "$tmp/claims_$t.md" "$OUT/claims_$t.md"
done
