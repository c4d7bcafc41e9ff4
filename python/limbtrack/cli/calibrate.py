"""``limbtrack calibrate``: what differs between real sensors and the model."""

from __future__ import annotations

import argparse
import math

import numpy as np

from limbtrack.cli.common import (
    UsageError,
    check_writes,
    choose_one,
    command,
    model_input,
    numbers,
    span,
)
from limbtrack.cli.evaluate import estimate_orientation, on_times
from limbtrack.cli.track import add_pose_options, add_tracker_options, held_pose


def _check_calibrated(args: argparse.Namespace) -> None:
    check_writes([("the calibrated recording", args.output)],
                 [("the recording", args.recording), model_input(args.model)])


def _check_model_update(args: argparse.Namespace) -> None:
    # The model is no input here: the calibrated model written over the file it was read
    # from is an update in place, which --write-model's help offers.
    check_writes([("the calibrated model", args.write_model)],
                 [("the recording", args.recording)])


def _load(path: str, model):  # type: ignore[no-untyped-def]
    """A recording from a CSV file, a BROAD trial (.hdf5) or a qmt .mat file."""
    from limbtrack.io.convert import load_qmt
    from limbtrack.io.formats.broad import load_broad
    from limbtrack.io.recording import load_recording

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
    from limbtrack.calibration.sensors import detect_rest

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


def _rest_noise(model, sensor: str) -> dict[str, float]:  # type: ignore[no-untyped-def]
    """What :func:`~limbtrack.calibration.sensors.gyro_bias` takes rest to look like on ``sensor``:
    the model's noise, the sensor's own where it sets one, and its gravity."""
    from limbtrack.body.spec import model_spec

    spec = model_spec(model)
    noise = dict(spec["noise"])
    noise.update(next((e.get("noise", {}) for e in spec["sensor"] if e["name"] == sensor), {}))
    return {"gyr_noise": noise["gyr"], "acc_noise": noise["acc"],
            "gravity": float(np.linalg.norm(spec["gravity"]))}


def _write_model(model, path: str | None) -> None:  # type: ignore[no-untyped-def]
    from limbtrack.io.streams import open_output

    if path is not None:
        with open_output(path) as f:
            f.write(model.to_toml())


