"""Sensor rotations calibrated from the recording's own motion (`limbtrack calibrate model`).

Every sensor's mounting turned by DEG about a random axis, 60 s, noisy, per seed:

- chain9 (`benchmarks/models/chain9.toml`: hand-held root, spherical joint, three hinges
  between sensors' segments), random motion, 40 Hz: the hinge stage;
- arm5, random motion, 100 Hz: EM (no hinge lies between two sensors' segments);
- arm5, functional motion with the first 0.9 s held at the relaxed posture, given as the
  pose: single-joint movements show nothing, the pose sets each sensor's tilt.

Each sensor's error of what the motion shows (for one open turn, where the open axis lies
in the sensor's frame; for none, the whole rotation) against its reported std, the
calibration's time, and every joint's q RMSE after 5 s and the spread of its error about
its mean [deg] with the nominal, the calibrated and the true model (UKF, defaults).

    python benchmarks/calibration.py [--deg 10] [--seeds 1,2,3]
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from pathlib import Path

import numpy as np

import limbtrack
from limbtrack.body.orientation import quat_to_matrix
from limbtrack.calibration.model import calibrate_model

CHAIN9 = Path(__file__).parent / "models" / "chain9.toml"
CASES = (("chain9", "random", False), ("arm5", "random", False), ("arm5", "functional", True))


def shown_error(change, got: np.ndarray, true: np.ndarray) -> float | None:
    """Degrees between what the motion shows of the calibrated and the true rotation."""
    axes = [p.strip(" [],") for p in change.open.split("the turn about ")[1:]]
    if change.std_deg is None or len(axes) > 1:
        return None
    if not axes:
        return math.degrees(math.acos(min(1.0, (np.trace(got @ true.T) - 1) / 2)))
    if axes[0][0] not in "+-0123456789":
        # "the axis of h1": the hinge stage's, the joint's axis in the segment frame.
        return None
    axis = np.array([float(v) for v in axes[0].split(",")])
    axis /= np.linalg.norm(axis)
    return math.degrees(math.acos(min(1.0, abs(float((true.T @ (got @ axis)) @ axis)))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--deg", type=float, default=10.0)
    parser.add_argument("--seeds", default="1,2,3")
    args = parser.parse_args()
    for name, scenario, posed in CASES:
        model = limbtrack.load_model(CHAIN9 if name == "chain9" else name)
        rate = 40.0 if name == "chain9" else 100.0
        for seed in (int(s) for s in args.seeds.split(",")):
            rec, truth = limbtrack.simulate(model, scenario, duration=60.0, rate_hz=rate,
                                            seed=seed,
                                            mounting_error=[math.radians(args.deg), 0.0])
            pose = (truth.q[0], rec.t < rec.t[0] + 0.9) if posed else None
            start = time.perf_counter()
            calibration = calibrate_model(model, rec, "ukf", pose=pose)
            took = time.perf_counter() - start
            print(f"{name} {scenario}{' + pose' if posed else ''}, seed {seed}: "
                  f"calibrated in {took:.1f} s")
            for c in calibration.changes:
                got = quat_to_matrix(calibration.model.mountings[c.sensor][1])
                true = quat_to_matrix(truth.mountings[c.sensor][1])
                error = shown_error(c, got, true)
                std = f"{c.std_deg:.3f}" if c.std_deg is not None else "-"
                shown = f"{error:.3f}" if error is not None else "-"
                print(f"  {c.sensor}: turned {c.turned_deg:.2f}, shown error {shown} "
                      f"(std {std}); open: {c.open or '-'}")
            exact = model.with_mountings(truth.mountings)
            skip = int(5 * rate)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                for label, m in (("nominal", model), ("calibrated", calibration.model),
                                 ("true", exact)):
                    est = limbtrack.track(m, rec, "ukf", {})
                    err = (np.degrees(est.q - truth.q)[skip:] + 180) % 360 - 180
                    print(f"  {label:10s} RMSE " + " ".join(
                        f"{v:6.2f}" for v in np.sqrt((err ** 2).mean(0)))
                          + "  spread " + " ".join(f"{v:5.2f}" for v in err.std(0)))


if __name__ == "__main__":
    main()
