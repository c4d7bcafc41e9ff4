"""Accuracy and speed of the estimators on simulated arm5 recordings.

Runs every estimator on the `paper` scenario (seed eq. 30, gamma 0.5 rad/s, 100 Hz, 60 s) with
MPU9150-like noise (gyr 0.01 rad/s, acc 0.05 m/s^2, mag 0.01), over several seeds, and prints
Markdown tables: RMSE of q, dq, ddq averaged over the joints and runs (whole recording, the
state initialized from the first 0.1 s), per-joint q RMSE, and microseconds per sample of the
batch call and of the streaming call (one `Tracker.step` per sample) from Python.

    python benchmarks/estimators.py [--runs 10] [--duration 60] [--magnetometer heading]
"""

from __future__ import annotations

import argparse
import platform
import time

import numpy as np

import limbtrack
from limbtrack import _core

ESTIMATORS = ("ukf", "s2s1", "s2s1s2", "s2s1s2-replace")
#: The seed's model, which the tables here measure: no gyroscope-bias states (the trackers'
#: default has them; `speed.py` times that too).
SEED_MODEL = {"gyr_bias_walk": 0.0}


def batch_us(model: _core.Model, name: str, t: np.ndarray, z: np.ndarray, repeats: int,
             params: dict | None = None) -> tuple[float, np.ndarray]:
    """Best microseconds per sample of `Tracker.run` over `repeats` runs, and its estimate;
    `params` go on top of the seed's model."""
    return interleaved_us(model, (name,), t, z, repeats, params)[name]


def interleaved_us(model: _core.Model, names: tuple[str, ...], t: np.ndarray, z: np.ndarray,
                   repeats: int, params: dict | None = None) -> dict[str, tuple[float, np.ndarray]]:
    """`batch_us` of each of `names`, its rounds interleaved: each round runs every estimator
    once, so that a change in the machine's speed falls on all of them alike and their
    ratios compare within the run."""
    best = {name: np.inf for name in names}
    means: dict[str, np.ndarray] = {}
    for _ in range(repeats):
        for name in names:
            tracker = _core.Tracker(model, name, {**SEED_MODEL, **(params or {})})
            start = time.perf_counter()
            means[name], _ = tracker.run(t, z)
            best[name] = min(best[name], time.perf_counter() - start)
    return {name: (1e6 * best[name] / len(t), means[name]) for name in names}


def streaming_us(model: _core.Model, name: str, t: np.ndarray, z: np.ndarray,
                 params: dict | None = None) -> float:
    """Microseconds per sample of `Tracker.step`, one Python call per sample; `params` go on
    top of the seed's model."""
    tracker = _core.Tracker(model, name, {**SEED_MODEL, **(params or {})})
    rows = list(z)
    start = time.perf_counter()
    for tk, zk in zip(t.tolist(), rows, strict=True):
        tracker.step(tk, zk)
    return 1e6 * (time.perf_counter() - start) / len(t)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--magnetometer", choices=("vector", "heading"), default="vector",
                        help="how the magnetometers are read")
    args = parser.parse_args()
    settings = {**SEED_MODEL, "magnetometer": args.magnetometer}

    model = limbtrack.load_model("arm5")
    n = model.n_joints
    rmse = {name: [] for name in ESTIMATORS}
    seconds = {name: 0.0 for name in ESTIMATORS}
    samples = 0
    for seed in range(args.runs):
        t, z, truth = _core.simulate(model, args.scenario, args.duration, 100.0, seed)
        samples += len(t)
        for name in ESTIMATORS:
            tracker = _core.Tracker(model, name, settings)
            start = time.perf_counter()
            mean, _ = tracker.run(t, z)
            seconds[name] += time.perf_counter() - start
            rmse[name].append(np.sqrt(np.mean((mean - truth) ** 2, axis=0)))

    print(f"{args.runs} runs x {args.duration:g} s, scenario {args.scenario}, "
          f"magnetometers as {args.magnetometer}s, "
          f"{platform.processor() or platform.machine()}, Python {platform.python_version()}\n")
    print("| | " + " | ".join(ESTIMATORS) + " |")
    print("|---|" + "---|" * len(ESTIMATORS))
    for d, label in enumerate(("q [rad]", "dq [rad/s]", "ddq [rad/s^2]")):
        cells = []
        for name in ESTIMATORS:
            per_run = np.array([r[d * n:(d + 1) * n].mean() for r in rmse[name]])
            spread = per_run.std(ddof=1) if len(per_run) > 1 else 0.0
            cells.append(f"{per_run.mean():.5f} +- {spread:.5f}")
        print(f"| {label} | " + " | ".join(cells) + " |")
    batch = [f"{1e6 * seconds[name] / samples:.1f}" for name in ESTIMATORS]
    streaming = [f"{streaming_us(model, name, t, z, settings):.1f}" for name in ESTIMATORS]
    print("| us/sample, batch | " + " | ".join(batch) + " |")
    print("| us/sample, streaming | " + " | ".join(streaming) + " |")
    print("\nPer-joint q RMSE [deg], mean over runs:\n")
    print("| joint | " + " | ".join(ESTIMATORS) + " |")
    print("|---|" + "---|" * len(ESTIMATORS))
    for j, joint in enumerate(model.joint_names):
        cells = [f"{np.degrees(np.mean([r[j] for r in rmse[name]])):.3f}" for name in ESTIMATORS]
        print(f"| {joint} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
