"""``limbtrack track``: estimates of one recording, or of many in parallel."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from limbtrack._core import Model
    from limbtrack.tracking.params import TrackerParams
from limbtrack.cli.common import (
    UsageError,
    add_model,
    check_writes,
    command,
    count,
    model_input,
    names,
    non_negative,
    numbers,
    one_or_list,
    positive,
    positive_or_inf,
    probability,
    span,
)

#: What `track` puts in place of a recording's .csv to name its estimate.
_ESTIMATE_SUFFIX = ".est.csv"


def _sensor_noise(text: str) -> tuple[str, str, float]:
    from limbtrack.io.recording import CHANNELS

    where, _, value = text.partition("=")
    sensor, _, channel = where.strip().rpartition(".")
    if not value or not sensor or channel not in CHANNELS:
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected SENSOR.CHANNEL=STD with CHANNEL gyr, acc or mag, e.g. "
            "forearm.mag=0.5"
        )
    return sensor, channel, positive(value.strip())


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
        out[key] = positive(value)
    given = [k for k in _INIT_STD_KEYS[:3] if k in out]
    if given and len(given) != 3:
        raise argparse.ArgumentTypeError(
            f"{text!r}: give q, dq and ddq together (the tracker replaces all three)"
        )
    return out


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``track``."""
    trk = command(
        commands,
        "track",
        help="estimate joint angles from a recording",
        description=("Estimate the joint state (angle, velocity, acceleration and their "
        "standard deviations) at every sample of a recording. Noise levels left out take "
        "the tracker's defaults. A recording file tracked into a CSV or Parquet file is read "
        "a block at a time, twice (its checks, then the tracking), and the estimate written "
        "as it comes, so memory does not grow with its length. A progress bar, with the "
        "share done and the time left, is shown on standard error when it is a terminal, and "
        "stays as a line at the end. Several recordings, or a folder of them (its *.csv files "
        "or those --glob matches, less those ending in the suffix (earlier estimates), those "
        "--exclude matches and those whose header is no recording of the model, such as a "
        "truth, each named on standard error), are tracked in parallel, each into a file "
        "<name><suffix> of its own in the folder -o or beside the recording, with a line per "
        "file; a file that fails is reported and the others go on, and the exit status is "
        "then 2."),
        epilog="examples:\n  limbtrack track rec.csv -o est.csv\n"
        "  limbtrack track rec.csv -o est.mot\n"
        "  limbtrack track rec.csv --algorithm ukf --acc-noise 0.5 -o est.csv\n"
        "  limbtrack track rec.csv --schedule forearm,upperarm,forearm --reapply add\n"
        "  limbtrack track rec.csv --missing skip --no-mag --noise forearm.acc=0.5\n"
        "  limbtrack track rec.csv --init-state 0,0.3,0,1.2,0 --init-std q=0.05,dq=0.5,ddq=5\n"
        "  limbtrack track rec.csv --smooth -o est.csv\n"
        "  limbtrack track rec.csv --lag 0.1 -o est.csv\n"
        "  cat rec.csv | limbtrack track - > est.csv\n"
        "  limbtrack track recordings/ -o estimates/\n"
        "  limbtrack track day1/ --glob '**/*.csv' --exclude '*_calib.csv' -o estimates/\n"
        "  limbtrack track day1/*.csv day2/*.csv --suffix .ukf.csv --algorithm ukf\n"
        "  limbtrack track recordings/ -o estimates/ --scheduler tcp://10.0.0.5:8786",
    )
    trk.add_argument("recordings", nargs="+", metavar="REC.csv",
                     help="recording to track ('-' for stdin), or several, or folders of them")
    add_model(trk)
    add_tracker_options(trk)
    smoothing = trk.add_mutually_exclusive_group()
    smoothing.add_argument("--smooth", action="store_true",
                           help="offline smoothing: every estimate from the whole recording, "
                           "the readings after its sample as well as before (same columns)")
    smoothing.add_argument("--lag", type=non_negative, metavar="S",
                           help="fixed-lag smoothing: every estimate from the readings up to S "
                           "seconds after its sample, as they would have come; default 0 "
                           "(none)")
    trk.add_argument("--smooth-memory", type=positive, metavar="MB",
                     help="with --smooth: memory for the filter's moments (default 100); a "
                     "longer recording is smoothed in segments, each recomputed in the "
                     "backward pass, with the same result; with --lag: the most its window "
                     "may take (a longer lag is refused)")
    trk.add_argument("--em-iterations", type=count, metavar="N",
                     help="with --smooth: estimate each joint's jerk density (the process "
                     "noise) from the smoothed recording by N rounds of expectation "
                     "maximization first, each one more smoothing (5 is plenty)")
    trk.add_argument("--calibrate", action="store_true",
                     help="first turn each sensor on its segment to what the recording's "
                     "motion shows (as 'calibrate model' does), then track with that model; "
                     "one recording")
    trk.add_argument("--write-model", metavar="OUT.toml",
                     help="with --calibrate: write the calibrated model")
    add_pose_options(trk)
    trk.add_argument("-o", "--output", metavar="EST.csv|DIR",
                     help="where to write the estimate (default: standard output): CSV, or "
                     "by the extension Parquet (.parquet), OpenSim's joint angles in degrees "
                     "(.mot) or OpenSense's sensor orientations (.sto); for "
                     "several recordings, the folder for their estimates (created if needed; "
                     "default: beside each recording)")
    trk.add_argument("--suffix", metavar="SUFFIX",
                     help="name of each estimate: the recording's name with .csv replaced by "
                     f"SUFFIX (default: {_ESTIMATE_SUFFIX}); also for a single recording")
    trk.add_argument("--glob", metavar="PATTERN",
                     help="the files of a folder to track, e.g. 'trial_*.csv' or '**/*.csv' "
                     "(with its subfolders; default: *.csv, in any case)")
    trk.add_argument("--exclude", action="append", default=[], metavar="PATTERN",
                     help="leave out the files of a folder whose path in it matches, e.g. "
                     "'*_calib.csv'; repeatable")
    trk.add_argument("--jobs", type=count, metavar="N",
                     help="recordings tracked at once (default: one per core)")
    trk.add_argument("--scheduler", metavar="ADDRESS",
                     help="track the recordings on the Dask cluster of this scheduler (e.g. "
                     "tcp://10.0.0.5:8786; needs limbtrack[cluster]), one task per file, in "
                     "place of local worker processes; the workers must see the files under "
                     "the same absolute paths")
    trk.add_argument("--strict", action="store_true",
                     help="a channel the input checks find implausible (an accelerometer or "
                     "magnetometer reading zeros or far from gravity or the field, a stuck "
                     "or clipped sensor) is an error; by default it is left out with a "
                     "warning")
    trk.set_defaults(run=_track)


