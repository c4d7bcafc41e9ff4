"""A whole body tracked: the UKF against the leaf-to-root sweep on `full-body`.

Simulates the `random` scenario (0.5 Hz bandwidth, 100 Hz) on a body carried about on its free
base as `limbtrack simulate` does by default (0.2 m peak, below 0.8 Hz), for several seeds,
tracks it with each estimator at its defaults (gyroscope-bias states on, the start posture
fitted to the first 0.1 s), and prints a Markdown table: microseconds per sample of
`Tracker.run` (best of the repeats), and the mean q RMSE over all joints after the first 5 s,
with their ratios to the UKF's; then each run's three worst joints with their reported std.

    python benchmarks/bodies.py [--model full-body] [--duration 30] [--seeds 1,2,3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from machine import describe, load

import limbtrack
from limbtrack import _core

ESTIMATORS = ("ukf", "s2s1", "s2s1s2")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="full-body")
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--after", type=float, default=5.0, help="RMSE from this time, s")
    args = parser.parse_args()
    model = limbtrack.load_model(args.model)
    n = model.n_joints
    print(f"{describe()}; {load()}")
    print(f"{args.model}: {n} joints, {len(model.sensor_names)} sensors; random scenario, "
          f"{args.duration:g} s at 100 Hz, seeds {args.seeds}, best of {args.repeats}\n")
    us = {name: [] for name in ESTIMATORS}
    rmse = {name: [] for name in ESTIMATORS}
    worst: dict[str, list[str]] = {name: [] for name in ESTIMATORS}
    for seed in (int(s) for s in args.seeds.split(",")):
        t, z, truth = _core.simulate(model, "random", args.duration, 100.0, seed,
                                     {"base_motion": [0.2, 0.8]})
        late = t >= args.after
        for name in ESTIMATORS:
            best = np.inf
            for _ in range(args.repeats):
                tracker = _core.Tracker(model, name, None)
                start = time.perf_counter()
                mean, std = tracker.run(t, z)
                best = min(best, time.perf_counter() - start)
            us[name].append(1e6 * best / len(t))
            error = np.angle(np.exp(1j * (mean[late, :n] - truth[late, :n])))
            rmse[name].append(float(np.degrees(np.sqrt(np.mean(error**2)))))
            per_joint = np.degrees(np.sqrt(np.mean(error**2, axis=0)))
            spread = np.degrees(np.mean(std[late, :n], axis=0))
            worst[name].append(", ".join(
                f"{model.joint_names[j]} {per_joint[j]:.2f} (std {spread[j]:.2f})"
                for j in np.argsort(-per_joint)[:3]))
    print("| estimator | us/sample | / ukf | mean q RMSE after "
          f"{args.after:g} s [deg], per seed | mean | / ukf |")
    print("|---|---|---|---|---|---|")
    base_us, base_rmse = np.mean(us["ukf"]), np.mean(rmse["ukf"])
    for name in ESTIMATORS:
        cost, error = np.mean(us[name]), np.mean(rmse[name])
        print(f"| {name} | {cost:.0f} | {cost / base_us:.2f} | "
              f"{', '.join(f'{v:.2f}' for v in rmse[name])} | {error:.2f} | "
              f"{error / base_rmse:.2f} |")
    print("\nThe three joints with the largest q RMSE after "
          f"{args.after:g} s [deg], with their mean reported std, per seed:\n")
    for name in ESTIMATORS:
        for seed, joints in zip(args.seeds.split(","), worst[name], strict=True):
            print(f"- {name}, seed {seed}: {joints}")
    print(f"\nAt the end: {load()}")


if __name__ == "__main__":
    main()