def _gyro_bias(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.calibration.sensors import apply_calibration, gyro_bias
    from limbtrack.io.recording import save_recording

    _check_calibrated(args)
    model = load_model(args.model)
    recording = _load(args.recording, model)
    biases, rests = {}, {}
    # Every sensor before any line: a window that is not at rest fails the whole calibration.
    for sensor in _sensors_with(recording, "gyr"):
        rests[sensor] = _rest(recording, sensor, args.rest)
        has_acc = sensor in _sensors_with(recording, "acc")
        acc = _block(recording, sensor, "acc") if has_acc else None
        try:
            biases[sensor] = gyro_bias(_block(recording, sensor, "gyr"), rests[sensor], acc,
                                       **_rest_noise(model, sensor))
        except ValueError as e:
            where = "the samples found at rest" if args.rest is None else (
                f"--rest {args.rest[0]:g}:{args.rest[1]:g}")
            raise ValueError(f"sensor {sensor!r}, {where}: {e} (give --rest a still part, "
                             "or a --model with the sensor's own noise)") from None
    for sensor, bias in biases.items():
        values = ", ".join(f"{v:.5f}" for v in bias)
        print(f"{sensor}: gyroscope bias [{values}] rad/s from {int(rests[sensor].sum())} "
              "samples at rest")
    if args.output:
        save_recording(args.output, apply_calibration(recording, gyr_bias=biases))
    return 0


def _mag(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.calibration.sensors import apply_calibration, fit_ellipsoid
    from limbtrack.io.recording import save_recording

    _check_calibrated(args)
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
    from limbtrack.body.model import load_model
    from limbtrack.calibration.sensors import estimate_dip, with_dip

    _check_model_update(args)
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
    from limbtrack.body.model import load_model
    from limbtrack.body.orientation import quat_angle
    from limbtrack.body.spec import with_sensor_rotation
    from limbtrack.calibration.mounting import mounting_from_functional, mounting_from_poses

    _check_model_update(args)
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
            raise UsageError("the pose calibration needs both --npose and --tpose")
        t_pose = np.radians(args.tpose_q) if args.tpose_q is not None else None
        if t_pose is None:
            if n < 2:
                raise UsageError("give the T-pose's joint angles with --tpose-q")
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
        raise UsageError("give --npose and --tpose, or --rest, --move and --joint")
    quat = ", ".join(f"{v:.6f}" for v in rotation)
    print(
        f"{args.sensor}: rotation (frame_from_sensor) [{quat}], "
        f"{math.degrees(float(quat_angle(rotation))):.2f} deg from the identity"
    )
    _write_model(with_sensor_rotation(model, args.sensor, rotation), args.write_model)
    return 0


def _model(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.calibration.model import calibrate_recording
    from limbtrack.cli.track import tracker_settings

    check_writes([("the calibrated model", args.output)], [("the recording", args.recording)])
    tracked, algorithm, params = tracker_settings(args)
    recording = _load(args.recording, tracked)
    calibrate_recording(load_model(args.model), tracked, recording, args.output, algorithm,
                        params, held_pose(args, tracked, recording))
    return 0


def _heading(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.calibration.mounting import heading_offset
    from limbtrack.io.reference import load_reference

    model = load_model(args.model)
    reference = load_reference(args.reference)
    estimate, quat = estimate_orientation(args.estimate, model)
    quat = on_times(quat, estimate.t, reference)
    psi = heading_offset(quat, reference.quat, reference.valid)
    print(f"heading offset {math.degrees(psi):.3f} deg: reference = Rz(offset) * estimate")
    return 0


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``calibrate``."""
    cal = command(
        commands,
        "calibrate",
        help="calibrate real sensors: gyroscope bias, magnetometer, field, mounting, model, "
        "heading",
        description=(
            "Calibrate real sensors: estimate what differs between them and the model. Recordings "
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
        "  limbtrack calibrate model rec.csv --model arm.toml -o arm-calibrated.toml\n"
        "  limbtrack calibrate heading est.csv --reference trial.hdf5 --model segment3-nomag",
    )
    cal.set_defaults(run=choose_one("calibrate", "gyro-bias, mag, field, mounting, model, heading"))
    steps = cal.add_subparsers(dest="calibrate_command", metavar="STEP")

    def step(name: str, help_text: str, run) -> argparse.ArgumentParser:  # type: ignore[no-untyped-def]
        p = command(steps, name, help=help_text,
                    description=help_text[0].upper() + help_text[1:] + ".")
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

    gb = step("gyro-bias", "estimate the gyroscope bias of every sensor from samples at rest",
              _gyro_bias)
    recording_args(gb)
    gb.add_argument(
        "--rest",
        type=span,
        metavar="START:STOP",
        help="the still part (default: found by rest detection)",
    )
    gb.add_argument("-o", "--output", metavar="OUT.csv", help="write the recording less the bias")

    mg = step("mag", "fit each magnetometer's hard and soft iron by an ellipsoid", _mag)
    recording_args(mg, "segment3")
    mg.add_argument("-o", "--output", metavar="OUT.csv", help="write the corrected recording")
    mg.add_argument(
        "--normalize",
        action="store_true",
        help="with -o, write unit field directions (for a unit-free model field)",
    )

    fd = step(
        "field",
        "estimate the dip of the local field below the horizontal, from the angle between "
        "accelerometer and magnetometer at rest",
        _field,
    )
    recording_args(fd, "segment3")
    fd.add_argument("--sensor", help="sensor to use (default: the first with a magnetometer)")
    fd.add_argument(
        "--rest",
        type=span,
        metavar="START:STOP",
        help="the still part (default: found by rest detection)",
    )
    fd.add_argument(
        "--write-model",
        metavar="OUT.toml",
        help="write the model with its field turned to this dip (the --model file itself "
        "to update it in place)",
    )

    mt = step(
        "mounting",
        "estimate the rotation of a sensor on its segment, from an N-pose and a T-pose or "
        "from rest plus a movement of one joint",
        _mounting,
    )
    recording_args(mt)
    mt.add_argument("--sensor", required=True, help="the sensor to calibrate")
    mt.add_argument("--npose", type=span, metavar="START:STOP", help="still in the N-pose (q = 0)")
    mt.add_argument("--tpose", type=span, metavar="START:STOP", help="still in the T-pose")
    mt.add_argument(
        "--tpose-q",
        type=numbers,
        metavar="DEG,...",
        help="joint angles of the T-pose, degrees (default: 90 on the second joint, "
        "arm5's abduction, 0 elsewhere)",
    )
    mt.add_argument("--rest", type=span, metavar="START:STOP", help="still at q = 0")
    mt.add_argument(
        "--move",
        type=span,
        metavar="START:STOP",
        help="a movement of --joint alone, out in its positive direction and back",
    )
    mt.add_argument("--joint", help="the joint moved during --move, e.g. q4")
    mt.add_argument(
        "--write-model", metavar="OUT.toml", help="write the model with this sensor's "
        "rotation (the --model file itself to update it in place)"
    )

    md = step(
        "model",
        "estimate every sensor's rotation on its segment that the recording's motion "
        "determines, through the hinges between sensors' segments",
        _model,
    )
    recording_args(md)
    add_tracker_options(md)
    add_pose_options(md)
    md.add_argument("-o", "--output", metavar="OUT.toml", help="write the calibrated model "
                    "(the --model file itself to update it in place)")

    hd = step(
        "heading",
        "estimate the rotation about the vertical between an estimate's earth frame and a "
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