def add_tracker_options(parser: argparse.ArgumentParser) -> None:
    """The tracker's options, which ``track`` and ``live`` share (read by
    :func:`tracker_settings`)."""
    from limbtrack._core import DEFAULT_INIT_WINDOW

    parser.add_argument(
        "--algorithm", choices=["ukf", "s2s1", "s2s1s2", "s2s1s2-replace", "schedule"],
        help="estimator (default: s2s1 on a tree model, whose sensors sit on branches "
        "as on a body; s2s1s2 on a chain; schedule when --schedule is given). On any "
        "number of sensors s2s1 is the leaf-to-root sweep: one message per sensor, from "
        "the sensor with the most joints above it to the one with the fewest (ties in "
        "model order); s2s1s2 then sweeps back to the leaf, updating with every sensor but "
        "the last once more",
    )
    parser.add_argument("--schedule", type=names, metavar="SENSOR,...",
                     help="sensors to update with in turn at each sample, e.g. "
                     "forearm,upperarm,forearm")
    parser.add_argument("--reapply", choices=["add", "replace"],
                     help="a sensor met again in the schedule adds its information once more "
                     "or replaces its earlier update (default: add)")
    parser.add_argument("--init", choices=["samples", "zero"],
                     help="start from the first samples or from the zero pose (default: "
                     "samples)")
    parser.add_argument("--init-window", type=positive, metavar="S",
                     help="length of the start used by --init samples, s (default: "
                     f"{DEFAULT_INIT_WINDOW:g})")
    parser.add_argument("--init-state", type=numbers, metavar="Q1,...,QN",
                     help="start from these joint angles, rad, at rest (dq = ddq = 0), in "
                     "place of --init")
    parser.add_argument("--init-std", type=_init_std, metavar="q=STD,dq=STD,ddq=STD,bias=STD",
                     help="standard deviations of the starting state: joint angle, velocity "
                     "and acceleration (rad, rad/s, rad/s^2; the three together) and "
                     "gyroscope bias (rad/s); either group alone (default: q=0.1, or 0.5 "
                     "from the zero pose or --init-state, dq=1, ddq=5, bias=0.05)")
    parser.add_argument("--process-noise", type=one_or_list(positive), metavar="PSD[,...]",
                     help="white-jerk spectral density driving the joints, rad^2/s^5: one "
                     "for all joints or one per joint (default: the model's)")
    parser.add_argument("--gyr-noise", type=positive, metavar="STD",
                     help="gyroscope noise std, rad/s (default: the model's)")
    parser.add_argument("--acc-noise", type=positive, metavar="STD",
                     help="accelerometer noise std, m/s^2 (default: the model's)")
    parser.add_argument("--mag-noise", type=positive, metavar="STD",
                     help="magnetometer noise std, unit-free (default: the model's)")
    parser.add_argument("--noise", type=_sensor_noise, action="append", default=[],
                     metavar="SENSOR.CHANNEL=STD",
                     help="noise std of one sensor's channel (gyr, acc or mag), over "
                     "--gyr/acc/mag-noise, e.g. forearm.mag=0.5; repeatable")
    parser.add_argument("--ignore", type=names, action="extend", metavar="SENSOR_CHANNEL,...",
                     help="track without these channels, e.g. forearm_mag,upperarm_acc: their "
                     "columns are left out of the recording, with a warning")
    parser.add_argument("--no-acc", action="store_true",
                     help="track without any accelerometer (as --ignore of each)")
    parser.add_argument("--no-mag", action="store_true",
                     help="track without any magnetometer (as --ignore of each)")
    parser.add_argument("--missing", choices=["error", "skip"], default="error",
                     help="an empty or NaN reading is an error (default), or its channel "
                     "(3 axes) is left out of that sample's update (skip); track reports the "
                     "number of readings left out")
    parser.add_argument("--gate", type=probability, metavar="P",
                     help="leave out an accelerometer or magnetometer reading whose innovation "
                     "fails a chi-square test passed by a consistent reading with probability P "
                     "(e.g. 0.9999); default: the magnetometers alone are tested, at 0.999")
    parser.add_argument("--no-gate", action="store_true",
                     help="let every reading into the update (no innovation gate)")
    parser.add_argument("--gyr-bias-walk", type=float, metavar="RATE",
                     help="random walk of the gyroscope bias estimated per sensor, "
                     "rad/s/sqrt(s) (default 1e-4); 0: no bias states, as in the paper")
    parser.add_argument("--latency", type=float, metavar="S",
                     help="how long the readings lag the motion, s (sensor filtering, clock "
                     "offset): estimates are predicted this far ahead; default 0")
    parser.add_argument("--magnetometer", choices=["vector", "heading"],
                     help="read magnetometers as the model's field vector (default) or as a "
                     "heading only, in each sensor's own field measured at the start, with "
                     "readings of implausible strength or dip left out as disturbances: a "
                     "disturbed or uneven field can then turn the chain but not tilt it")
    parser.add_argument("--field-time-constant", type=positive_or_inf, metavar="S",
                     help="with --magnetometer heading: how fast each sensor's own field "
                     "follows what its magnetometer reads at the tracked posture, s "
                     "(default 10; inf keeps the start's)")
    base = parser.add_mutually_exclusive_group()
    base.add_argument("--free-base", action="store_true", default=None,
                      help="the chain's base translates (a hand-held or carried root): its "
                      "translation is estimated, and the acceleration all accelerometers "
                      "share is not read as a tilt (default: as the model's [base] free says)")
    base.add_argument("--fixed-base", action="store_false", dest="free_base",
                      help="hold the base still, whatever the model says")
    parser.add_argument("--base-excursion", type=positive, metavar="M",
                        help="with a free base: std of its position about its mean, m "
                        "(default: the model's, else 0.3)")
    parser.add_argument("--base-acceleration", type=positive, metavar="M_S2",
                        help="with a free base: std of its acceleration, m/s^2 (default: the "
                        "model's, else 3)")


