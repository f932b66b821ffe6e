#!/usr/bin/env bash
# The project's test command: the documentation's links, every Rust test of the workspace (the
# local Slurm test included), then the Python package's tests in their own virtual environment
# (python/test.sh).
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
python3 tools/check_links.py
cargo test --workspace
python/test.sh
