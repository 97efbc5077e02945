#!/usr/bin/env bash
# The tests, all of them: the Rust suite (`cargo test`: unit, integration, doc tests and
# the external-controller example), then the Python package's pytest suite
# (python/run-tests.sh builds the package into a virtual environment first).
set -euo pipefail
cd "$(dirname "$0")"
cargo test
bash python/run-tests.sh
