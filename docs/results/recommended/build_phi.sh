#!/usr/bin/env bash
# Builds docs/results/recommended/phi from the runs of experiments/recommended/phi.toml trained
# so far and the smoothing study's rows it shares (see README.md beside this file):
#   docs/results/recommended/build_phi.sh RUNS_PHI
# RUNS_PHI: the run directories of phi.toml (or a report directory with windows.csv); their own
# report goes to phi/new-runs (with windows.csv, so later seeds can be added without them).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../../.."
PCMARL="${PCMARL:-target/release/pcmarl}"
R=docs/results
OUT=$R/recommended/phi
runs="${1:?usage: build_phi.sh RUNS_PHI (run directories, or a report directory with windows.csv)}"
"$PCMARL" report "$runs" --out "$OUT/new-runs"
new="$OUT/new-runs/metrics_runs.csv"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/phi"
# φ 0.5 with the per-critic loss is the smoothing study's `simplex` row (stage 3: the same keys).
python3 tools/join_metrics.py --experiment recommended_phi --out "$tmp/phi/metrics_runs.csv" \
    --take "$R/smoothing/scenarios/metrics_runs.csv|*|3PC simplex ς0.2|3PC simplex φ0.5" \
    --take "$new|*|3PC simplex φ1" \
    --take "$new|*|3PC simplex summed loss φ0.5" \
    --take "$new|*|3PC simplex summed loss φ1"
"$PCMARL" report "$tmp/phi" --out "$OUT"
