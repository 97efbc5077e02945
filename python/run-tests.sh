#!/usr/bin/env bash
# Builds the Python package and runs its tests, from the repository root:
#   bash python/run-tests.sh
# Creates a virtual environment (default target/py-venv, override with STICKSLIP_VENV),
# installs maturin, numpy, pytest, gymnasium and fmpy into it from the package registry,
# builds and installs the package with `pip install ./python` (maturin backend, the
# workspace's target/ so the Rust library is not rebuilt), and runs pytest. Exits
# non-zero on any failure.
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."

venv="${STICKSLIP_VENV:-target/py-venv}"
case "$venv" in /*) ;; *) venv="$PWD/$venv" ;; esac
py="${PYTHON:-python3}"
if [ ! -x "$venv/bin/python" ]; then
    echo "python/run-tests.sh: creating $venv"
    "$py" -m venv "$venv"
fi
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check "maturin>=1.5,<2" numpy pytest gymnasium fmpy

# maturin (the build backend) runs the venv's maturin binary from PATH.
export PATH="$venv/bin:$PATH"

# The tests compare against the release CLI.
cargo build --release --quiet --bin stickslip
# ... and the FMU's shared library (python/tests/test_fmu.py packs it with `stickslip fmu`).
cargo build --release --quiet -p stickslip-fmu
# --no-build-isolation: build with the maturin installed above (no second download).
"$venv/bin/python" -m pip install --quiet --disable-pip-version-check --no-build-isolation --force-reinstall --no-deps ./python

exec "$venv/bin/python" -m pytest python/tests -q -p no:cacheprovider "$@"
