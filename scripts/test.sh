#!/usr/bin/env bash
# The whole test suite from a fresh checkout: builds and installs the package into .venv
# (Rust extension included), then runs the Rust tests and the Python tests.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m venv .venv
. .venv/bin/activate
python -m pip install --quiet --upgrade pip
python -m pip install --quiet '.[test]'
# The test profile (opt-level 2, debug assertions on, no link-time optimization) builds in
# about two thirds of the release profile's time and runs the same tests within seconds.
cargo test -p limbtrack-core
python -m pytest -q tests
