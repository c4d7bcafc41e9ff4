"""Magnetometers read as field vectors or as headings, on simulated arm5 recordings whose
magnetic field is not the model's.

Each seed draws a local field per sensor (heading within +-30 degrees of the model's, dip 65
to 75 degrees, strength 0.9 to 1.1) and adds a 4 s disturbance burst at the forearm sensor;
the undisturbed rows use the model's field everywhere. Every estimator runs with
``magnetometer="vector"`` and ``"heading"`` (defaults otherwise) on the ``paper`` and
``functional`` motions, 30 s at 100 Hz, and the table gives the q RMSE after 5 s, averaged
over joints and seeds.

The heading mode's field time constant (default 10 s) was chosen on seeds 3 and 4; report on
other seeds (the default, 5 to 9):

    python benchmarks/magnetometer.py [--seeds 5,6,7,8,9] [--field-time-constant 10]
"""

from __future__ import annotations

import argparse
import math
import warnings

import numpy as np

import limbtrack
from limbtrack.evaluation.scores import evaluate_orientation

ESTIMATORS = ("ukf", "s2s1", "s2s1s2", "s2s1s2-replace")
MODES = ("vector", "heading")
SCENARIOS = ("paper", "functional")


def field(heading_deg: float, dip_deg: float, strength: float) -> list[float]:
    """A field in arm5's base frame (x down, y forward, z right) of that heading from the
    model's (forward), dip and strength."""
    h, d = math.radians(heading_deg), math.radians(dip_deg)
    return [strength * math.sin(d), strength * math.cos(d) * math.cos(h),
            strength * math.cos(d) * math.sin(h)]


def conditions(seed: int) -> dict[str, dict]:
    rng = np.random.default_rng(seed)
    local = [field(rng.uniform(-30, 30), rng.uniform(65, 75), rng.uniform(0.9, 1.1))
             for _ in range(2)]
    burst = [("forearm", 8.0, 12.0, [0.5, -0.3, 0.4])]
    return {
        "model's field": {},
        "model's field, burst": {"mag_disturbances": burst},
        "local fields, burst": {"sensor_fields": local, "mag_disturbances": burst},
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="5,6,7,8,9")
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--field-time-constant", type=float, default=None)
    args = parser.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    model = limbtrack.load_model("arm5")
    q_error: dict[tuple, list[float]] = {}
    inclination: dict[tuple, list[float]] = {}
    for seed in seeds:
        for condition, options in conditions(seed).items():
            for scenario in SCENARIOS:
                rec, truth = limbtrack.simulate(model, scenario, duration=args.duration,
                                                seed=seed, **options)
                for name in ESTIMATORS:
                    for mode in MODES:
                        params = {"magnetometer": mode}
                        if mode == "heading" and args.field_time_constant is not None:
                            params["field_time_constant"] = args.field_time_constant
                        with warnings.catch_warnings():
                            warnings.simplefilter("ignore")
                            est = limbtrack.track(model, rec, name, params)
                        key = (condition, scenario, name, mode)
                        ev = limbtrack.evaluate(est, truth, skip=5.0)
                        q_error.setdefault(key, []).append(float(ev.rmse_deg.mean()))
                        orientation = evaluate_orientation(model, est, truth, skip=5.0)
                        inclination.setdefault(key, []).append(
                            float(np.degrees(orientation.inclination).mean()))
    print(f"seeds {args.seeds}, {args.duration:g} s at 100 Hz; q RMSE after 5 s [deg], "
          "and in brackets the sensors' inclination RMSE [deg]\n")
    print("| field | motion | " + " | ".join(f"{n} {m}" for n in ESTIMATORS for m in MODES) + " |")
    print("|---|---|" + "---|" * (len(ESTIMATORS) * len(MODES)))
    for condition in conditions(seeds[0]):
        for scenario in SCENARIOS:
            cells = [
                f"{np.mean(q_error[key]):.2f} ({np.mean(inclination[key]):.2f})"
                for n in ESTIMATORS for m in MODES
                for key in [(condition, scenario, n, m)]
            ]
            print(f"| {condition} | {scenario} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
