"""Soak test: a long simulated recording streamed through one Tracker in chunks.

The readings are made chunk by chunk from the seed paper's motion (eq. 30, periodic, so it
runs on for any length) and the model's noise, so the recording never sits in memory: what
grows, if anything, is the tracker. Reported: peak memory (resident set), whether the
covariance stayed positive definite at every chunk boundary (numpy's Cholesky factor), and
the joint-angle error of the first and the last hour, which should be the same.

    python benchmarks/soak.py                   # 24 h at 100 Hz (8.6 M samples)
    python benchmarks/soak.py --hours 1         # the figures of docs/results.md
"""

from __future__ import annotations

import argparse
import math
import resource
import sys
import time
from dataclasses import dataclass, field

import numpy as np

import limbtrack
from limbtrack.body.spec import model_spec


def paper_motion(t: np.ndarray, gamma: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q, dq, ddq (N, 5) of the seed's eq. 30 at times ``t``, as ``limbtrack simulate``'s
    paper scenario: sums of cosines a cos(w t + phase)."""
    terms = [  # per joint: offset, then (amplitude, frequency / gamma, phase)
        (1.0, [(0.5, 2, 0.0), (-0.5, 4, 0.0)]),
        (0.0, [(1.0, 1, 0.0)]),
        (0.0, []),
        (1.0, [(0.5, 2, 0.0), (0.5, 4, 0.0)]),
        (0.0, [(1.0, 1, math.pi / 2)]),
    ]
    q, dq, ddq = (np.zeros((len(t), len(terms))) for _ in range(3))
    for j, (offset, sinusoids) in enumerate(terms):
        q[:, j] = offset
        for a, k, phase in sinusoids:
            w = k * gamma
            angle = w * t + phase
            q[:, j] += a * np.cos(angle)
            dq[:, j] -= a * w * np.sin(angle)
            ddq[:, j] -= a * w * w * np.cos(angle)
    return q, dq, ddq


@dataclass
class SoakResult:
    samples: int
    seconds: float
    peak_rss_mb: float
    #: Resident set after the first hour (or the first chunk of a shorter soak) [MB].
    early_rss_mb: float
    positive_definite: bool
    #: Chunk boundaries at which the covariance was checked.
    checks: int
    #: RMSE of q per hour of the recording, averaged over the joints [deg].
    hourly_error_deg: list[float] = field(default_factory=list)


def _rss_mb() -> float:
    # ru_maxrss is in kilobytes on Linux.
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def soak(
    hours: float = 24.0, rate_hz: float = 100.0, chunk_s: float = 60.0, seed: int = 0,
    algorithm: str = "s2s1s2", gamma: float = 0.5, progress: bool = False,
) -> SoakResult:
    model = limbtrack.load_model("arm5")
    spec_noise = model_spec(model)["noise"]
    noise = {"gyr": spec_noise["gyr"], "acc": spec_noise["acc"], "mag": spec_noise["mag"]}
    columns = list(model.measurement_columns())
    std = np.array([noise[c.split("_")[1]] for c in columns])
    rng = np.random.default_rng(seed)
    tracker = limbtrack.Tracker(model, algorithm)
    total = int(round(hours * 3600 * rate_hz))
    chunk = max(1, int(round(chunk_s * rate_hz)))
    hour = int(round(3600 * rate_hz))
    squared = np.zeros(math.ceil(total / hour))
    counted = np.zeros_like(squared)
    positive_definite, checks = True, 0
    early_rss = None
    start = time.perf_counter()
    for first in range(0, total, chunk):
        k = np.arange(first, min(first + chunk, total))
        t = k / rate_hz
        q, dq, ddq = paper_motion(t, gamma)
        z = model.measure(q, dq, ddq) + rng.standard_normal((len(t), len(columns))) * std
        mean, _ = tracker.run(t, z)
        error = np.angle(np.exp(1j * (mean[:, :5] - q)))
        np.add.at(squared, k // hour, (error**2).mean(axis=1))
        np.add.at(counted, k // hour, 1)
        try:
            np.linalg.cholesky(tracker.covariance)
        except np.linalg.LinAlgError:
            positive_definite = False
        checks += 1
        if early_rss is None and (k[-1] + 1 >= hour or k[-1] + 1 == total):
            early_rss = _rss_mb()
        if progress:
            print(f"\r{(k[-1] + 1) / total:6.1%}", end="", file=sys.stderr, flush=True)
    if progress:
        print(file=sys.stderr)
    hourly = np.degrees(np.sqrt(squared / np.maximum(counted, 1)))
    return SoakResult(
        samples=total, seconds=time.perf_counter() - start, peak_rss_mb=_rss_mb(),
        early_rss_mb=early_rss or _rss_mb(), positive_definite=positive_definite,
        checks=checks, hourly_error_deg=[float(e) for e in hourly],
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--hours", type=float, default=24.0, help="length (default: 24)")
    parser.add_argument("--rate", type=float, default=100.0, help="sampling rate, Hz")
    parser.add_argument("--chunk", type=float, default=60.0, help="seconds per Tracker.run")
    parser.add_argument("--algorithm", default="s2s1s2")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    result = soak(args.hours, args.rate, args.chunk, args.seed, args.algorithm, progress=True)
    print(f"{result.samples} samples ({args.hours:g} h at {args.rate:g} Hz, {args.algorithm}) "
          f"in {result.seconds:.0f} s ({result.seconds / result.samples * 1e6:.1f} us/sample)")
    print(f"peak resident memory {result.peak_rss_mb:.0f} MB "
          f"(after the first hour {result.early_rss_mb:.0f} MB)")
    print(f"covariance positive definite at all {result.checks} chunk boundaries: "
          f"{'yes' if result.positive_definite else 'NO'}")
    errors = result.hourly_error_deg
    print(f"q RMSE, first hour {errors[0]:.4f} deg, last hour {errors[-1]:.4f} deg "
          f"(hours: {', '.join(f'{e:.4f}' for e in errors)})")
    return 0 if result.positive_definite else 1


if __name__ == "__main__":
    sys.exit(main())
