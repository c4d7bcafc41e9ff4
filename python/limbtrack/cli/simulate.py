"""``limbtrack simulate``: a synthetic recording and its ground truth."""

from __future__ import annotations

import argparse
import math

from limbtrack.cli.common import (
    add_model,
    check_writes,
    command,
    gyr_bias,
    model_input,
    non_negative,
    numbers,
    positive,
)

#: A body's walk about the room as the simulated base motion: [peak m, highest Hz].
DEFAULT_BASE_MOTION = (0.2, 0.8)


def base_motion(text: str) -> list[float]:
    """``M,HZ``: a base motion's peak and bandwidth; ``0``: a base held still (empty)."""
    if text.strip() == "0":
        return []
    values = numbers(text)
    if len(values) != 2 or not (values[0] >= 0 and values[1] > 0):
        raise argparse.ArgumentTypeError(
            f"{text!r}: give M,HZ (peak metres >= 0, bandwidth Hz > 0), or 0 for a still base")
    return values


def mounting_error(text: str) -> list[float]:
    """``DEG,M``: each sensor turned by DEG degrees off its model mounting and moved by M m."""
    values = numbers(text)
    if len(values) != 2 or not (0 <= values[0] <= 180 and 0 <= values[1] < math.inf):
        raise argparse.ArgumentTypeError(
            f"{text!r}: give DEG,M (an angle from 0 to 180 degrees, an offset >= 0 m)")
    return [math.radians(values[0]), values[1]]


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``simulate``."""
    sim = command(
        commands,
        "simulate",
        help="simulate a recording and its ground truth",
        description=("Simulate limb motion and the IMU readings it produces. The recording "
        "goes to standard output unless -o is given; the true joint state goes to --truth. "
        "Any model simulates, chains and trees (limbtrack models): random and functional "
        "motion stay within each joint's range, and a model with a free base is carried "
        "about (--base-motion)."),
        epilog="example:\n  limbtrack simulate --scenario functional --duration 120 "
        "--gyr-bias 0.01 -o rec.csv --truth truth.csv",
    )
    add_model(sim)
    sim.add_argument(
        "--scenario", default="paper", choices=["paper", "static", "functional", "random"],
        help="motion to simulate (default: paper)",
    )
    sim.add_argument("--duration", type=positive, default=60.0, metavar="S",
                     help="length of the recording, s (default: 60)")
    sim.add_argument("--rate", type=positive, default=100.0, metavar="HZ",
                     help="sampling rate, Hz (default: 100)")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    sim.add_argument("--gamma", type=positive, metavar="RAD_S",
                     help="speed of the paper scenario's motion, rad/s (default: 0.5)")
    sim.add_argument("--gyr-noise", type=non_negative, metavar="STD",
                     help="gyroscope noise std, rad/s (default: the model's)")
    sim.add_argument("--acc-noise", type=non_negative, metavar="STD",
                     help="accelerometer noise std, m/s^2 (default: the model's)")
    sim.add_argument("--mag-noise", type=non_negative, metavar="STD",
                     help="magnetometer noise std, unit-free (default: the model's)")
    sim.add_argument("--gyr-bias", type=gyr_bias, metavar="STD|BX,BY,BZ",
                     help="constant gyroscope bias, rad/s: the std of a random bias per sensor, "
                     "or the bias x,y,z itself (default: 0)")
    sim.add_argument("--bandwidth", type=positive, metavar="HZ",
                     help="highest frequency of the random scenario's motion, Hz (default: 0.5)")
    sim.add_argument("--time-jitter", type=non_negative, default=0.0, metavar="FRACTION",
                     help="move each time stamp at random by up to this fraction of the "
                     "sampling step (below 0.5; default: 0)")
    sim.add_argument("--base-motion", type=base_motion, metavar="M,HZ|0",
                     help="translate the base smoothly along each axis, by about M metres "
                     "peak, below HZ; every accelerometer reads it; 0 holds it still "
                     f"(default: {DEFAULT_BASE_MOTION[0]:g},{DEFAULT_BASE_MOTION[1]:g} "
                     "on a model with a free base, except in the static scenario; still "
                     "otherwise)")
    sim.add_argument("--mounting-error", type=mounting_error, metavar="DEG,M",
                     help="strap each sensor on off its model mounting: turned by DEG degrees "
                     "about a random axis and moved by M metres in a random direction, drawn "
                     "per sensor from the seed; the recording still names the model, the true "
                     "mountings go to --true-model (default: as the model says)")
    sim.add_argument("--pose", type=numbers, metavar="Q1,...",
                     help="joint angles held in the static scenario, rad (default: 0 for every "
                     "joint)")
    sim.add_argument("-o", "--output", default="-", metavar="REC.csv",
                     help="where to write the recording (default: standard output)")
    sim.add_argument("--truth", metavar="TRUTH.csv",
                     help="where to write the true joint state (as track's -o: CSV, .parquet, "
                     "or for OpenSim .mot or .sto)")
    sim.add_argument("--true-model", metavar="MODEL.toml",
                     help="where to write the model with the sensors where they really sat "
                     "(with --mounting-error), a model file to track the recording with")
    sim.set_defaults(run=_simulate)


def _simulate(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.experiment.simulation import simulate
    from limbtrack.io.recording import save_recording, save_truth
    from limbtrack.io.streams import open_output

    if args.true_model and args.mounting_error is None:
        raise ValueError("--true-model needs --mounting-error: without it the sensors sit "
                         "where the model says")
    check_writes([("the recording", args.output), ("the truth", args.truth),
                  ("the true model", args.true_model)],
                 [model_input(args.model)])
    model = load_model(args.model)
    motion = args.base_motion
    if motion is None:
        carried = model.free_base and args.scenario != "static"
        motion = list(DEFAULT_BASE_MOTION) if carried else []
    recording, truth = simulate(
        model, args.scenario, args.duration, args.rate, args.seed,
        time_jitter=args.time_jitter, bandwidth=args.bandwidth, gamma=args.gamma,
        gyr_noise=args.gyr_noise, acc_noise=args.acc_noise, mag_noise=args.mag_noise,
        gyr_bias=args.gyr_bias, pose=args.pose, base_motion=motion or None,
        mounting_error=args.mounting_error,
    )
    if args.true_model and truth.mountings is not None:
        with open_output(args.true_model) as f:
            f.write(model.with_mountings(truth.mountings).to_toml())
    if args.truth:
        save_truth(args.truth, truth, model=model)
    save_recording(args.output, recording)
    return 0
