"""Offline and fixed-lag smoothing on simulated arm5 recordings: accuracy, consistency, cost.

For each scenario (paper, functional, random) and estimator (ukf, s2s1, s2s1s2), over the same
seeds: the q RMSE after the first 5 s of the filter and of the smoother of the whole recording,
the ratio of the two (mean of the per-run ratios), and the smoothed covariance's NEES against
its chi-square band (the synthetic experiment's statistics, `limbtrack.experiment`), and the
NEES of q, dq and ddq apart; and the q RMSE against the lag of a fixed-lag smoother. The seed's
model (no bias states), 100 Hz, the model's noise, as the synthetic experiment. What the
backward pass costs: smoothing_cost.sh.

    python benchmarks/smoothing.py [--runs 10] [--duration 60] [--jobs 2] [--seed 0] [--em]

`--em` adds the smoother with each joint's jerk density first estimated from the recording
(`em_iterations`, the experiment's `-smoothed-em` estimators).
"""

from __future__ import annotations

import argparse
import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np

import limbtrack
from limbtrack._core import Tracker
from limbtrack.experiment import conditions, statistics
from limbtrack.experiment.runs import run_synthetic

ESTIMATORS = ("ukf", "s2s1", "s2s1s2")
SCENARIOS = ("paper", "functional", "random")
LAGS = (0.0, 0.05, 0.1, 0.25, 0.5)
SKIP = 5.0
SEED_MODEL = {"gyr_bias_walk": 0.0}


def accuracy(runs: int, duration: float, jobs: int | None, seed: int, em: bool) -> None:
    print("\n## Smoothed against filtered: q RMSE after the first 5 s [deg]\n")
    em_header = (" smoothed, jerk estimated | / filtered | its NEES, state | its NEES, q |"
                 if em else "")
    print("| scenario | estimator | filtered | smoothed | smoothed / filtered | "
          "smoothed NEES, state (band) | smoothed NEES, q (band) | filtered NEES, state |"
          + em_header)
    print("|---|---|---|---|---|---|---|---|" + ("---|---|---|---|" if em else ""))
    for scenario in SCENARIOS:
        result = run_synthetic(
            conditions.Condition(scenario=scenario, duration=duration), runs=runs, seed=seed,
            estimators=conditions.smoothed(ESTIMATORS, em), skip=SKIP, jobs=jobs,
        )
        n = len(result.joints)
        bands = statistics.nees_band(3 * n, runs), statistics.nees_band(n, runs)
        for e in ESTIMATORS:
            filtered = result.joint_mean_rmse(e)[:, 0]
            smoothed = result.joint_mean_rmse(e + conditions.SMOOTHED)[:, 0]
            ratio = statistics.spread(smoothed / filtered)
            cells = []
            for (low, high), q_only in zip(bands, (False, True), strict=True):
                value = float(np.mean(result.run_averaged_nees(e + conditions.SMOOTHED, q_only)))
                verdict = "inside" if low <= value <= high else "outside"
                cells.append(f"{value:.2f} ({verdict} [{low:.2f}, {high:.2f}])")
            filtered_nees = float(np.mean(result.run_averaged_nees(e)))
            em_cells = ""
            if em:
                tuned = result.joint_mean_rmse(e + conditions.SMOOTHED_EM)[:, 0]
                tuned_ratio = statistics.spread(tuned / filtered)
                em_nees = [
                    float(np.mean(result.run_averaged_nees(e + conditions.SMOOTHED_EM, q_only)))
                    for q_only in (False, True)
                ]
                em_cells = (f" {math.degrees(tuned.mean()):.4f} | {tuned_ratio.mean:.3f} "
                            f"[{tuned_ratio.low:.3f}, {tuned_ratio.high:.3f}] | "
                            f"{em_nees[0]:.2f} | {em_nees[1]:.2f} |")
            print(f"| {scenario} | {e} | {math.degrees(filtered.mean()):.4f} | "
                  f"{math.degrees(smoothed.mean()):.4f} | {ratio.mean:.3f} "
                  f"[{ratio.low:.3f}, {ratio.high:.3f}] | {cells[0]} | {cells[1]} | "
                  f"{filtered_nees:.2f} |{em_cells}", flush=True)
    print(f"\n{runs} runs per cell (seeds {seed}-{seed + runs - 1}), {duration:g} s each; the "
          "ratio's interval is the 95 % confidence interval of the mean of the per-run ratios."
          + (f" Jerk estimated: {conditions.EM_ROUNDS} rounds of expectation maximization "
             "(em_iterations)." if em else ""))


