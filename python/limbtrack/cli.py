"""The ``limbtrack`` command: simulate, track, evaluate, and list models."""

from __future__ import annotations

import argparse
import math
import os
import sys
import textwrap
from collections.abc import Callable, Sequence

__all__ = ["main"]

EPILOG = """\
examples:
  limbtrack simulate --duration 30 -o rec.csv --truth truth.csv
  limbtrack track rec.csv -o est.csv
  limbtrack evaluate est.csv --truth truth.csv --skip 5
  limbtrack simulate --seed 3 | limbtrack track - > est.csv
  limbtrack track rec.csv --schedule forearm,upperarm,forearm --reapply replace
  limbtrack models show arm5 > my_arm.toml
  limbtrack track rec.csv --model my_arm.toml -o est.csv

Recordings are CSV files with a header 't,<sensor>_<gyr|acc|mag>_<x|y|z>,...' and one row
per sample; estimates have 't', the joint states q, dq, ddq (rad, rad/s, rad/s^2) and their
standard deviations '<column>_std'. '-' reads standard input or writes standard output.
Run 'limbtrack COMMAND --help' for the options of a command.
"""


class _Formatter(argparse.RawDescriptionHelpFormatter):
    def __init__(self, prog: str) -> None:
        super().__init__(prog, max_help_position=32)


