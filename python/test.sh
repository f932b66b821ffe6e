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
# mpe2 1.2.0 beside the pinned 1.1.1, on a path of its own, for the tests of 1.2's names.
mpe2_12="$venv/mpe2-1.2.0"
if [ ! -f "$mpe2_12/mpe2/__init__.py" ]; then
  pip install -q --no-deps --target "$mpe2_12" mpe2==1.2.0
fi
export MPE2_1_2_PATH="$mpe2_12"
# The command-line program, for the test that trains the same run from Python and with it.
cargo build -q -p pcmarl --bin pcmarl
export PCMARL_BIN="$root/target/debug/pcmarl"
# The wheel (abi3: one file for CPython >= 3.9 on Linux x86-64), with maturin's progress.
wheels="$root/target/wheels"
rm -f "$wheels"/pcmarl-*.whl
(cd python && maturin build --release --out "$wheels")
wheel=$(ls "$wheels"/pcmarl-*-cp39-abi3-*.whl)
pip install -q --force-reinstall --no-deps "$wheel"
cd "$root"
SDL_VIDEODRIVER=dummy SDL_AUDIODRIVER=dummy python -m pytest python/tests -q -p no:cacheprovider "$@"
# The same wheel in a fresh environment with no Rust toolchain on PATH: it installs from the
# file alone (its dependencies from the package index) and passes the smoke test.
if [ "$#" -eq 0 ]; then
  fresh="$root/target/wheel-venv"
  rm -rf "$fresh"
  "$python" -m venv "$fresh"
  clean_path="$fresh/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
  if PATH="$clean_path" command -v cargo >/dev/null; then
    echo "python/test.sh: cargo is on the system PATH ($(PATH="$clean_path" command -v cargo)); the wheel test needs a PATH without it" >&2
    exit 1
  fi
  PATH="$clean_path" "$fresh/bin/pip" install -q "$wheel"
  (cd "$fresh" && SDL_VIDEODRIVER=dummy PATH="$clean_path" "$fresh/bin/python" "$root/python/smoke/check_wheel.py")
fi
