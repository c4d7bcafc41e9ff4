"""Sensors off their model mounting: what strapping sensors on by hand costs the tracker.

Each sensor is simulated turned by the mounting error's angle about a random axis and moved
by its offset in a random direction (`simulate(..., mounting_error=...)`), and the recording
is tracked twice by each estimator at its defaults: with the nominal model (what a tracker
knows today, there being no mounting calibration yet) and with the true model, the nominal
one with the sensors where they sat (`Model.with_mountings`), the best a calibration could
give. Each also without magnetometers (`without_channel`, what `--no-mag` tracks).

Models: `arm5`, `chain9` (`benchmarks/models/chain9.toml`: a hand-held root on a free base,
carried about 0.2 m below 0.8 Hz as `limbtrack simulate` carries it, a spherical joint,
hinges) and `upper-body` (a torso on a free base, two arms). Functional and random motion,
100 Hz, the models' noise, mounting errors of 5, 10 and 20 degrees with 2 cm. The table gives
per joint class (root: a free base's orientation joints; spherical: a shoulder's three;
hinge: the rest) the q RMSE after 2 s [deg] and the error's spread about its mean (the std
over time of estimate - truth) [deg], each the mean over the class's joints and the seeds,
`nominal / true`: what of the error a constant offset does not explain.

A root's three Euler-type angles have a second triple for each orientation, on which a
tracker may settle, some 180 degrees off in each angle and right: the root's cells are
therefore of its segment's orientation, the angle between the estimated and the true one.

With `--calibrate`, the recording is also tracked with the model `calibrate_model` makes
from it (UKF smoothing; without magnetometers for the "no mag" rows), and the cells read
`nominal / calibrated / true`.

    python benchmarks/mounting.py [--seeds 1,2] [--duration 60] [--models arm5,chain9,upper-body]
                                  [--calibrate]

The default run (two seeds) takes some 8 minutes on two cores.
"""

from __future__ import annotations

import argparse
import math
import time
import warnings
from pathlib import Path

import numpy as np

import limbtrack
from limbtrack.body.orientation import orientation_errors, sensor_orientation
from limbtrack.body.spec import without_channel
from limbtrack.calibration.model import calibrate_model
from limbtrack.evaluation import wrap_angle

MODELS = {"arm5": "arm5", "chain9": Path(__file__).parent / "models" / "chain9.toml",
          "upper-body": "upper-body"}
ESTIMATORS = ("ukf", "s2s1", "s2s1s2")
ANGLES_DEG = (5.0, 10.0, 20.0)
OFFSET_M = 0.02
MOTIONS = ("functional", "random")
CHANNELS = ("all", "no mag")
CLASSES = ("root", "spherical", "hinge")
#: Joints of each class by name: a free base's orientation joints, a shoulder's three.
ROOT = ("r1", "r2", "r3", "t1", "t2", "t3")
SPHERICAL = ("q1", "q2", "q3", "s1", "s2", "s3", "lsh1", "lsh2", "lsh3", "rsh1", "rsh2", "rsh3")
SKIP_S = 2.0
BASE_MOTION = [0.2, 0.8]


def joint_class(name: str) -> str:
    return "root" if name in ROOT else "spherical" if name in SPHERICAL else "hinge"


def root_sensor(model) -> str | None:
    """The sensor on a free base's root segment, whose orientation the root's joints set."""
    root = {j for j, name in enumerate(model.joint_names) if joint_class(name) == "root"}
    return next((s for s in model.sensor_names if root and set(model.depends_on(s)) == root),
                None)


def errors_deg(model, rec, truth, algorithm: str) -> dict[str, np.ndarray]:
    """Per joint class, its joints' errors [deg] after the skip, samples by joints; the
    root's the angle of its segment's orientation error, one column."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est = limbtrack.track(model, rec, algorithm)
    late = truth.t >= SKIP_S
    error = np.degrees(wrap_angle(est.q[late] - truth.q[late]))
    classes = np.array([joint_class(j) for j in model.joint_names])
    out = {c: error[:, classes == c] for c in CLASSES if c != "root" and c in classes}
    sensor = root_sensor(model)
    if sensor is not None:
        turned = orientation_errors(sensor_orientation(model, est.q[late], sensor),
                                    sensor_orientation(model, truth.q[late], sensor))
        out["root"] = np.degrees(turned.total)[:, None]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="1,2")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--models", default=",".join(MODELS))
    parser.add_argument("--calibrate", action="store_true",
                        help="also track with the model calibrated from the recording")
    args = parser.parse_args()
    mountings = ("nominal", "calibrated", "true") if args.calibrate else ("nominal", "true")
    seeds = [int(s) for s in args.seeds.split(",")]
    # (model, motion, angle, channels, estimator, mounting) -> per seed, per class (rmse, std)
    cells: dict[tuple, list[dict[str, tuple[float, float]]]] = {}
    started = time.perf_counter()
    for name in args.models.split(","):
        nominal = limbtrack.load_model(MODELS[name])
        carried = {"base_motion": BASE_MOTION} if nominal.free_base else {}
        for motion in MOTIONS:
            for angle in ANGLES_DEG:
                for seed in seeds:
                    rec, truth = limbtrack.simulate(
                        nominal, motion, duration=args.duration, seed=seed,
                        mounting_error=[math.radians(angle), OFFSET_M], **carried)
                    exact = nominal.with_mountings(truth.mountings)
                    models = {("all", "nominal"): nominal, ("all", "true"): exact,
                              ("no mag", "nominal"): without_channel(nominal, "mag"),
                              ("no mag", "true"): without_channel(exact, "mag")}
                    if args.calibrate:
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore")
                            for channels in CHANNELS:
                                model = models[(channels, "nominal")]
                                models[(channels, "calibrated")] = calibrate_model(
                                    model, rec, "ukf").model
                    for (channels, mounting), model in models.items():
                        for algorithm in ESTIMATORS:
                            per_class = {
                                c: (float(np.mean(np.sqrt(np.mean(e**2, axis=0)))),
                                    float(np.mean(np.std(e, axis=0))))
                                for c, e in errors_deg(model, rec, truth, algorithm).items()}
                            key = (name, motion, angle, channels, algorithm, mounting)
                            cells.setdefault(key, []).append(per_class)
    elapsed = time.perf_counter() - started
    print(f"\nmounting errors {', '.join(f'{a:g}' for a in ANGLES_DEG)} deg with "
          f"{100 * OFFSET_M:g} cm, {args.duration:g} s at 100 Hz, the models' noise, seeds "
          f"{args.seeds}; q RMSE after {SKIP_S:g} s and the error's std [deg], mean over each "
          f"class's joints and the seeds, {' / '.join(mountings)} model ({elapsed:.0f} s)\n")
    header = [f"{c} {what}" for c in CLASSES for what in ("RMSE", "std")]
    print("| model | motion | error [deg] | channels | estimator | " + " | ".join(header) + " |")
    print("|---|---|---|---|---|" + "---|" * len(header))
    for (name, motion, angle, channels, algorithm, mounting), runs in cells.items():
        if mounting != "nominal":
            continue
        others = [cells[(name, motion, angle, channels, algorithm, m)] for m in mountings]
        row = []
        for c in CLASSES:
            for i in range(2):
                if c not in runs[0]:
                    row.append("-")
                    continue
                row.append(" / ".join(f"{np.mean([r[c][i] for r in o]):.2f}" for o in others))
        print(f"| {name} | {motion} | {angle:g} | {channels} | {algorithm} | "
              + " | ".join(row) + " |")


if __name__ == "__main__":
    main()
