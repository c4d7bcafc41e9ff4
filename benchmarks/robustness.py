"""The hard simulated benchmark: a 9-joint chain with 5 IMUs and what real recordings do.

The chain (`benchmarks/models/chain9.toml`): a hand-held root whose orientation is three
Euler-type DH joints on a free base, a spherical joint, then three hinges h1 (flexion), h2
(a twist) and h3. Band-limited random motion (0.5 Hz), 40 Hz, 60 s, and per seed:

- each sensor in a local magnetic field of its own: heading within 20 degrees either side of
  the model's (so up to 40 degrees between sensors), dip 65-75 degrees, strength 0.9-1.1;
- two 3 s magnetic disturbance bursts, at random sensors and times;
- soft-tissue wobble of every mount (peak 0.015 rad up to 8 Hz, some 0.3-0.9 rad/s of
  gyroscope disagreement between neighbouring segments);
- the base translating by some 0.3 m (2-9 m/s^2).

With `--iron`, every sensor is in the model's field but one, chosen per seed, near local iron:
its field's heading 30-60 degrees off the model's either way, dip 50-60 degrees, strength
1.2-1.5.

With `--gradient`, every sensor is in the model's field plus that of a piece of iron in the
room, a magnetic dipole 1.2-1.5 m from the base in a random direction: its field changes
with each sensor's position, by some 5-50 % of the earth's over the chain's reach, so that no
reference taken at the start holds everywhere.

Each estimator runs with its defaults (the model's free base, the gate on the magnetometers),
with every reading let in (`ungated`, the defaults before the gate), with the magnetometers
read as headings, with the gate at 0.9999, with the base held fixed (`free_base=False`, what a
static-base model does), and without magnetometers (`--no-mag`); the table
gives the hinges' q RMSE after 5 s [deg], mean and median over seeds, the seeds on which a
hinge is off by more than 3 degrees ("lost"), the seeds on which every hinge is within 1.05
times its value without magnetometers, and the runs that failed. The target of the
real-recordings work is every hinge within 3 degrees and the twist within 5, with all
channels on. A few seeds' means hide how often a setting loses the chain: count over 30.

    python benchmarks/robustness.py [--seeds 1,2,3 | --seeds 1-30] [--duration 60]
        [--iron | --gradient] [--save DIR]

`--save DIR` also writes each seed's recording and truth as CSV (`seedN.csv`,
`seedN.truth.csv`), so that another build can track the same recordings.
"""

from __future__ import annotations

import argparse
import math
import warnings
from pathlib import Path

import numpy as np

import limbtrack
from limbtrack.body.spec import model_spec, without_channel

MODEL = Path(__file__).parent / "models" / "chain9.toml"
ESTIMATORS = ("ukf", "s2s1", "s2s1s2")
SETTINGS = {"defaults": {}, "ungated": {"gate_modalities": []},
            "headings": {"magnetometer": "heading"},
            "gate 0.9999": {"gate": 0.9999}, "fixed base": {"free_base": False},
            "no magnetometers": {}}
HINGES = ("h1", "h2", "h3")
RATE_HZ = 40.0
ARTEFACTS = ("sensor_fields", "mag_disturbances", "mount_wobble", "base_motion")


def field(heading_deg: float, dip_deg: float, strength: float) -> list[float]:
    """A field in the base frame (x down) of that heading from the model's, dip and strength."""
    h, d = math.radians(heading_deg), math.radians(dip_deg)
    return [strength * math.sin(d), strength * math.cos(d) * math.cos(h),
            strength * math.cos(d) * math.sin(h)]


