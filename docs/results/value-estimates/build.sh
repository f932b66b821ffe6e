#!/usr/bin/env bash
# Builds docs/results/value-estimates from the runs of experiments/value_estimates.toml:
#   docs/results/value-estimates/build.sh RUNS
# RUNS: their run directories. The report goes to value-estimates/report; each run's small logs
# (config.toml, summary.json, values.csv, rounds.csv) are kept in value-estimates/runs, so the
# numbers can be checked without the run directories (episodes.csv and the checkpoints are not
# kept: the report's windows.csv has the training returns' windows).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/../../.."
PCMARL="${PCMARL:-target/release/pcmarl}"
OUT=docs/results/value-estimates
runs="${1:?usage: build.sh RUNS (the run directories of experiments/value_estimates.toml)}"
"$PCMARL" report "$runs" --out "$OUT/report"
for dir in "$runs"/*/; do
    name=$(basename "$dir")
    [ -f "$dir/values.csv" ] && [ -f "$dir/summary.json" ] || continue
    mkdir -p "$OUT/runs/$name"
    cp "$dir"/{config.toml,summary.json,values.csv,rounds.csv} "$OUT/runs/$name/"
done
