#!/usr/bin/env bash
# Instructions per sample of the backward pass of the whole-recording smoother against the
# forward pass, counted by callgrind as in instructions.sh (the difference between a 10 s and
# a 5 s run, 500 samples): the filter alone, the smoother with every moment kept, and the
# smoother with its moments in checkpointed segments of 100 samples (every segment but the
# last recomputed in the backward pass), and fixed lags of 0.1 and 0.5 s (each sample's whole
# cost). arm5, the seed's model (no bias states).
#     bash benchmarks/smoothing_cost.sh [ukf s2s1 ...]
set -euo pipefail
cd "$(dirname "$0")/.."
cargo build --quiet --profile profiling --example profile_step
binary=target/profiling/examples/profile_step
count() {
  valgrind --tool=callgrind --callgrind-out-file=/dev/null "$binary" "$@" 2>&1 \
    | awk '/Collected/ {print $4}'
}
per_sample() {
  local short long
  short=$(count "$1" 5 ${2:-})
  long=$(count "$1" 10 ${2:-})
  echo $(( (long - short) / 500 ))
}
for name in "${@:-ukf s2s1 s2s1s2}"; do
  for estimator in $name; do
    forward=$(per_sample "$estimator")
    kept=$(per_sample "$estimator" 1000000)
    checkpointed=$(per_sample "$estimator" 100)
    short=$(per_sample "$estimator" lag:0.1)
    long=$(per_sample "$estimator" lag:0.5)
    awk -v e="$estimator" -v f="$forward" -v k="$kept" -v c="$checkpointed" -v s="$short" -v l="$long" 'BEGIN {
      printf "%s: forward %d, backward %d (%.2fx), backward checkpointed %d (%.2fx), lag 0.1 s %d (%.2fx), lag 0.5 s %d (%.2fx) instructions/sample\n",
        e, f, k - f, (k - f) / f, c - f, (c - f) / f, s, s / f, l, l / f }'
  done
done
