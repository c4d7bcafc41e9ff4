"""Sensor rotations calibrated from the recording's own motion (`limbtrack calibrate model`).

chain9 (`benchmarks/models/chain9.toml`: hand-held root, spherical joint, three hinges),
random motion, 40 Hz, 60 s, every sensor's mounting turned by DEG about a random axis. Per
seed: each hinge axis's error in both sensors' frames against its reported std, each
sensor's turn back and what was left open, the time the calibration took, and every joint's
q RMSE after 5 s [deg] with the nominal, the calibrated and the true model (UKF, defaults).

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
from limbtrack.body.orientation import joint_axis, quat_to_matrix
from limbtrack.calibration.model import calibrate_model

MODEL = Path(__file__).parent / "models" / "chain9.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--deg", type=float, default=10.0)
    parser.add_argument("--seeds", default="1,2,3")
    args = parser.parse_args()
    model = limbtrack.load_model(MODEL)
    zero = np.zeros(model.n_joints)
    for seed in (int(s) for s in args.seeds.split(",")):
        rec, truth = limbtrack.simulate(model, "random", duration=60.0, rate_hz=40.0, seed=seed,
                                        mounting_error=[math.radians(args.deg), 0.0])
        start = time.perf_counter()
        calibration = calibrate_model(model, rec)
        took = time.perf_counter() - start
        print(f"seed {seed}: calibrated in {took:.2f} s")
        for fit in calibration.axes:
            errors = []
            for sensor, seen in ((fit.proximal, fit.axis_proximal), (fit.distal, fit.axis_distal)):
                true = (quat_to_matrix(truth.mountings[sensor][1]).T
                        @ joint_axis(model, fit.joint, sensor, zero))
                errors.append(math.degrees(math.acos(min(1.0, abs(float(true @ seen))))))
            print(f"  {fit.joint} axis error {errors[0]:.3f} / {errors[1]:.3f} deg, "
                  f"std {fit.std_deg:.3f}, used {fit.used}")
        for c in calibration.changes:
            std = f"{c.std_deg:.3f}" if c.std_deg is not None else "-"
            print(f"  {c.sensor}: turned {c.turned_deg:.2f} deg (std {std}); open: {c.open or '-'}")
        exact = model.with_mountings(truth.mountings)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for name, m in (("nominal", model), ("calibrated", calibration.model), ("true", exact)):
                rmse = limbtrack.evaluate(limbtrack.track(m, rec, "ukf", {}), truth, skip=5.0).rmse_deg
                print(f"  q RMSE {name:10s} " + " ".join(f"{v:6.2f}" for v in rmse))


if __name__ == "__main__":
    main()
