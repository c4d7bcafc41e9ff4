#!/usr/bin/env bash
# The whole test suite from a fresh checkout: installs the package into .venv, its Rust
# extension built in the ci profile, then runs the Rust tests and the Python tests.
set -euo pipefail
cd "$(dirname "$0")/.."
# The Rust tests' build needs nothing from Python, so it runs beside the installs below;
# maturin develop's own build then waits for cargo's lock on target/ci and finds the core and
# its dependencies built. Its output waits too: the cargo test below shows its warnings and
# any error again.
cargo test --profile ci -p limbtrack-core --no-run > /dev/null 2>&1 &
rust_build=$!
trap 'kill "$rust_build" 2> /dev/null || true' EXIT
python3 -m venv .venv
. .venv/bin/activate
python -m pip install --quiet --upgrade pip maturin
# The extension and the Rust tests share one build of the core and its dependencies (the
# ci profile: opt-level 2, debug assertions on, no link-time optimization); the release
# wheel of `pip install .` would build them all once more.
maturin develop --quiet --profile ci --extras test > /dev/null
wait "$rust_build" || true
trap - EXIT
cargo test --profile ci -p limbtrack-core
# Many tests wait on child processes and streams rather than compute; a worker a core (-n
# auto) computes while another waits.
python -m pytest -q -n auto tests
