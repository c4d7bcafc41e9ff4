"""Commands for real recordings: ``limbtrack calibrate ...``, ``limbtrack benchmark broad`` and
``limbtrack evaluate EST --reference REF``; registered by :mod:`limbtrack.cli`."""

from __future__ import annotations

import argparse
import math

import numpy as np

from limbtrack.cli import _check_output, _Formatter, _numbers, _positive, _UsageError, _wrap

__all__ = ["add_commands", "evaluate_reference"]


#: Why -o may not name the recording a calibration reads.
_REPLACES_INPUT = (
    "the calibrated recording would replace the recording it is calibrated from; choose "
    "another output name"
)


def _span(text: str) -> tuple[float, float]:
    parts = text.split(":")
    try:
        start, stop = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a time span START:STOP in seconds, e.g. 0:2.5"
        ) from None
    if not stop > start:
        raise argparse.ArgumentTypeError(f"{text!r}: STOP must come after START")
    return start, stop


def _load(path: str, model):  # type: ignore[no-untyped-def]
    """A recording from a CSV file, a BROAD trial (.hdf5) or a qmt .mat file."""
    from limbtrack.io import load_recording
    from limbtrack.readers import load_broad, load_qmt

    lower = path.lower()
    if lower.endswith((".hdf5", ".h5")):
        return load_broad(path).recording
    if lower.endswith(".mat"):
        return load_qmt(path)
    return load_recording(path, model)


