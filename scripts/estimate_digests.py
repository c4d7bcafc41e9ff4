"""Digests of the estimates every estimator, the smoother and the expectation maximization
give on simulated arm5, upper-body and full-body recordings.

Two builds whose digests are equal gave bit-identical estimates (means, standard deviations
and the densities the expectation maximization found), so a change meant to keep behaviour
is checked by running this before and after it::

    python scripts/estimate_digests.py > before.txt
    # ... the change, rebuilt ...
    python scripts/estimate_digests.py | diff before.txt -

Each line is ``body estimator mode digest``; the recordings are simulated with fixed seeds,
so the digests depend on the code alone (on one machine and build profile).
"""

from __future__ import annotations

import argparse
import hashlib
import sys

import numpy as np

import limbtrack
from limbtrack.tracking.pipeline import estimate_process_noise

#: The bodies and the free-base setting each is tracked with, and the simulated length [s].
BODIES = (("arm5", False, 6.0), ("upper-body", False, 4.0), ("full-body", True, 3.0))

#: The modes: the causal filter, the whole recording's smoother, two rounds of expectation
#: maximization of the jerk densities before smoothing, and the fixed-lag smoother.
MODES = {
    "filter": {},
    "smooth": {"smooth": True},
    "em": {"smooth": True, "em_iterations": 2},
    "lag": {"lag": 0.2},
}


def digest(*arrays: np.ndarray | None) -> str:
    """The sha256 of the arrays' bytes in order, their shapes included."""
    sha = hashlib.sha256()
    for array in arrays:
        if array is None:
            sha.update(b"none")
            continue
        array = np.ascontiguousarray(array, dtype=np.float64)
        sha.update(repr(array.shape).encode())
        sha.update(array.tobytes())
    return sha.hexdigest()[:16]


def lines(estimators: list[str]) -> list[str]:
    out = []
    for body, free_base, duration in BODIES:
        model = limbtrack.load_model(body)
        recording, _ = limbtrack.simulate(model, "random", duration=duration, seed=11)
        for estimator in estimators:
            for mode, options in MODES.items():
                # The schedule visits every sensor twice, the second time in reverse.
                schedule = None
                if estimator == "schedule":
                    schedule = model.sensor_names + model.sensor_names[::-1]
                params = limbtrack.TrackerParams(free_base=free_base, schedule=schedule,
                                                 **options)
                estimate = limbtrack.track(model, recording, estimator, params)
                arrays = [estimate.mean, estimate.std, estimate.base, estimate.base_std]
                if mode == "em":
                    found = estimate_process_noise(model, recording, estimator, params)
                    arrays.append(np.asarray(found, dtype=np.float64))
                value = digest(*arrays)
                out.append(f"{body} {estimator} {mode} {value}")
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--estimators", default=",".join(limbtrack.ALGORITHMS),
                        help="comma-separated estimators (default: all)")
    args = parser.parse_args(argv)
    for line in lines(args.estimators.split(",")):
        print(line, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