def nees_by_quantity(runs: int, duration: float) -> None:
    """Where the smoothed state's NEES falls short: the mean NEES of q, dq and ddq apart."""
    model = limbtrack.load_model("arm5")
    print("\n## NEES of q, dq and ddq apart (ukf, paper; 5 dof each, after the first 5 s)\n")
    print("| | q | dq | ddq | state (15 dof) |")
    print("|---|---|---|---|---|")
    blocks = (slice(0, 5), slice(5, 10), slice(10, 15), slice(0, 15))
    for label, params in (("filtered", {}), ("smoothed", {"smooth": True})):
        values = []
        for seed in range(runs):
            recording, truth = limbtrack.simulate(model, "paper", duration=duration, seed=seed)
            tracker = Tracker(model, "ukf", {**SEED_MODEL, **params})
            out = tracker.run(recording.t, recording.z, covariance=True)
            mean, _, cov = tracker.finish(covariance=True) if params else out
            keep = recording.t >= recording.t[0] + SKIP
            error = mean[keep] - truth.mean[keep]
            error[:, :5] = statistics.wrap_angle(error[:, :5])
            values.append([np.mean(statistics.nees(error[:, b], cov[keep][:, b, b]))
                           for b in blocks])
        print(f"| {label} | " + " | ".join(f"{v:.2f}" for v in np.mean(values, axis=0)) + " |")
    print(f"\nMean over {runs} runs (seeds 0-{runs - 1}) and the samples kept; a consistent "
          "estimate has 5 and 15.")


def lagged_rmse(model: limbtrack.Model, scenario: str, seed: int, duration: float,
                estimator: str, lag: float | None) -> float:
    """q RMSE [deg] after the first 5 s with a lag (None: the whole recording), each joint's
    averaged over the joints as in the synthetic experiment's tables."""
    recording, truth = limbtrack.simulate(model, scenario, duration=duration, seed=seed)
    params = {**SEED_MODEL, **({"smooth": True} if lag is None else {"lag": lag})}
    estimate = limbtrack.track(model, recording, estimator, params, check=False)
    keep = estimate.t >= estimate.t[0] + SKIP
    error = statistics.wrap_angle(estimate.mean[keep, :5] - truth.mean[keep, :5])
    return math.degrees(float(np.mean(np.sqrt(np.mean(error**2, axis=0)))))


def lag_table(runs: int, duration: float, jobs: int | None) -> None:
    model = limbtrack.load_model("arm5")
    print("\n## Fixed lag: q RMSE after the first 5 s [deg] against the lag\n")
    lags: list[float | None] = [*LAGS, None]
    print("| scenario | estimator | " + " | ".join(
        "whole recording" if lag is None else f"lag {lag:g} s" for lag in lags) + " |")
    print("|---|---|" + "---|" * len(lags))
    with ThreadPoolExecutor(jobs) as pool:
        for scenario in SCENARIOS:
            for e in ESTIMATORS:
                futures = [[pool.submit(lagged_rmse, model, scenario, seed, duration, e, lag)
                            for seed in range(runs)] for lag in lags]
                means = [np.mean([f.result() for f in row]) for row in futures]
                print(f"| {scenario} | {e} | " + " | ".join(f"{m:.4f}" for m in means) + " |",
                      flush=True)
    print(f"\nMean over {runs} runs (seeds 0-{runs - 1}), {duration:g} s each; lag 0 is the "
          "filter.")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--jobs", type=int, help="runs at once (default: one per core)")
    parser.add_argument("--only", choices=["accuracy", "nees", "lag"],
                        help="one table (default: all)")
    parser.add_argument("--seed", type=int, default=0,
                        help="first seed of the accuracy table's runs (default 0)")
    parser.add_argument("--em", action="store_true",
                        help="the accuracy table adds the smoother with the jerk densities "
                        "estimated (six smoothings a run)")
    args = parser.parse_args()
    print(f"# Smoothing, limbtrack {limbtrack.__version__}")
    if args.only in (None, "accuracy"):
        accuracy(args.runs, args.duration, args.jobs, args.seed, args.em)
    if args.only in (None, "nees"):
        nees_by_quantity(args.runs, args.duration)
    if args.only in (None, "lag"):
        lag_table(args.runs, args.duration, args.jobs)


if __name__ == "__main__":
    main()