def _wrap(text: str) -> str:
    # The formatter keeps text as written (for the examples), so descriptions are wrapped here.
    return textwrap.fill(text, width=88)


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def _positive(text: str) -> float:
    value = _number(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not positive")
    return value


def _non_negative(text: str) -> float:
    value = _number(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is negative")
    return value


def _one_or_list(item: Callable[[str], float]) -> Callable[[str], float | list[float]]:
    def parse(text: str) -> float | list[float]:
        parts = [p.strip() for p in text.split(",")]
        values = [item(p) for p in parts]
        return values[0] if len(values) == 1 else values

    return parse


def _gyr_bias(text: str) -> float | list[float]:
    values = _numbers(text)
    if len(values) == 1:
        if values[0] < 0:
            raise argparse.ArgumentTypeError(f"{text!r}: a standard deviation cannot be negative")
        return values[0]
    if len(values) != 3:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected one standard deviation or three bias values x,y,z"
        )
    return values


def _numbers(text: str) -> list[float]:
    return [_number(p.strip()) for p in text.split(",")]


def _names(text: str) -> list[str]:
    names = [p.strip() for p in text.split(",")]
    if not all(names):
        raise argparse.ArgumentTypeError(f"{text!r}: empty name in the comma-separated list")
    return names


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("limbtrack")
    except PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="limbtrack",
        description=_wrap("Track human arm motion from wearable IMUs (gyroscope, accelerometer, "
        "magnetometer) on a kinematic chain, and simulate and evaluate such tracking."),
        epilog=EPILOG,
        formatter_class=_Formatter,
    )
    parser.add_argument("--version", action="version", version=f"limbtrack {_version()}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")

    sim = commands.add_parser(
        "simulate",
        help="make a synthetic recording and its ground truth",
        description=_wrap("Simulate arm motion and the IMU readings it produces. The recording "
        "goes to standard output unless -o is given; the true joint state goes to --truth."),
        epilog="example:\n  limbtrack simulate --scenario functional --duration 120 "
        "--gyr-bias 0.01 -o rec.csv --truth truth.csv",
        formatter_class=_Formatter,
    )
    _add_model(sim)
    sim.add_argument(
        "--scenario", default="paper", choices=["paper", "static", "functional", "random"],
        help="motion to simulate (default: paper)",
    )
    sim.add_argument("--duration", type=_positive, default=60.0, metavar="S",
                     help="length of the recording, s (default: 60)")
    sim.add_argument("--rate", type=_positive, default=100.0, metavar="HZ",
                     help="sampling rate, Hz (default: 100)")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    sim.add_argument("--gamma", type=_positive, metavar="RAD_S",
                     help="speed of the paper scenario's motion, rad/s")
    sim.add_argument("--gyr-noise", type=_non_negative, metavar="STD",
                     help="gyroscope noise std, rad/s")
    sim.add_argument("--acc-noise", type=_non_negative, metavar="STD",
                     help="accelerometer noise std, m/s^2")
    sim.add_argument("--mag-noise", type=_non_negative, metavar="STD",
                     help="magnetometer noise std (unit-free)")
    sim.add_argument("--gyr-bias", type=_gyr_bias, metavar="STD|BX,BY,BZ",
                     help="constant gyroscope bias, rad/s: the std of a random bias per sensor, "
                     "or the bias x,y,z itself")
    sim.add_argument("--bandwidth", type=_positive, metavar="HZ",
                     help="highest frequency of the random scenario's motion, Hz")
    sim.add_argument("--time-jitter", type=_non_negative, default=0.0, metavar="FRACTION",
                     help="move each time stamp at random by up to this fraction of the "
                     "sampling step (below 0.5; default: 0)")
    sim.add_argument("--pose", type=_numbers, metavar="Q1,...",
                     help="joint angles held in the static scenario, rad")
    sim.add_argument("-o", "--output", default="-", metavar="REC.csv",
                     help="where to write the recording (default: standard output)")
    sim.add_argument("--truth", metavar="TRUTH.csv", help="where to write the true joint state")
    sim.set_defaults(run=_simulate)

    trk = commands.add_parser(
        "track",
        help="estimate joint angles from a recording",
        description=_wrap("Estimate the joint state (angle, velocity, acceleration and their "
        "standard deviations) at every sample of a recording. Noise levels left out take "
        "the tracker's defaults. A progress bar is shown on standard error when it is a "
        "terminal."),
        epilog="examples:\n  limbtrack track rec.csv -o est.csv\n"
        "  limbtrack track rec.csv --algorithm ukf --acc-noise 0.5 -o est.csv\n"
        "  limbtrack track rec.csv --schedule forearm,upperarm,forearm --reapply add\n"
        "  cat rec.csv | limbtrack track - > est.csv",
        formatter_class=_Formatter,
    )
    trk.add_argument("recording", metavar="REC.csv", help="recording to track ('-' for stdin)")
    _add_model(trk)
    trk.add_argument(
        "--algorithm", choices=["ukf", "s2s1", "s2s1s2", "s2s1s2-replace", "schedule"],
        help="estimator (default: s2s1s2, or schedule when --schedule is given)",
    )
    trk.add_argument("--schedule", type=_names, metavar="SENSOR,...",
                     help="sensors to update with in turn at each sample, e.g. "
                     "forearm,upperarm,forearm")
    trk.add_argument("--reapply", choices=["add", "replace"],
                     help="a sensor met again in the schedule adds its information once more "
                     "or replaces its earlier update")
    trk.add_argument("--init", choices=["samples", "zero"],
                     help="start from the first samples or from the zero pose")
    trk.add_argument("--init-window", type=_positive, metavar="S",
                     help="length of the start used by --init samples, s")
    trk.add_argument("--process-noise", type=_one_or_list(_positive), metavar="PSD[,...]",
                     help="white-jerk spectral density driving the joints, rad^2/s^5: one "
                     "for all joints or one per joint")
    trk.add_argument("--gyr-noise", type=_positive, metavar="STD",
                     help="gyroscope noise std, rad/s")
    trk.add_argument("--acc-noise", type=_positive, metavar="STD",
                     help="accelerometer noise std, m/s^2")
    trk.add_argument("--mag-noise", type=_positive, metavar="STD",
                     help="magnetometer noise std (unit-free)")
    trk.add_argument("-o", "--output", default="-", metavar="EST.csv",
                     help="where to write the estimate (default: standard output)")
    trk.set_defaults(run=_track)

    ev = commands.add_parser(
        "evaluate",
        help="compare an estimate with the ground truth",
        description=_wrap("Print the RMSE (in degrees) and the Pearson correlation of each joint "
        "angle of an estimate against a reference sampled at the same times."),
        epilog="example:\n  limbtrack evaluate est.csv --truth truth.csv --skip 10",
        formatter_class=_Formatter,
    )
    ev.add_argument("estimate", metavar="EST.csv", help="estimate ('-' for stdin)")
    ev.add_argument("--truth", required=True, metavar="TRUTH.csv", help="reference trajectory")
    ev.add_argument("--skip", type=_non_negative, default=5.0, metavar="S",
                    help="leave out the first S seconds while the tracker settles (default: 5)")
    ev.add_argument("--model", metavar="NAME|FILE.toml",
                    help="model whose state columns to read (default: as the files' headers "
                    "say)")
    ev.set_defaults(run=_evaluate)

    mod = commands.add_parser(
        "models",
        help="list the builtin models or print one",
        description=_wrap("List the builtin models, or print a model as TOML, a starting point "
        "for a model of one's own."),
        epilog="examples:\n  limbtrack models\n  limbtrack models show arm5 > my_arm.toml",
        formatter_class=_Formatter,
    )
    mod.set_defaults(run=_models_list)
    mod_commands = mod.add_subparsers(dest="models_command", metavar="show")
    show = mod_commands.add_parser("show", help="print a model as TOML",
                                   description=_wrap("Print a model as TOML."))
    show.add_argument("model", metavar="NAME|FILE.toml", help="builtin name or TOML file")
    show.set_defaults(run=_models_show)
    return parser


