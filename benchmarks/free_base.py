"""arm5 on a carried base: the shoulder's tilt against the base's acceleration.

Each seed simulates arm5 for 20 s with its base translating by some 0.3 m (up to 1.2 Hz), and
tracks it with each estimator on a free base and on a fixed one; the table gives the q RMSE
after 5 s averaged over the five joints [deg], mean, median and worst over the seeds.

    python benchmarks/free_base.py [--seeds 10-19] [--scenarios paper,random]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

import limbtrack

ESTIMATORS = ("ukf", "s2s1", "s2s1s2")


def seeds(text: str) -> list[int]:
    first, _, last = text.partition("-")
    return list(range(int(first), int(last or first) + 1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=seeds, default=seeds("10-19"), metavar="A-B")
    parser.add_argument("--scenarios", default="paper,random")
    args = parser.parse_args()
    model = limbtrack.load_model("arm5")
    print("| scenario | estimator | base | mean | median | worst |\n|---|---|---|---|---|---|")
    for scenario in args.scenarios.split(","):
        errors: dict[tuple[str, bool], list[float]] = {}
        for seed in args.seeds:
            rec, truth = limbtrack.simulate(model, scenario, duration=20.0, seed=seed,
                                            base_motion=[0.3, 1.2])
            for name in ESTIMATORS:
                for free in (True, False):
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        est = limbtrack.track(model, rec, name, {"free_base": free})
                    rmse = limbtrack.evaluate(est, truth, skip=5.0).rmse_deg.mean()
                    errors.setdefault((name, free), []).append(float(rmse))
        for (name, free), values in errors.items():
            print(f"| {scenario} | {name} | {'free' if free else 'fixed'} | {np.mean(values):.2f} "
                  f"| {np.median(values):.2f} | {np.max(values):.2f} |")


if __name__ == "__main__":
    main()