def artefacts(model, seed: int, duration: float, iron: bool, gradient: bool = False) -> dict:
    rng = np.random.default_rng(seed)
    sensors = list(model.sensor_names)
    fields = [field(rng.uniform(-20, 20), rng.uniform(65, 75), rng.uniform(0.9, 1.1))
              for _ in sensors]
    if iron:
        fields = [list(model_spec(model)["field"]) for _ in sensors]
        near = int(rng.integers(len(sensors)))
        fields[near] = field(rng.choice([-1, 1]) * rng.uniform(30, 60), rng.uniform(50, 60),
                             rng.uniform(1.2, 1.5))
    dipoles = []
    if gradient:
        # Iron 1.2-1.5 m from the base in a random direction, strong enough to add some 5-40 %
        # of the earth's field across the chain's reach.
        direction = rng.normal(size=3)
        moment = rng.normal(size=3)
        dipoles.append((list(direction / np.linalg.norm(direction) * rng.uniform(1.2, 1.5)),
                        list(moment / np.linalg.norm(moment) * rng.uniform(0.1, 0.2))))
        fields = [list(model_spec(model)["field"]) for _ in sensors]
    bursts = []
    for _ in range(2):
        start = float(rng.uniform(8.0, duration - 4.0))
        offset = rng.normal(0.0, 0.4, 3).tolist()
        bursts.append((sensors[int(rng.integers(len(sensors)))], start, start + 3.0, offset))
    return {"sensor_fields": fields, "mag_disturbances": bursts, "magnetic_dipoles": dipoles,
            "mount_wobble": [0.015, 8.0], "base_motion": [0.4, 1.2]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--save", type=Path, metavar="DIR")
    fields = parser.add_mutually_exclusive_group()
    fields.add_argument("--iron", action="store_true",
                        help="the model's field at every sensor but one near local iron")
    fields.add_argument("--gradient", action="store_true",
                        help="the model's field plus a dipole's in the room, changing with "
                        "each sensor's position")
    parser.add_argument("--default-gate", type=float, metavar="P",
                        help="the defaults' gate on the magnetometers at P instead of the "
                        "core's probability, to compare with it")
    parser.add_argument("--without", action="append", default=[], choices=ARTEFACTS,
                        help="leave this artefact out (repeatable), to see what each costs")
    args = parser.parse_args()
    seeds = parse_seeds(args.seeds)
    settings = dict(SETTINGS)
    if args.default_gate is not None:
        settings["defaults"] = {"gate": args.default_gate, "gate_modalities": ["mag"]}
    model = limbtrack.load_model(MODEL)
    without_mag = without_channel(model, "mag")
    hinges = [list(model.joint_names).index(h) for h in HINGES]
    errors: dict[tuple[str, str], list[np.ndarray]] = {}
    failed: dict[tuple[str, str], int] = {}
    for seed in seeds:
        options = {k: v for k, v in artefacts(model, seed, args.duration, args.iron,
                                               args.gradient).items()
                   if k not in args.without}
        rec, truth = limbtrack.simulate(model, "random", duration=args.duration,
                                        rate_hz=RATE_HZ, seed=seed, **options)
        if args.save is not None:
            args.save.mkdir(parents=True, exist_ok=True)
            limbtrack.save_recording(args.save / f"seed{seed}.csv", rec)
            limbtrack.save_truth(args.save / f"seed{seed}.truth.csv", truth)
        for name in ESTIMATORS:
            for setting, params in settings.items():
                key = (name, setting)
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        tracked = without_mag if setting == "no magnetometers" else model
                        est = limbtrack.track(tracked, rec, name, params)
                except ValueError as e:
                    failed[key] = failed.get(key, 0) + 1
                    print(f"seed {seed}, {name} {setting}: {e}")
                    continue
                rmse = limbtrack.evaluate(est, truth, skip=5.0).rmse_deg
                errors.setdefault(key, []).append(rmse[hinges])
    left_out = f", without {', '.join(args.without)}" if args.without else ""
    left_out += ", local iron at one sensor" if args.iron else ""
    left_out += ", a dipole's field in the room" if args.gradient else ""
    print(f"\nchain9, random motion, {RATE_HZ:g} Hz, {args.duration:g} s, seeds {args.seeds}"
          f"{left_out}; hinge q RMSE after 5 s [deg], {' / '.join(HINGES)}\n")
    print("| estimator | setting | mean | median | lost (> 3 deg) | within 1.05 x no-mag "
          "| failed runs |")
    print("|---|---|---|---|---|---|---|")
    for name in ESTIMATORS:
        for setting in settings:
            key = (name, setting)
            runs = errors.get(key, [])
            print(f"| {name} | {setting} | {summary(runs)} | {within(errors, name, setting)} "
                  f"| {failed.get(key, 0)} |")


def parse_seeds(text: str) -> list[int]:
    """Seeds as "1,2,3" or "1-30"."""
    if "-" in text:
        first, last = (int(v) for v in text.split("-"))
        return list(range(first, last + 1))
    return [int(s) for s in text.split(",")]


def summary(runs: list[np.ndarray]) -> str:
    """Mean, median and lost seeds of a setting's per-seed hinge RMSE."""
    if not runs:
        return " | ".join(["-"] * 3)
    v = np.array(runs)
    def cells(row: np.ndarray) -> str:
        return " / ".join(f"{x:.2f}" for x in row)

    lost = int(np.sum(v.max(axis=1) > 3.0))
    return f"{cells(v.mean(axis=0))} | {cells(np.median(v, axis=0))} | {lost} of {len(v)}"


def within(errors: dict, name: str, setting: str) -> str:
    """On how many seeds every hinge is within 1.05 times its value without magnetometers."""
    runs, base = errors.get((name, setting), []), errors.get((name, "no magnetometers"), [])
    if setting == "no magnetometers" or not runs or len(runs) != len(base):
        return "-"
    return f"{int(np.sum(np.all(np.array(runs) <= 1.05 * np.array(base), axis=1)))} of {len(runs)}"


if __name__ == "__main__":
    main()