def _in_span(recording, span: tuple[float, float] | None, what: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    if span is None:
        return np.ones(len(recording), dtype=bool)
    inside = (recording.t >= span[0]) & (recording.t <= span[1])
    if not inside.any():
        raise ValueError(
            f"{what} {span[0]:g}:{span[1]:g} s holds no sample; the recording spans "
            f"{recording.t[0]:g} to {recording.t[-1]:g} s"
        )
    return inside


def _block(recording, sensor: str, channel: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    name = f"{sensor}_{channel}_x"
    if name not in recording.columns:
        raise ValueError(f"the recording has no {channel!r} readings of sensor {sensor!r}")
    i = recording.columns.index(name)
    return recording.z[:, i : i + 3]


def _sensors_with(recording, channel: str) -> list[str]:  # type: ignore[no-untyped-def]
    return [c[: -len(f"_{channel}_x")] for c in recording.columns if c.endswith(f"_{channel}_x")]


def _rest(recording, sensor: str, span):  # type: ignore[no-untyped-def]
    from limbtrack.calibration import detect_rest

    if span is not None:
        return _in_span(recording, span, "--rest")
    rest = detect_rest(
        recording.t, _block(recording, sensor, "gyr"), _block(recording, sensor, "acc")
    )
    if not rest.any():
        raise ValueError(
            f"no sample of sensor {sensor!r} is at rest; give the still part as --rest START:STOP"
        )
    return rest


def _write_model(model, path: str | None) -> None:  # type: ignore[no-untyped-def]
    from limbtrack.io import open_output

    if path is not None:
        with open_output(path) as f:
            f.write(model.to_toml())


def _gyro_bias(args: argparse.Namespace) -> int:
    from limbtrack.calibration import apply_calibration, gyro_bias
    from limbtrack.io import save_recording
    from limbtrack.model import load_model

    _check_output(args.output, args.recording, clash=_REPLACES_INPUT)
    recording = _load(args.recording, load_model(args.model))
    biases = {}
    for sensor in _sensors_with(recording, "gyr"):
        rest = _rest(recording, sensor, args.rest)
        biases[sensor] = gyro_bias(_block(recording, sensor, "gyr"), rest)
        bias = ", ".join(f"{v:.5f}" for v in biases[sensor])
        print(f"{sensor}: gyroscope bias [{bias}] rad/s from {int(rest.sum())} samples at rest")
    if args.output:
        save_recording(args.output, apply_calibration(recording, gyr_bias=biases))
    return 0


def _mag(args: argparse.Namespace) -> int:
    from limbtrack.calibration import apply_calibration, fit_ellipsoid
    from limbtrack.io import save_recording
    from limbtrack.model import load_model

    _check_output(args.output, args.recording, clash=_REPLACES_INPUT)
    recording = _load(args.recording, load_model(args.model))
    sensors = _sensors_with(recording, "mag")
    if not sensors:
        raise ValueError(f"{args.recording}: no magnetometer readings")
    fits = {}
    for sensor in sensors:
        try:
            fits[sensor] = fit_ellipsoid(_block(recording, sensor, "mag"))
        except ValueError as e:
            raise ValueError(f"{args.recording}: sensor {sensor!r}: {e}") from None
        fit = fits[sensor]
        hard = ", ".join(f"{v:.4g}" for v in fit.hard_iron)
        soft = "; ".join(", ".join(f"{v:.4f}" for v in row) for row in fit.soft_iron)
        print(f"{sensor}: field norm {fit.field_norm:.4g}, hard iron [{hard}], soft iron [{soft}]")
    if args.output:
        save_recording(
            args.output, apply_calibration(recording, mag=fits, normalize_mag=args.normalize)
        )
    return 0


def _field(args: argparse.Namespace) -> int:
    from limbtrack.calibration import estimate_dip, with_dip
    from limbtrack.model import load_model

    _check_output(args.write_model)
    model = load_model(args.model)
    recording = _load(args.recording, model)
    sensors = _sensors_with(recording, "mag")
    if not sensors:
        raise ValueError(f"{args.recording}: no magnetometer readings to estimate the field from")
    sensor = args.sensor or sensors[0]
    rest = _rest(recording, sensor, args.rest)
    mag = _block(recording, sensor, "mag")
    dip = estimate_dip(_block(recording, sensor, "acc"), mag, rest)
    norm = float(np.mean(np.linalg.norm(mag[rest], axis=1)))
    print(
        f"{sensor}: dip {math.degrees(dip):.2f} deg, field norm {norm:.4g} "
        f"({int(rest.sum())} samples at rest)"
    )
    _write_model(with_dip(model, dip), args.write_model)
    return 0


def _mounting(args: argparse.Namespace) -> int:
    from limbtrack.calibration import mounting_from_functional, mounting_from_poses
    from limbtrack.model import load_model
    from limbtrack.orientation import quat_angle
    from limbtrack.spec import with_sensor_rotation

    _check_output(args.write_model)
    model = load_model(args.model)
    if args.sensor not in model.sensor_names:
        raise ValueError(
            f"model {model.name!r} has no sensor {args.sensor!r}; its sensors are "
            f"{', '.join(model.sensor_names)}"
        )
    recording = _load(args.recording, model)
    acc = _block(recording, args.sensor, "acc")
    n = model.n_joints
    zero = [0.0] * n
    if args.npose is not None or args.tpose is not None:
        if args.npose is None or args.tpose is None:
            raise _UsageError("the pose calibration needs both --npose and --tpose")
        t_pose = np.radians(args.tpose_q) if args.tpose_q is not None else None
        if t_pose is None:
            if n < 2:
                raise _UsageError("give the T-pose's joint angles with --tpose-q")
            t_pose = np.zeros(n)
            t_pose[1] = math.pi / 2
        rotation = mounting_from_poses(
            model,
            args.sensor,
            [
                (zero, acc[_in_span(recording, args.npose, "--npose")]),
                (t_pose, acc[_in_span(recording, args.tpose, "--tpose")]),
            ],
        )
    elif args.rest is not None and args.move is not None and args.joint is not None:
        gyr = _block(recording, args.sensor, "gyr")
        rest = _in_span(recording, args.rest, "--rest")
        bias = gyr[rest].mean(axis=0)
        rotation = mounting_from_functional(
            model,
            args.sensor,
            zero,
            acc[rest],
            args.joint,
            gyr[_in_span(recording, args.move, "--move")] - bias,
        )
    else:
        raise _UsageError("give --npose and --tpose, or --rest, --move and --joint")
    quat = ", ".join(f"{v:.6f}" for v in rotation)
    print(
        f"{args.sensor}: rotation (frame_from_sensor) [{quat}], "
        f"{math.degrees(float(quat_angle(rotation))):.2f} deg from the identity"
    )
    _write_model(with_sensor_rotation(model, args.sensor, rotation), args.write_model)
    return 0


def _estimate_orientation(path: str, model):  # type: ignore[no-untyped-def]
    from limbtrack.io import load_truth
    from limbtrack.orientation import earth_from_base, quat_mul, sensor_orientation

    estimate = load_truth(path, model)
    if len(model.sensor_names) != 1:
        raise ValueError(
            f"model {model.name!r} has several sensors; orientation is scored for one-sensor "
            "models such as segment3"
        )
    quat = quat_mul(earth_from_base(model), sensor_orientation(model, estimate.q))
    return estimate, quat


def _on_times(quat: np.ndarray, t: np.ndarray, reference) -> np.ndarray:  # type: ignore[no-untyped-def]
    if len(t) == len(reference) and np.allclose(
        t, reference.t, rtol=0, atol=1e-9 * max(1.0, abs(t[-1]))
    ):
        return quat
    raise ValueError(
        f"the estimate has {len(t)} samples from t = {t[0]:g} s, the reference{_from(reference)} "
        f"{len(reference)} from t = {reference.t[0]:g} s; orientation is scored at the "
        "reference's own sample times"
    )


def _from(reference) -> str:  # type: ignore[no-untyped-def]
    return f" ({reference.source})" if reference.source else ""


def _heading(args: argparse.Namespace) -> int:
    from limbtrack.calibration import heading_offset
    from limbtrack.model import load_model
    from limbtrack.readers import load_reference

    model = load_model(args.model)
    reference = load_reference(args.reference)
    estimate, quat = _estimate_orientation(args.estimate, model)
    quat = _on_times(quat, estimate.t, reference)
    psi = heading_offset(quat, reference.quat, reference.valid)
    print(f"heading offset {math.degrees(psi):.3f} deg: reference = Rz(offset) * estimate")
    return 0


def _is_orientation_reference(path: str) -> bool:
    if path.lower().endswith((".hdf5", ".h5")):
        return True
    if path == "-":
        return False
    with open(path, encoding="utf-8-sig") as f:
        header = f.readline()
    return "qw" in [c.strip() for c in header.split(",")]


def evaluate_reference(args: argparse.Namespace) -> int:
    """``limbtrack evaluate EST --reference REF``: orientation error as BROAD scores it when REF
    is an orientation (a BROAD trial or a t,qw,qx,qy,qz CSV), joint-angle RMSE and correlation
    after time alignment when REF is a joint trajectory."""
    if _is_orientation_reference(args.reference):
        return _evaluate_orientation(args)
    return _evaluate_joint_angles(args)


def _evaluate_orientation(args: argparse.Namespace) -> int:
    from limbtrack.broad import score_orientation
    from limbtrack.model import load_model
    from limbtrack.readers import load_reference

    model = load_model(args.model or "segment3")
    reference = load_reference(args.reference)
    estimate, quat = _estimate_orientation(args.estimate, model)
    quat = _on_times(quat, estimate.t, reference)
    magnetometer = "mag" in model.channels(model.sensor_names[0])
    align = args.align_heading or not magnetometer
    print(score_orientation(quat, reference, align_heading_first=align))
    return 0


def _evaluate_joint_angles(args: argparse.Namespace) -> int:
    from limbtrack.alignment import evaluate_aligned
    from limbtrack.io import load_truth
    from limbtrack.model import load_model

    model = load_model(args.model) if args.model else None
    estimate = load_truth(args.estimate, model)
    reference = load_truth(args.reference, model)
    evaluation, offset = evaluate_aligned(estimate, reference, max_lag=args.max_lag, skip=args.skip)
    print(f"time offset {offset * 1e3:.1f} ms (estimate behind reference)")
    print(evaluation)
    return 0


def _benchmark_broad(args: argparse.Namespace) -> int:
    from limbtrack.broad import BroadSettings, benchmark_and_report, trial_files

    _check_output(args.out)
    settings = BroadSettings(model=args.model)
    benchmark_and_report(trial_files(args.path), settings, args.plots, args.out)
    return 0


def _missing(name: str, choices: str):  # type: ignore[no-untyped-def]
    def run(args: argparse.Namespace) -> int:
        raise _UsageError(f"{name}: choose one: {choices}")

    return run


def add_commands(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``calibrate`` and ``benchmark``."""
    cal = commands.add_parser(
        "calibrate",
        help="calibrate real sensors: gyroscope bias, magnetometer, field, mounting, heading",
        description=_wrap(
            "Estimate what differs between real sensors and the model. Recordings "
            "are CSV files, BROAD trials (.hdf5) or qmt .mat files; times are "
            "the recording's own, in seconds."
        ),
        epilog="examples:\n"
        "  limbtrack calibrate gyro-bias rec.csv --rest 0:2 -o rec-unbiased.csv\n"
        "  limbtrack calibrate mag rec.csv --model segment3 -o rec-mag.csv\n"
        "  limbtrack calibrate field trial.hdf5 --model segment3 --write-model local.toml\n"
        "  limbtrack calibrate mounting rec.csv --sensor forearm --npose 0:2 --tpose 5:7 "
        "--write-model arm.toml\n"
        "  limbtrack calibrate mounting rec.csv --sensor forearm --rest 0:1 --move 16:20 "
        "--joint q4\n"
        "  limbtrack calibrate heading est.csv --reference trial.hdf5 --model segment3-nomag",
        formatter_class=_Formatter,
    )
    cal.set_defaults(run=_missing("calibrate", "gyro-bias, mag, field, mounting, heading"))
    steps = cal.add_subparsers(dest="calibrate_command", metavar="STEP")

    def step(name: str, help_text: str, run) -> argparse.ArgumentParser:  # type: ignore[no-untyped-def]
        p = steps.add_parser(
            name, help=help_text, description=_wrap(help_text + "."), formatter_class=_Formatter
        )
        p.set_defaults(run=run)
        return p

    def recording_args(p: argparse.ArgumentParser, default_model: str = "arm5") -> None:
        p.add_argument("recording", metavar="REC", help="recording (.csv, .hdf5 or .mat)")
        p.add_argument(
            "--model",
            default=default_model,
            metavar="NAME|FILE.toml",
            help=f"model whose columns a CSV recording has (default: {default_model})",
        )

    gb = step("gyro-bias", "Gyroscope bias of every sensor from samples at rest", _gyro_bias)
    recording_args(gb)
    gb.add_argument(
        "--rest",
        type=_span,
        metavar="START:STOP",
        help="the still part (default: found by rest detection)",
    )
    gb.add_argument("-o", "--output", metavar="OUT.csv", help="write the recording less the bias")

    mg = step("mag", "Magnetometer hard and soft iron by an ellipsoid fit", _mag)
    recording_args(mg, "segment3")
    mg.add_argument("-o", "--output", metavar="OUT.csv", help="write the corrected recording")
    mg.add_argument(
        "--normalize",
        action="store_true",
        help="with -o, write unit field directions (for a unit-free model field)",
    )

    fd = step(
        "field",
        "Dip of the local field below the horizontal, from the angle between "
        "accelerometer and magnetometer at rest",
        _field,
    )
    recording_args(fd, "segment3")
    fd.add_argument("--sensor", help="sensor to use (default: the first with a magnetometer)")
    fd.add_argument(
        "--rest",
        type=_span,
        metavar="START:STOP",
        help="the still part (default: found by rest detection)",
    )
    fd.add_argument(
        "--write-model",
        metavar="OUT.toml",
        help="write the model with its field turned to this dip",
    )

    mt = step(
        "mounting",
        "Rotation of a sensor on its segment, from an N-pose and a T-pose or "
        "from rest plus a movement of one joint",
        _mounting,
    )
    recording_args(mt)
    mt.add_argument("--sensor", required=True, help="the sensor to calibrate")
    mt.add_argument("--npose", type=_span, metavar="START:STOP", help="still in the N-pose (q = 0)")
    mt.add_argument("--tpose", type=_span, metavar="START:STOP", help="still in the T-pose")
    mt.add_argument(
        "--tpose-q",
        type=_numbers,
        metavar="DEG,...",
        help="joint angles of the T-pose, degrees (default: 90 on the second joint, "
        "arm5's abduction, 0 elsewhere)",
    )
    mt.add_argument("--rest", type=_span, metavar="START:STOP", help="still at q = 0")
    mt.add_argument(
        "--move",
        type=_span,
        metavar="START:STOP",
        help="a movement of --joint alone, out in its positive direction and back",
    )
    mt.add_argument("--joint", help="the joint moved during --move, e.g. q4")
    mt.add_argument(
        "--write-model", metavar="OUT.toml", help="write the model with this sensor's rotation"
    )

    hd = step(
        "heading",
        "Rotation about the vertical between an estimate's earth frame and a "
        "reference's (e.g. the optical frame)",
        _heading,
    )
    hd.add_argument("estimate", metavar="EST.csv", help="estimate of a one-sensor model")
    hd.add_argument(
        "--reference",
        required=True,
        metavar="REF",
        help="orientation reference: BROAD trial (.hdf5) or t,qw,qx,qy,qz CSV",
    )
    hd.add_argument(
        "--model",
        default="segment3-nomag",
        metavar="NAME|FILE.toml",
        help="model of the estimate (default: segment3-nomag)",
    )

    bench = commands.add_parser(
        "benchmark",
        help="run limbtrack and VQF side by side on BROAD",
        description=_wrap(
            "Benchmarks on real recordings. 'broad' runs limbtrack and VQF on "
            "every BROAD trial (*.hdf5) in PATH and prints the orientation RMSE of "
            "both per trial (needs h5py and vqf: pip install "
            "'limbtrack[data,benchmark]')."
        ),
        epilog="example:\n  limbtrack benchmark broad data_hdf5 --out broad.csv --plots plots",
        formatter_class=_Formatter,
    )
    bench.set_defaults(run=_missing("benchmark", "broad"))
    benches = bench.add_subparsers(dest="benchmark_command", metavar="broad")
    br = benches.add_parser(
        "broad",
        help="BROAD orientation benchmark",
        description=_wrap("limbtrack and VQF on every BROAD trial in PATH."),
        formatter_class=_Formatter,
    )
    br.add_argument("path", metavar="PATH", help="folder with the BROAD trials (*.hdf5)")
    br.add_argument("--out", metavar="FILE.csv", help="write one row per trial")
    br.add_argument("--plots", metavar="DIR", help="write one error-over-time plot per trial")
    br.add_argument(
        "--model",
        default="segment3",
        help="segment3 (with magnetometer, default) or segment3-nomag",
    )
    br.set_defaults(run=_benchmark_broad)


def add_reference_options(parser: argparse.ArgumentParser) -> None:
    """The options ``evaluate`` takes for ``--reference``."""
    parser.add_argument(
        "--reference",
        metavar="REF",
        help="orientation reference (BROAD .hdf5, or t,qw,qx,qy,qz CSV) or joint "
        "trajectory on another clock (aligned by cross-correlation)",
    )
    parser.add_argument(
        "--max-lag",
        type=_positive,
        default=1.0,
        metavar="S",
        help="with a joint --reference: largest clock offset searched (default: 1)",
    )
    parser.add_argument(
        "--align-heading",
        action="store_true",
        help="with an orientation --reference: align the heading first (done "
        "anyway for a model without magnetometer)",
    )