def _track(args: argparse.Namespace) -> int:
    from limbtrack.tracking.pipeline import track_file

    if (args.glob is not None or args.exclude) and not any(map(os.path.isdir, args.recordings)):
        raise UsageError("--glob and --exclude choose the files of a folder; give one")
    batch = many(args)
    if (args.write_model is not None or args.pose is not None) and not args.calibrate:
        raise UsageError("--write-model and --pose belong to --calibrate; give --calibrate")
    if args.calibrate and (batch or args.recordings[0] == "-"):
        raise UsageError("--calibrate calibrates from one recording file; give one, or "
                         "calibrate with 'calibrate model' and track the others with its model")
    if not batch:
        check_writes([("the estimate", args.output), ("the calibrated model", args.write_model)],
                     [("the recording", args.recordings[0]), model_input(args.model)])
    if args.smooth_memory is not None and not (args.smooth or args.lag):
        raise UsageError("--smooth-memory sizes what --smooth or --lag keeps; give one with it")
    if args.em_iterations and not args.smooth:
        raise UsageError("--em-iterations estimates the jerk from the smoothed recording; give "
                         "--smooth with it")
    model, algorithm, params = tracker_settings(args)
    params = dataclasses.replace(params, smooth=args.smooth or None, lag=args.lag,
                                 smooth_memory=args.smooth_memory,
                                 em_iterations=args.em_iterations)
    if batch:
        return _track_many(args, model, algorithm, params)
    if args.scheduler is not None:
        raise UsageError("--scheduler runs a batch: give a folder or several recordings (or "
                         "--suffix)")
    if args.calibrate:
        from limbtrack.body.model import load_model
        from limbtrack.calibration.model import calibrate_recording
        from limbtrack.io.recording import load_recording

        recording = load_recording(args.recordings[0], model, missing=args.missing or "error")
        calibrated = calibrate_recording(load_model(args.model), model, recording,
                                         args.write_model, algorithm, params,
                                         held_pose(args, model, recording))
        model = _tracked_model(args, calibrated)
    track_file(model, args.recordings[0], args.output or "-", algorithm, params, progress=True,
               strict=args.strict, notes=lambda note: print(f"limbtrack: {note}", file=sys.stderr))
    return 0


