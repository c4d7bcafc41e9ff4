"""Online gyroscope-bias states on simulated arm5 recordings with a constant gyroscope bias.

Each run simulates the `paper` scenario (100 Hz) with a random constant bias per sensor (std
``--bias`` rad/s per axis, default 0.02, a typical MEMS offset) and the default sensor noise,
then tracks it with every estimator with and without the bias states (``gyr_bias_walk``). It
prints the mean q RMSE over the joints after the first ``--settle`` seconds, mean +- std over
the runs, in degrees, and the error of the final bias estimate.

    python benchmarks/gyro_bias.py [--runs 5] [--duration 40] [--settle 20] [--walk 1e-4]
"""

from __future__ import annotations

import argparse

import numpy as np

import limbtrack
from limbtrack import _core

ESTIMATORS = ("ukf", "s2s1", "s2s1s2", "s2s1s2-replace")


def true_biases(
    model: _core.Model, recording: limbtrack.Recording, truth: limbtrack.Estimate
) -> np.ndarray:
    """The simulated bias of each gyroscope, (3 b,): what is left of the reading when the
    noise-free rate is taken away, averaged (the noise averages out)."""
    clean = model.measure(truth.q, truth.dq, truth.ddq)
    columns = list(model.measurement_columns())
    gyr = [i for i, c in enumerate(columns) if "_gyr_" in c]
    return np.mean(recording.z[:, gyr] - clean[:, gyr], axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--duration", type=float, default=40.0)
    parser.add_argument("--settle", type=float, default=20.0)
    parser.add_argument("--bias", type=float, default=0.02)
    parser.add_argument("--walk", type=float, default=1e-4, help="the trackers' default")
    args = parser.parse_args()

    model = limbtrack.load_model("arm5")
    variants = [
        ("without bias states", {"gyr_bias_walk": 0.0}),
        (f"gyr_bias_walk={args.walk:g}", {"gyr_bias_walk": args.walk}),
    ]
    with_states = variants[1][0]
    rmse = {(v, e): [] for v, _ in variants for e in ESTIMATORS}
    bias_error = {e: [] for e in ESTIMATORS}
    for seed in range(args.runs):
        recording, truth = limbtrack.simulate(
            model, "paper", duration=args.duration, seed=seed, gyr_bias=args.bias
        )
        late = recording.t - recording.t[0] >= args.settle
        q_cols = slice(0, model.n_joints)
        bias = true_biases(model, recording, truth)
        for label, params in variants:
            for name in ESTIMATORS:
                tracker = _core.Tracker(model, name, params)
                mean, _, estimated = tracker.run(recording.t, recording.z, bias=True)
                if label == with_states:
                    bias_error[name].append(np.max(np.abs(estimated[-1] - bias)))
                err = mean[late, q_cols] - truth.q[late]
                rmse[(label, name)].append(np.degrees(np.mean(np.sqrt(np.mean(err**2, axis=0)))))

    print(
        f"arm5, paper, {args.duration:g} s at 100 Hz, constant gyroscope bias std {args.bias:g} "
        f"rad/s per axis, {args.runs} runs (seeds 0-{args.runs - 1}); mean q RMSE over the "
        f"joints after the first {args.settle:g} s [deg], mean +- std over runs\n"
    )
    print("| | " + " | ".join(ESTIMATORS) + " |")
    print("|---" * (len(ESTIMATORS) + 1) + "|")
    for label, _ in variants:
        cells = [
            f"{np.mean(rmse[(label, e)]):.3f} +- {np.std(rmse[(label, e)]):.3f}" for e in ESTIMATORS
        ]
        print(f"| {label} | " + " | ".join(cells) + " |")
    cells = [f"{1e3 * np.max(bias_error[e]):.2f}" for e in ESTIMATORS]
    print("| largest final bias error [mrad/s] | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
