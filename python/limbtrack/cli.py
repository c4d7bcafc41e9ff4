"""The ``limbtrack`` command: simulate, track, evaluate, and list models."""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import textwrap
import warnings
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from limbtrack._core import Model
    from limbtrack.params import TrackerParams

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
  limbtrack experiment synthetic --figures figures

Recordings are CSV files with a header 't,<sensor>_<gyr|acc|mag>_<x|y|z>,...' and one row
per sample; estimates have 't', the joint states q, dq, ddq (rad, rad/s, rad/s^2) and their
standard deviations '<column>_std'. '-' reads standard input or writes standard output. A
file name ending in .parquet is read or written as Parquet, with the same columns.
Run 'limbtrack COMMAND --help' for the options of a command.
"""


#: What `track` puts in place of a recording's .csv to name its estimate.
_ESTIMATE_SUFFIX = ".est.csv"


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


def _positive_or_inf(text: str) -> float:
    """A positive number, or ``inf`` for a time constant that never lets go."""
    return math.inf if text.strip().lower() in ("inf", "infinity") else _positive(text)


def _probability(text: str) -> float:
    value = _number(text)
    if not 0 < value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not a probability between 0 and 1")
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


def _sensor_noise(text: str) -> tuple[str, str, float]:
    from limbtrack.io import CHANNELS

    where, _, value = text.partition("=")
    sensor, _, channel = where.strip().rpartition(".")
    if not value or not sensor or channel not in CHANNELS:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected SENSOR.CHANNEL=STD with CHANNEL gyr, acc or mag, e.g. "
            "forearm.mag=0.5"
        )
    return sensor, channel, _positive(value.strip())


_INIT_STD_KEYS = ("q", "dq", "ddq", "bias")


def _init_std(text: str) -> dict[str, float]:
    out: dict[str, float] = {}
    for part in text.split(","):
        key, _, value = (p.strip() for p in part.partition("="))
        if key not in _INIT_STD_KEYS or not value:
            raise argparse.ArgumentTypeError(
                f"{part.strip()!r}: expected KEY=STD with KEY one of {', '.join(_INIT_STD_KEYS)}"
            )
        if key in out:
            raise argparse.ArgumentTypeError(f"{text!r}: {key} is given twice")
        out[key] = _positive(value)
    given = [k for k in _INIT_STD_KEYS[:3] if k in out]
    if given and len(given) != 3:
        raise argparse.ArgumentTypeError(
            f"{text!r}: give q, dq and ddq together (the tracker replaces all three)"
        )
    return out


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
        "terminal. Several recordings, or a folder of them (its *.csv files, less those "
        "ending in the suffix: earlier estimates), are tracked in parallel, each into a file "
        "<name><suffix> of its own in the folder -o or beside "
        "the recording, with a line per file; a file that fails is reported and the others "
        "go on, and the exit status is then 2."),
        epilog="examples:\n  limbtrack track rec.csv -o est.csv\n"
        "  limbtrack track rec.csv --algorithm ukf --acc-noise 0.5 -o est.csv\n"
        "  limbtrack track rec.csv --schedule forearm,upperarm,forearm --reapply add\n"
        "  limbtrack track rec.csv --missing skip --no-mag --noise forearm.acc=0.5\n"
        "  limbtrack track rec.csv --init-state 0,0.3,0,1.2,0 --init-std q=0.05,dq=0.5,ddq=5\n"
        "  cat rec.csv | limbtrack track - > est.csv\n"
        "  limbtrack track recordings/ -o estimates/\n"
        "  limbtrack track day1/*.csv day2/*.csv --suffix .ukf.csv --algorithm ukf",
        formatter_class=_Formatter,
    )
    trk.add_argument("recordings", nargs="+", metavar="REC.csv",
                     help="recording to track ('-' for stdin), or several, or folders of them")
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
    trk.add_argument("--init-state", type=_numbers, metavar="Q1,...,QN",
                     help="start from these joint angles, rad, at rest (dq = ddq = 0), in "
                     "place of --init")
    trk.add_argument("--init-std", type=_init_std, metavar="q=STD,dq=STD,ddq=STD,bias=STD",
                     help="standard deviations of the starting state: joint angle, velocity "
                     "and acceleration (rad, rad/s, rad/s^2; the three together) and "
                     "gyroscope bias (rad/s); either group alone")
    trk.add_argument("--process-noise", type=_one_or_list(_positive), metavar="PSD[,...]",
                     help="white-jerk spectral density driving the joints, rad^2/s^5: one "
                     "for all joints or one per joint")
    trk.add_argument("--gyr-noise", type=_positive, metavar="STD",
                     help="gyroscope noise std, rad/s")
    trk.add_argument("--acc-noise", type=_positive, metavar="STD",
                     help="accelerometer noise std, m/s^2")
    trk.add_argument("--mag-noise", type=_positive, metavar="STD",
                     help="magnetometer noise std (unit-free)")
    trk.add_argument("--noise", type=_sensor_noise, action="append", default=[],
                     metavar="SENSOR.CHANNEL=STD",
                     help="noise std of one sensor's channel (gyr, acc or mag), over "
                     "--gyr/acc/mag-noise, e.g. forearm.mag=0.5; repeatable")
    trk.add_argument("--ignore", type=_names, action="extend", metavar="SENSOR_CHANNEL,...",
                     help="track without these channels, e.g. forearm_mag,upperarm_acc: their "
                     "columns are left out of the recording, with a warning")
    trk.add_argument("--no-acc", action="store_true",
                     help="track without any accelerometer (as --ignore of each)")
    trk.add_argument("--no-mag", action="store_true",
                     help="track without any magnetometer (as --ignore of each)")
    trk.add_argument("--missing", choices=["error", "skip"], default="error",
                     help="an empty or NaN reading is an error (default), or its channel "
                     "(3 axes) is left out of that sample's update (skip); the number of "
                     "readings left out is reported")
    trk.add_argument("--gate", type=_probability, metavar="P",
                     help="leave out an accelerometer or magnetometer reading whose innovation "
                     "fails a chi-square test passed by a consistent reading with probability P "
                     "(e.g. 0.9999); default: every reading is used")
    trk.add_argument("--gyr-bias-walk", type=float, metavar="RATE",
                     help="random walk of the gyroscope bias estimated per sensor, "
                     "rad/s/sqrt(s) (default 1e-4); 0: no bias states, as in the paper")
    trk.add_argument("--latency", type=float, metavar="S",
                     help="how long the readings lag the motion, s (sensor filtering, clock "
                     "offset): estimates are predicted this far ahead; default 0")
    trk.add_argument("--magnetometer", choices=["vector", "heading"],
                     help="read magnetometers as the model's field vector (default) or as a "
                     "heading only, in each sensor's own field measured at the start, with "
                     "readings of implausible strength or dip left out as disturbances: a "
                     "disturbed or uneven field can then turn the chain but not tilt it")
    trk.add_argument("--field-time-constant", type=_positive_or_inf, metavar="S",
                     help="with --magnetometer heading: how fast each sensor's own field "
                     "follows what its magnetometer reads at the tracked posture, s "
                     "(default 10; inf keeps the start's)")
    trk.add_argument("-o", "--output", metavar="EST.csv|DIR",
                     help="where to write the estimate (default: standard output); for "
                     "several recordings, the folder for their estimates (created if needed; "
                     "default: beside each recording)")
    trk.add_argument("--suffix", metavar="SUFFIX",
                     help="name of each estimate: the recording's name with .csv replaced by "
                     f"SUFFIX (default: {_ESTIMATE_SUFFIX}); also for a single recording")
    trk.add_argument("--jobs", type=_count, metavar="N",
                     help="recordings tracked at once (default: one per core)")
    trk.add_argument("--strict", action="store_true",
                     help="a channel the input checks find implausible (an accelerometer or "
                     "magnetometer reading zeros or far from gravity or the field, a stuck "
                     "or clipped sensor) is an error; by default it is left out with a "
                     "warning")
    trk.set_defaults(run=_track)

    ev = commands.add_parser(
        "evaluate",
        help="compare an estimate with the ground truth",
        description=_wrap("Print the RMSE (in degrees) and the Pearson correlation of each joint "
        "angle of an estimate against a reference sampled at the same times. Angle errors are "
        "wrapped to (-180, 180] deg; samples where the --truth file has an empty or NaN joint "
        "angle (a gap) are left out and counted."),
        epilog="examples:\n  limbtrack evaluate est.csv --truth truth.csv --skip 10\n"
        "  limbtrack evaluate est.csv --truth optical.csv --orientation\n"
        "  limbtrack evaluate est.csv --reference trial.hdf5 --model segment3",
        formatter_class=_Formatter,
    )
    ev.add_argument("estimate", metavar="EST.csv", help="estimate ('-' for stdin)")
    ev.add_argument("--truth", metavar="TRUTH.csv", help="reference trajectory")
    ev.add_argument("--skip", type=_non_negative, default=5.0, metavar="S",
                    help="leave out the first S seconds while the tracker settles (default: 5)")
    ev.add_argument("--model", metavar="NAME|FILE.toml",
                    help="model whose state columns to read (default: as the files' headers "
                    "say; arm5 with --orientation)")
    ev.add_argument("--orientation", action="store_true",
                    help="also print each sensor's orientation error (its segment's, by "
                    "forward kinematics of the joint angles), split into inclination and "
                    "heading about the model's vertical")
    from limbtrack.cli_real import add_commands, add_reference_options

    add_reference_options(ev)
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
    _add_experiment(commands)
    add_commands(commands)
    return parser


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not at least 1")
    return value


def _add_experiment(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from limbtrack.experiment import ESTIMATORS, SWEEPS, TWICE
    from limbtrack.simulation import SCENARIOS

    exp = commands.add_parser(
        "experiment",
        help="Monte Carlo experiments on simulated recordings",
        description=_wrap("Monte Carlo experiments on simulated recordings. 'synthetic' is the "
        "seed paper's test: accuracy (Table I), consistency (NEES) and sweeps."),
        epilog="example:\n  limbtrack experiment synthetic --runs 10 --sweep-noise",
        formatter_class=_Formatter,
    )
    exp.set_defaults(run=_experiment_missing)
    exp_commands = exp.add_subparsers(dest="experiment_command", metavar="synthetic")
    syn = exp_commands.add_parser(
        "synthetic",
        help="the seed's synthetic test: Table I, NEES, sweeps",
        description=_wrap("Simulate --runs recordings (run i with seed --seed + i), track each "
        "with every estimator, and print as Markdown: the RMSE of q, dq and ddq averaged over "
        "the joints (the seed's Table I) with its spread across runs, the RMSE per joint, and "
        "the consistency of the reported uncertainty (NEES against its chi-square band). "
        "Each --sweep-NAME repeats the experiment over a list of values of one setting (its "
        "default list when none is given), the same seeds at every value. A progress bar is "
        "shown on standard error when it is a terminal."),
        epilog="examples:\n"
        "  limbtrack experiment synthetic\n"
        "  limbtrack experiment synthetic --output-dir out --figures out\n"
        "  limbtrack experiment synthetic --sweep-noise --sweep-rate 50,100,200\n"
        "  limbtrack experiment synthetic --scenario static --sweep-jerk --seed 100",
        formatter_class=_Formatter,
    )
    _add_model(syn)
    syn.add_argument("--runs", type=_count, default=10, metavar="N",
                     help="simulated recordings per condition (default: 10)")
    syn.add_argument("--seed", type=int, default=0,
                     help="seed of the first run; run i uses seed + i (default: 0)")
    syn.add_argument("--scenario", default="paper", choices=list(SCENARIOS),
                     help="motion to simulate (default: paper, seed eq. 30)")
    syn.add_argument("--duration", type=_positive, default=60.0, metavar="S",
                     help="length of each recording, s (default: 60)")
    syn.add_argument("--rate", type=_positive, default=100.0, metavar="HZ",
                     help="sampling rate, Hz (default: 100)")
    syn.add_argument("--gamma", type=_positive, default=0.5, metavar="RAD_S",
                     help="speed of the paper motion, rad/s (default: 0.5)")
    syn.add_argument("--noise-scale", type=_positive, default=1.0, metavar="X",
                     help="sensor noise as a multiple of the model's, in the recordings and "
                     "as told to the trackers (default: 1)")
    syn.add_argument("--assumed-noise-scale", type=_positive, default=1.0, metavar="X",
                     help="the trackers' sensor noise as a multiple of the true noise "
                     "(default: 1)")
    syn.add_argument("--gyr-bias", type=_non_negative, default=0.0, metavar="STD",
                     help="std of a constant gyroscope bias per sensor, rad/s, not modelled by "
                     "the trackers (default: 0)")
    syn.add_argument("--init-error", type=_non_negative, metavar="RAD",
                     help="start the trackers this far from the true joint angles instead of "
                     "fitting the first samples")
    syn.add_argument("--process-noise", type=_positive, metavar="PSD",
                     help="the trackers' white-jerk spectral density, rad^2/s^5 (default: the "
                     "model's)")
    syn.add_argument("--estimators", type=_names, default=list(ESTIMATORS), metavar="NAME,...",
                     help=f"estimators to compare (default: {','.join(ESTIMATORS)}); "
                     f"{TWICE} adds the UKF given the readings s2s1s2 uses twice")
    syn.add_argument("--skip", type=_non_negative, default=0.0, metavar="S",
                     help="leave out the first S seconds of each run from every statistic "
                     "(default: 0, the whole recording as in the seed)")
    syn.add_argument("--jobs", type=_count, metavar="N",
                     help="tracker runs at once (default: one per core)")
    for sweep in SWEEPS.values():
        values = ",".join(f"{v:g}" for v in sweep.values)
        syn.add_argument(
            f"--sweep-{sweep.name}", type=_numbers, nargs="?", const=list(sweep.values),
            metavar="V,...", help=f"sweep {sweep.label} (default values: {values})",
        )
    syn.add_argument("--output-dir", metavar="DIR",
                     help="write NAME.md (the tables) and NAME_<table>.csv (the numbers, "
                     "including every run's) into DIR")
    syn.add_argument("--figures", metavar="DIR",
                     help="write the figures as NAME_<figure>.png into DIR (needs matplotlib)")
    syn.add_argument("--name", default="synthetic",
                     help="start of the output file names (default: synthetic)")
    syn.set_defaults(run=_experiment_synthetic)


def _add_model(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--model", default="arm5", metavar="NAME|FILE.toml",
                        help="builtin model name or TOML model file (default: arm5)")


def _check_output(path: str | None, *inputs: str | None, clash: str = "") -> None:
    """Refuse an output that cannot be written before doing the work, not after, and one
    that is one of ``inputs`` (the same file by another path or a hard link): the atomic
    write would replace that file with the result, and the input would be lost."""
    from limbtrack.io import same_file

    if path is None or path == "-":
        return
    if os.path.isdir(path):
        raise IsADirectoryError(21, "Is a directory", path)
    if not os.path.isdir(os.path.dirname(os.path.realpath(path))):
        raise FileNotFoundError(2, "No such file or directory", path)
    for source in inputs:
        if source is not None and source != "-" and same_file(path, source):
            raise ValueError(f"{path} is the same file as {source}: {clash}")


def _simulate(args: argparse.Namespace) -> int:
    from limbtrack.io import save_recording, save_truth
    from limbtrack.simulation import simulate

    _check_output(args.output)
    _check_output(args.truth, args.output, clash="the recording (-o) and its --truth would "
                  "overwrite each other; give them different names")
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
    from limbtrack.tracking import missing_note, track

    many = _many(args)
    if not many:
        _check_output(args.output, args.recordings[0], clash="the estimate would replace the "
                      "recording being tracked; choose another output name")
    algorithm = args.algorithm
    if args.schedule is not None:
        if algorithm not in (None, "schedule"):
            raise _UsageError(f"--schedule needs --algorithm schedule, not {algorithm}")
        algorithm = "schedule"
    elif algorithm == "schedule":
        raise _UsageError("--algorithm schedule needs --schedule SENSOR,...")
    if args.init_state is not None and args.init is not None:
        raise _UsageError("--init-state is the starting state; leave out --init")
    init_std = args.init_std or {}
    if "bias" in init_std and args.gyr_bias_walk == 0:
        raise _UsageError("--init-std bias: --gyr-bias-walk 0 leaves out the bias states")
    model = _tracked_model(args, load_model(args.model))
    params = TrackerParams(
        process_noise=args.process_noise, gyr_noise=args.gyr_noise,
        acc_noise=args.acc_noise, mag_noise=args.mag_noise,
        sensor_noise=_noise_table(args.noise), schedule=args.schedule,
        reapply=args.reapply, init=args.init, init_window=args.init_window,
        x0=_start(model, args.init_state),
        init_std=[init_std[k] for k in ("q", "dq", "ddq")] if "q" in init_std else None,
        gyr_bias_std=init_std.get("bias"), gate=args.gate, missing=args.missing,
        gyr_bias_walk=args.gyr_bias_walk, latency=args.latency,
        magnetometer=args.magnetometer, field_time_constant=args.field_time_constant,
    )
    if args.field_time_constant is not None and args.magnetometer != "heading":
        raise _UsageError("--field-time-constant goes with --magnetometer heading")
    # Before any recording is read: a mistake here would fail every file of a batch alike.
    params.check_model(model)
    if args.schedule is not None:
        unknown = [s for s in args.schedule if s not in model.sensor_names]
        if unknown:
            raise ValueError(
                f"--schedule: model {model.name!r} has no sensor {', '.join(unknown)}; its "
                f"sensors are {', '.join(model.sensor_names)}"
            )
    if many:
        return _track_many(args, model, algorithm or "s2s1s2", params)
    recording = load_recording(args.recordings[0], model, missing=args.missing)
    note = missing_note(recording)
    if note:
        print(f"limbtrack: {note}", file=sys.stderr)
    estimate = track(model, recording, algorithm or "s2s1s2", params, progress=True,
                     strict=args.strict)
    # The readings' memory goes back before the estimate is written: an hour's recording is
    # a fifth of the peak.
    del recording
    save_estimate(args.output or "-", estimate)
    return 0


def _many(args: argparse.Namespace) -> bool:
    """Whether ``track`` is given a batch: estimates into files of their own, one per
    recording, never to standard output."""
    return len(args.recordings) > 1 or os.path.isdir(args.recordings[0]) or args.suffix is not None


def _tracked_model(args: argparse.Namespace, model: Model) -> Model:
    """The model less the channels --ignore, --no-acc and --no-mag leave out."""
    from limbtrack.spec import without_channels

    ignore = list(args.ignore or [])
    for flag, channel in ((args.no_acc, "acc"), (args.no_mag, "mag")):
        if flag:
            ignore += [f"{s}_{channel}" for s in model.sensor_names if channel in model.channels(s)]
    return without_channels(model, ignore) if ignore else model


def _noise_table(entries: list[tuple[str, str, float]]) -> dict[str, dict[str, float]] | None:
    table: dict[str, dict[str, float]] = {}
    for sensor, channel, std in entries:
        if channel in table.setdefault(sensor, {}):
            raise _UsageError(f"--noise {sensor}.{channel} is given twice")
        table[sensor][channel] = std
    return table or None


def _start(model: Model, angles: list[float] | None) -> list[float] | None:
    """The state --init-state gives: the joint angles, at rest."""
    if angles is None:
        return None
    n = model.n_joints
    if len(angles) != n:
        raise ValueError(
            f"--init-state: model {model.name!r} has {n} joints ({', '.join(model.joint_names)}), "
            f"got {len(angles)} angles"
        )
    return [*angles, *[0.0] * (2 * n)]


def _track_many(
    args: argparse.Namespace, model: Model, algorithm: str, params: TrackerParams
) -> int:
    from tqdm import tqdm

    from limbtrack.batch import expand_inputs, output_paths, track_files

    if "-" in args.recordings:
        raise _UsageError("standard input ('-') is tracked only on its own, without --suffix")
    suffix = _ESTIMATE_SUFFIX if args.suffix is None else args.suffix
    if not suffix or os.sep in suffix or (os.altsep and os.altsep in suffix):
        raise _UsageError(f"--suffix {suffix!r} is not a file name ending")
    if args.output == "-":
        raise _UsageError("several estimates cannot go to standard output; give -o DIR")
    sources = expand_inputs(args.recordings, suffix)
    outputs = output_paths(sources, args.output, suffix)
    if args.output is not None:
        if os.path.exists(args.output) and not os.path.isdir(args.output):
            raise NotADirectoryError(20, "Not a directory (several estimates need a folder)",
                                     args.output)
        os.makedirs(args.output, exist_ok=True)
    failed = []
    # disable=None: the bar shows only when standard error is a terminal.
    with tqdm(total=len(sources), unit="file", desc="tracking", disable=None,
              file=sys.stderr, leave=False) as bar:
        for result in track_files(sources, outputs, model, algorithm, params, args.jobs,
                                  strict=args.strict):
            for note in result.notes:
                bar.write(f"limbtrack: {note}", sys.stderr)
            if result.ok:
                bar.write(f"{result.source} -> {result.output}: {result.samples} samples "
                          f"({result.duration:.1f} s) in {result.seconds:.2f} s", sys.stdout)
            else:
                failed.append(result.source)
                bar.write(f"limbtrack: error: {result.error}", sys.stderr)
            bar.update()
    tracked = len(sources) - len(failed)
    print(f"{tracked} of {len(sources)} recordings tracked"
          + (f"; failed: {', '.join(failed)}" if failed else ""))
    return 2 if failed else 0


def _evaluate(args: argparse.Namespace) -> int:
    from limbtrack.evaluation import evaluate, evaluate_orientation
    from limbtrack.io import load_truth
    from limbtrack.model import load_model

    if (args.truth is None) == (args.reference is None):
        raise _UsageError("give the reference as --truth TRUTH.csv or --reference REF")
    if args.reference is not None:
        if args.orientation:
            raise _UsageError("--orientation goes with --truth; an orientation --reference is "
                              "scored by orientation anyway")
        from limbtrack.cli_real import evaluate_reference

        return evaluate_reference(args)
    # Forward kinematics needs a model; the joint table alone does not.
    model = load_model(args.model or "arm5") if args.model or args.orientation else None
    if args.estimate == "-" and args.truth == "-":
        raise _UsageError("the estimate and --truth cannot both be read from standard input")
    # Only the state columns are compared, so the estimate's std columns are not required.
    estimate = load_truth(args.estimate, model)
    # Gaps in the reference (an optical system losing its markers) are left out and counted.
    truth = load_truth(args.truth, model, missing="skip")
    print(evaluate(estimate, truth, skip=args.skip))
    if model is not None and args.orientation:
        print()
        print(evaluate_orientation(model, estimate, truth, skip=args.skip))
    return 0


def _models_list(args: argparse.Namespace) -> int:
    from limbtrack.model import load_model, model_names

    for name in model_names():
        model = load_model(name)
        sensors = ", ".join(
            f"{s} ({'+'.join(model.channels(s))})" for s in model.sensor_names
        )
        print(f"{name}\t{model.n_joints} joints; sensors: {sensors}")
    return 0


def _models_show(args: argparse.Namespace) -> int:
    from limbtrack.io import stdout_stream
    from limbtrack.model import load_model

    stdout_stream().write(load_model(args.model).to_toml())
    return 0


def _experiment_missing(args: argparse.Namespace) -> int:
    raise _UsageError("experiment: choose one: synthetic")


def _experiment_synthetic(args: argparse.Namespace) -> int:
    import time

    from limbtrack import experiment

    if args.figures:
        from limbtrack.plots import require_matplotlib

        require_matplotlib()
    for directory in (args.output_dir, args.figures):
        if directory:
            os.makedirs(directory, exist_ok=True)
    condition = experiment.Condition(
        scenario=args.scenario, duration=args.duration, rate_hz=args.rate, gamma=args.gamma,
        noise_scale=args.noise_scale, assumed_noise_scale=args.assumed_noise_scale,
        gyr_bias=args.gyr_bias, init_error=args.init_error, process_noise=args.process_noise,
    )
    requested = [
        (sweep, values)
        for sweep, values in (
            (sweep, getattr(args, "sweep_" + sweep.name.replace("-", "_")))
            for sweep in experiment.SWEEPS.values()
        )
        if values is not None
    ]
    # Settings that cannot be run are reported before minutes of work, not after.
    for sweep, values in requested:
        sweep.conditions(condition, values)
    common = dict(
        runs=args.runs, seed=args.seed, estimators=args.estimators, model=args.model,
        skip=args.skip, jobs=args.jobs, progress=True,
    )
    start = time.perf_counter()
    result = experiment.run_synthetic(condition, keep_example=bool(args.figures), **common)
    sweeps = [
        experiment.run_sweep(sweep, values, base=condition, **common)
        for sweep, values in requested
    ]
    elapsed = time.perf_counter() - start
    tables = experiment.report(result, sweeps)
    sys.stdout.write(experiment.to_markdown(tables))
    if args.output_dir:
        experiment.write_outputs(args.output_dir, tables, args.name)
    if args.figures:
        from limbtrack import plots

        figure = os.path.join(args.figures, args.name)
        plots.plot_tracking(result, f"{figure}_tracking.png")
        plots.plot_errors_over_time(result, f"{figure}_errors.png")
        for s in sweeps:
            plots.plot_sweep(s, f"{figure}_sweep_{s.sweep.name}.png")
    runs = sum(len(r.seeds) * len(r.estimators) for r in [result, *(
        res for s in sweeps for res in s.results)])
    print(f"limbtrack: {runs} tracker runs in {elapsed:.1f} s", file=sys.stderr)
    return 0


class _UsageError(Exception):
    pass


def _show_warning(  # type: ignore[no-untyped-def]
    message, category, filename, lineno, file=None, line=None
) -> None:
    # One line in the command's own voice, not Python's two with the source line.
    print(f"limbtrack: warning: {message}", file=sys.stderr)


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
    from limbtrack.checks import InputWarning
    from limbtrack.io import IgnoredColumnsWarning, Terminated, signals_raise

    try:
        with warnings.catch_warnings(), signals_raise():
            warnings.showwarning = _show_warning
            # Every file's ignored columns, not only the first file's of a process.
            warnings.simplefilter("always", IgnoredColumnsWarning)
            warnings.simplefilter("always", InputWarning)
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
        _interrupted(args, "interrupted")
        return 130
    except Terminated as e:
        _interrupted(args, f"stopped by {e}")
        return 128 + e.signum


def _interrupted(args: argparse.Namespace, how: str) -> None:
    """Say that a result going to standard output is cut short: redirected to a file, it
    ends at a row boundary and would otherwise pass for complete. Outputs named by -o are
    written whole or not at all, and need no word."""
    to_stdout = args.command in ("simulate", "track") and args.output in (None, "-")
    if args.command == "track" and _many(args):
        to_stdout = False
    note = "; the output on standard output is incomplete" if to_stdout else ""
    with contextlib.suppress(OSError, AttributeError):
        print(f"limbtrack: {how}{note}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