def add_pose_options(parser: argparse.ArgumentParser) -> None:
    """A pose held still, which sets what the motion leaves open of the sensors' rotations
    (read by :func:`held_pose`)."""
    parser.add_argument("--pose", type=numbers, metavar="DEG,...",
                        help="joint angles [deg] held still during --at (e.g. standing, arms "
                        "down), which set the turns the motion leaves open (a hinge's zero)")
    parser.add_argument("--at", type=span, metavar="START:STOP",
                        help="when --pose is held, in the recording's seconds")


def held_pose(args: argparse.Namespace, model: Model, recording):  # type: ignore[no-untyped-def]
    """(angles [rad], samples held) from --pose and --at, or None without them."""
    import numpy as np

    if (args.pose is None) != (args.at is None):
        raise UsageError("--pose and --at go together: the angles held, and when")
    if args.pose is None:
        return None
    if len(args.pose) != model.n_joints:
        raise UsageError(f"--pose: {len(args.pose)} angles for the {model.n_joints} joints of "
                         f"model {model.name!r} ({', '.join(model.joint_names)})")
    held = (recording.t >= args.at[0]) & (recording.t <= args.at[1])
    if not held.any():
        raise ValueError(f"--at {args.at[0]:g}:{args.at[1]:g} s holds no sample; the recording "
                         f"spans {recording.t[0]:g} to {recording.t[-1]:g} s")
    return np.radians(args.pose), held


def tracker_settings(args: argparse.Namespace) -> tuple[Model, str, TrackerParams]:
    """The model (less the channels left out), the algorithm and the settings that the
    options of :func:`add_tracker_options` give; a mistake in them is an error here, before
    any recording is read."""
    from limbtrack.body.model import default_algorithm, load_model
    from limbtrack.tracking.params import TrackerParams

    algorithm = args.algorithm
    if args.schedule is not None:
        if algorithm not in (None, "schedule"):
            raise UsageError(f"--schedule needs --algorithm schedule, not {algorithm}")
        algorithm = "schedule"
    elif algorithm == "schedule":
        raise UsageError("--algorithm schedule needs --schedule SENSOR,...")
    if args.init_state is not None and args.init is not None:
        raise UsageError("--init-state is the starting state; leave out --init")
    init_std = args.init_std or {}
    if "bias" in init_std and args.gyr_bias_walk == 0:
        raise UsageError("--init-std bias: --gyr-bias-walk 0 leaves out the bias states")
    if args.no_gate and args.gate is not None:
        raise UsageError("--no-gate lets every reading in; leave out --gate")
    model = _tracked_model(args, load_model(args.model))
    params = TrackerParams(
        process_noise=args.process_noise, gyr_noise=args.gyr_noise,
        acc_noise=args.acc_noise, mag_noise=args.mag_noise,
        sensor_noise=_noise_table(args.noise), schedule=args.schedule,
        reapply=args.reapply, init=args.init, init_window=args.init_window,
        x0=_start(model, args.init_state),
        init_std=[init_std[k] for k in ("q", "dq", "ddq")] if "q" in init_std else None,
        gyr_bias_std=init_std.get("bias"), gate=args.gate, missing=args.missing,
        gate_modalities=[] if args.no_gate else None,
        gyr_bias_walk=args.gyr_bias_walk, latency=args.latency,
        magnetometer=args.magnetometer, field_time_constant=args.field_time_constant,
        free_base=args.free_base, base_excursion=args.base_excursion,
        base_acceleration=args.base_acceleration,
    )
    sized = args.base_excursion is not None or args.base_acceleration is not None
    if sized and not (args.free_base or (args.free_base is None and model.free_base)):
        raise UsageError("--base-excursion and --base-acceleration size a free base: add "
                         f"--free-base (model {model.name!r} holds its base still)")
    if args.field_time_constant is not None and args.magnetometer != "heading":
        raise UsageError("--field-time-constant goes with --magnetometer heading")
    # Before any recording is read: a mistake here would fail every file of a batch alike.
    params.check_model(model)
    if args.schedule is not None:
        unknown = [s for s in args.schedule if s not in model.sensor_names]
        if unknown:
            raise ValueError(
                f"--schedule: model {model.name!r} has no sensor {', '.join(unknown)}; its "
                f"sensors are {', '.join(model.sensor_names)}"
            )
    return model, algorithm or default_algorithm(model), params