def _add_model(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="arm5", metavar="NAME|FILE.toml",
                        help="builtin model name or TOML model file (default: arm5)")


def _check_output(path: str | None) -> None:
    """Refuse an output that cannot be written before doing the work, not after."""
    if path is None or path == "-":
        return
    if os.path.isdir(path):
        raise IsADirectoryError(21, "Is a directory", path)
    if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
        raise FileNotFoundError(2, "No such file or directory", path)


def _simulate(args: argparse.Namespace) -> int:
    from limbtrack.io import save_recording, save_truth
    from limbtrack.simulation import simulate

    _check_output(args.output)
    _check_output(args.truth)
    recording, truth = simulate(
        args.model, args.scenario, args.duration, args.rate, args.seed,
        time_jitter=args.time_jitter, bandwidth=args.bandwidth, gamma=args.gamma,
        gyr_noise=args.gyr_noise, acc_noise=args.acc_noise, mag_noise=args.mag_noise,
        gyr_bias=args.gyr_bias, pose=args.pose,
    )
    if args.truth:
        save_truth(args.truth, truth)
    save_recording(args.output, recording)
    return 0


def _track(args: argparse.Namespace) -> int:
    from limbtrack.io import load_recording, save_estimate
    from limbtrack.model import load_model
    from limbtrack.params import TrackerParams
    from limbtrack.tracking import track

    _check_output(args.output)
    algorithm = args.algorithm
    if args.schedule is not None:
        if algorithm not in (None, "schedule"):
            raise _UsageError(f"--schedule needs --algorithm schedule, not {algorithm}")
        algorithm = "schedule"
    elif algorithm == "schedule":
        raise _UsageError("--algorithm schedule needs --schedule SENSOR,...")
    params = TrackerParams(
        process_noise=args.process_noise, gyr_noise=args.gyr_noise,
        acc_noise=args.acc_noise, mag_noise=args.mag_noise, schedule=args.schedule,
        reapply=args.reapply, init=args.init, init_window=args.init_window,
    )
    model = load_model(args.model)
    if args.schedule is not None:
        unknown = [s for s in args.schedule if s not in model.sensor_names]
        if unknown:
            raise ValueError(
                f"--schedule: model {model.name!r} has no sensor {', '.join(unknown)}; its "
                f"sensors are {', '.join(model.sensor_names)}"
            )
    recording = load_recording(args.recording, model)
    estimate = track(model, recording, algorithm or "s2s1s2", params, progress=True)
    save_estimate(args.output, estimate)
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from limbtrack.evaluation import evaluate
    from limbtrack.io import load_truth
    from limbtrack.model import load_model

    model = load_model(args.model) if args.model else None
    if args.estimate == "-" and args.truth == "-":
        raise _UsageError("the estimate and --truth cannot both be read from standard input")
    # Only the state columns are compared, so the estimate's std columns are not required.
    estimate = load_truth(args.estimate, model)
    truth = load_truth(args.truth, model)
    print(evaluate(estimate, truth, skip=args.skip))
    return 0


def _models_list(args: argparse.Namespace) -> int:
    from limbtrack._core import Model

    for name in Model.builtin_names():
        model = Model.builtin(name)
        sensors = ", ".join(
            f"{s} ({'+'.join(model.channels(s))})" for s in model.sensor_names
        )
        print(f"{name}\t{model.n_joints} joints; sensors: {sensors}")
    return 0


def _models_show(args: argparse.Namespace) -> int:
    from limbtrack.model import load_model

    sys.stdout.write(load_model(args.model).to_toml())
    return 0


class _UsageError(Exception):
    pass


def _fail(message: str) -> int:
    print(f"limbtrack: error: {message}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default: ``sys.argv[1:]``); returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 2
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        return int(args.run(args))
    except _UsageError as e:
        parser.print_usage(sys.stderr)
        return _fail(str(e))
    except BrokenPipeError:
        # The reader of our output went away (e.g. `| head`): nothing left to report to.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1
    except OSError as e:
        if e.filename is not None and e.strerror:
            return _fail(f"{e.filename}: {e.strerror}")
        return _fail(str(e))
    except ValueError as e:
        return _fail(str(e))
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
