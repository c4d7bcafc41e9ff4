#!/usr/bin/env bash
# Instructions per sample of one estimator step, counted by callgrind: the difference between a
# 10 s and a 5 s run (500 samples), so the one-off costs (start-up, initial posture) cancel.
# Repeatable on a loaded machine, unlike timings.   bash benchmarks/instructions.sh [ukf s2s1 ...]
# `schedule:forearm` (sensor names, comma-separated) costs the messages of those sensors alone;
# `LIMBTRACK_MODEL=full-body bash benchmarks/instructions.sh ukf s2s1` counts another built-in
# model on its carried `random` scenario; `LIMBTRACK_BIAS=1` adds the default gyroscope-bias states.
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --quiet --profile profiling --example profile_step
binary=target/profiling/examples/profile_step
count() {
  valgrind --tool=callgrind --callgrind-out-file=/dev/null "$binary" "$1" "$2" 2>&1 \
    | awk '/Collected/ {print $4}'
}
for name in "${@:-ukf s2s1 s2s1s2 s2s1s2-replace}"; do
  for estimator in $name; do
    short=$(count "$estimator" 5)
    long=$(count "$estimator" 10)
    echo "$estimator: $(( (long - short) / 500 )) instructions/sample"
  done
done
