#!/usr/bin/env bash
# Builds docs/results/recommended/table4 from the MADDPG-3PC runs of
# experiments/recommended/table4.toml trained so far and the literal Table 4's MADDPG runs (no
# smoothing, so the same settings):
#   docs/results/recommended/build_table4.sh RUNS
# RUNS: run directories of experiments/recommended/table4.toml, or a report directory with
# windows.csv (table4/new-runs, beside new run directories, adds seeds to it). The runs' own
# report goes to table4/new-runs.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../../.."
PCMARL="${PCMARL:-target/release/pcmarl}"
R=docs/results
OUT=$R/recommended/table4
runs="${1:?usage: build_table4.sh RUNS (run directories, or a report directory with windows.csv)}"
"$PCMARL" report "$runs" --out "$OUT/new-runs"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
python3 tools/join_metrics.py --experiment table4 --out "$tmp/metrics_runs.csv" \
    --take "$R/table4/metrics_runs.csv|*|MADDPG" \
    --take "$OUT/new-runs/metrics_runs.csv|*|MADDPG-3PC"
"$PCMARL" report "$tmp" --out "$OUT"
python3 tools/claims_side_by_side.py "$R/table4/claims.csv" "$OUT/claims.csv" \
    --names "literal (element-wise noise)" "recommended (simplex noise)" > "$tmp/claims_table4.md"
mv "$tmp/claims_table4.md" "$R/recommended/claims_table4.md"
