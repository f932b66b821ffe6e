#!/usr/bin/env bash
# Builds the Python package from source into a virtual environment and runs its tests:
#   python/test.sh
# The environment (target/python-venv) is created on the first run and reused afterwards; the
# Rust build is incremental (cargo's target/ directory of the workspace).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
venv="$root/target/python-venv"
python="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
  "$python" -m venv "$venv"
fi
export PATH="$venv/bin:$PATH"
export PIP_DISABLE_PIP_VERSION_CHECK=1
stamp="$venv/.requirements-test.txt"
if ! cmp -s python/requirements-test.txt "$stamp"; then
  pip install -q -r python/requirements-test.txt
  cp python/requirements-test.txt "$stamp"
fi
# maturin is pinned above, so the build needs no isolated environment of its own.
pip install -q --no-build-isolation --force-reinstall --no-deps ./python
cd "$root"
SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy python -m pytest python/tests -q -p no:cacheprovider "$@"
