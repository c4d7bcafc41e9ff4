"""Pauses in the time stamps and dropouts of a sensor, on simulated arm5 recordings.

A pause: every time stamp after row 1000 moved on by 1 s or 5 s (the motion itself goes on
from where it was). A dropout: every forearm column empty for 2 s (8 s to 10 s), tracked with
``missing="skip"``. For each estimator (defaults otherwise), over seeds, the table gives the q
RMSE [deg] over the 5 s before the event and from 2 s after it, for the dropout the share of
the dropout's samples whose error 3 reported standard deviations cover, and how many
re-acquisitions the tracker reported.

    python benchmarks/dropouts.py [--seeds 1,2,3]
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np

import limbtrack
from limbtrack.io.recording import Recording
from limbtrack.tracking.pipeline import ReacquisitionWarning

ESTIMATORS = ("ukf", "s2s1", "s2s1s2", "s2s1s2-replace")


def wrapped_error(est: limbtrack.Estimate, truth: limbtrack.Estimate) -> np.ndarray:
    return np.abs((est.q - truth.q + np.pi) % (2 * np.pi) - np.pi)


def rmse_deg(error: np.ndarray, rows: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(error[rows] ** 2))))


def run(model, recording: Recording, name: str, params: dict) -> tuple[limbtrack.Estimate, int]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ReacquisitionWarning)
        est = limbtrack.track(model, recording, name, params)
    return est, sum(issubclass(w.category, ReacquisitionWarning) for w in caught)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="1,2,3")
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    model = limbtrack.load_model("arm5")
    rows: dict[tuple[str, str], list[tuple[float, ...]]] = {}
    for seed in seeds:
        rec, truth = limbtrack.simulate(model, "paper", duration=20.0, seed=seed)
        t = rec.t
        for pause in (1.0, 5.0):
            shifted = t.copy()
            shifted[1000:] += pause
            paused = Recording(shifted, rec.z, list(rec.columns), f"pause {pause:g} s")
            before = np.arange(500, 1000)
            after = np.arange(1200, len(t))
            for name in ESTIMATORS:
                est, count = run(model, paused, name, {})
                error = wrapped_error(est, truth)
                rows.setdefault((f"pause {pause:g} s", name), []).append(
                    (rmse_deg(error, before), rmse_deg(error, after), np.nan, count))
        forearm = [i for i, c in enumerate(rec.columns) if c.startswith("forearm_")]
        dropout = (t >= 8.0) & (t < 10.0)
        z = rec.z.copy()
        z[np.ix_(dropout, forearm)] = np.nan
        dropped = Recording(t, z, list(rec.columns), "forearm dropout")
        before = (t >= 3.0) & (t < 8.0)
        after = t >= 12.0
        for name in ESTIMATORS:
            est, count = run(model, dropped, name, {"missing": "skip"})
            error = wrapped_error(est, truth)
            covered = float(np.mean(error[dropout] <= 3 * est.std[dropout, :5]))
            rows.setdefault(("forearm dropout 2 s", name), []).append(
                (rmse_deg(error, before), rmse_deg(error, after), covered, count))
    print(f"seeds {args.seeds}; q RMSE [deg] before and from 2 s after the event; "
          "3-std coverage during a dropout; re-acquisitions reported per run\n")
    print("| event | estimator | before | after | covered | re-acquisitions |")
    print("|---|---|---|---|---|---|")
    for (event, name), values in rows.items():
        b, a, c, n = np.mean(np.array(values, dtype=float), axis=0)
        covered = "" if np.isnan(c) else f"{100 * c:.1f} %"
        print(f"| {event} | {name} | {b:.3f} | {a:.3f} | {covered} | {n:g} |")


if __name__ == "__main__":
    main()