def many(args: argparse.Namespace) -> bool:
    """Whether ``track`` is given a batch: estimates into files of their own, one per
    recording, never to standard output."""
    return len(args.recordings) > 1 or os.path.isdir(args.recordings[0]) or args.suffix is not None


def _tracked_model(args: argparse.Namespace, model: Model) -> Model:
    """The model less the channels --ignore, --no-acc and --no-mag leave out."""
    from limbtrack.body.spec import without_channels

    ignore = list(args.ignore or [])
    for flag, channel in ((args.no_acc, "acc"), (args.no_mag, "mag")):
        if flag:
            ignore += [f"{s}_{channel}" for s in model.sensor_names if channel in model.channels(s)]
    return without_channels(model, ignore) if ignore else model


def _noise_table(entries: list[tuple[str, str, float]]) -> dict[str, dict[str, float]] | None:
    table: dict[str, dict[str, float]] = {}
    for sensor, channel, std in entries:
        if channel in table.setdefault(sensor, {}):
            raise UsageError(f"--noise {sensor}.{channel} is given twice")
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

    from limbtrack.io.formats import BY_EXTENSION
    from limbtrack.io.streams import output_folder
    from limbtrack.tracking.batch import expand_inputs, output_paths, track_files

    if "-" in args.recordings:
        raise UsageError("standard input ('-') is tracked only on its own, without --suffix")
    suffix = _ESTIMATE_SUFFIX if args.suffix is None else args.suffix
    if not suffix or os.sep in suffix or (os.altsep and os.altsep in suffix):
        raise UsageError(f"--suffix {suffix!r} is not a file name ending")
    if args.output == "-":
        raise UsageError("several estimates cannot go to standard output; give -o DIR")
    sources = expand_inputs(args.recordings, suffix, model, args.glob, args.exclude,
                            lambda note: print(f"limbtrack: {note}", file=sys.stderr))
    outputs = output_paths(sources, args.output, suffix)
    if args.output is not None:
        if os.path.exists(args.output) and not os.path.isdir(args.output):
            raise NotADirectoryError(20, "Not a directory (several estimates need a folder)",
                                     args.output)
        if not os.path.exists(args.output) and \
                os.path.splitext(args.output)[1].lower() in BY_EXTENSION:
            raise ValueError(f"{args.output}: several estimates go into a folder, and this is "
                             "a file's name; give a folder (-o DIR) or one recording")
    # parents: -o is made if missing; an estimate beside a recording that is not there fails
    # with that file alone, as a batch's files do.
    check_writes([(f"the estimate of {s}", o) for s, o in zip(sources, outputs, strict=True)],
                 [*(("a recording", s) for s in sources), model_input(args.model)],
                 parents=True)
    if args.output is not None:
        os.makedirs(output_folder(args.output), exist_ok=True)
    if args.scheduler is not None:
        if args.jobs is not None:
            raise UsageError("--jobs sets local worker processes; with --scheduler the "
                             "cluster's workers track the files")
        from limbtrack.tracking.cluster import track_files_on_cluster

        results = track_files_on_cluster(sources, outputs, model, algorithm, params,
                                         args.scheduler, strict=args.strict)
    else:
        results = track_files(sources, outputs, model, algorithm, params, args.jobs,
                              strict=args.strict)
    failed = []
    # disable=None: the bar shows only when standard error is a terminal.
    with tqdm(total=len(sources), unit="file", desc="tracking", disable=None,
              file=sys.stderr, leave=False) as bar:
        for result in results:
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
