"""``limbtrack evaluate``: an estimate against ground truth, joint angles or orientations."""

from __future__ import annotations

import argparse

import numpy as np

from limbtrack.cli.common import UsageError, command, non_negative, positive


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``evaluate``."""
    ev = command(
        commands,
        "evaluate",
        help="compare an estimate with the ground truth",
        description=("Compare an estimate with a reference sampled at the same times: print "
        "the RMSE (in degrees) and the Pearson correlation of each joint angle. Angle errors are "
        "wrapped to (-180, 180] deg; samples where the --truth file has an empty or NaN joint "
        "angle (a gap) are left out and counted."),
        epilog="examples:\n  limbtrack evaluate est.csv --truth truth.csv --skip 10\n"
        "  limbtrack evaluate est.csv --truth optical.csv --orientation\n"
        "  limbtrack evaluate est.csv --reference trial.hdf5 --model segment3",
    )
    ev.add_argument("estimate", metavar="EST.csv", help="estimate ('-' for stdin)")
    ev.add_argument("--truth", metavar="TRUTH.csv", help="reference trajectory")
    ev.add_argument("--skip", type=non_negative, default=5.0, metavar="S",
                    help="leave out the first S seconds while the tracker settles (default: 5)")
    ev.add_argument("--model", metavar="NAME|FILE.toml",
                    help="model whose state columns to read (default: as the files' headers "
                    "say; arm5 with --orientation)")
    ev.add_argument("--orientation", action="store_true",
                    help="also print each sensor's orientation error (its segment's, by "
                    "forward kinematics of the joint angles), split into inclination and "
                    "heading about the model's vertical")
    _add_reference_options(ev)
    ev.set_defaults(run=_evaluate)


def _evaluate(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.evaluation.scores import evaluate, evaluate_orientation
    from limbtrack.io.recording import load_truth

    if (args.truth is None) == (args.reference is None):
        raise UsageError("give the reference as --truth TRUTH.csv or --reference REF")
    if args.reference is not None:
        if args.orientation:
            raise UsageError("--orientation goes with --truth; an orientation --reference is "
                              "scored by orientation anyway")
        return _evaluate_reference(args)
    # Forward kinematics needs a model; the joint table alone does not.
    model = load_model(args.model or "arm5") if args.model or args.orientation else None
    if args.estimate == "-" and args.truth == "-":
        raise UsageError("the estimate and --truth cannot both be read from standard input")
    # Only the state columns are compared, so the estimate's std columns are not required.
    estimate = load_truth(args.estimate, model)
    # Gaps in the reference (an optical system losing its markers) are left out and counted.
    truth = load_truth(args.truth, model, missing="skip")
    print(evaluate(estimate, truth, skip=args.skip))
    if model is not None and args.orientation:
        print()
        print(evaluate_orientation(model, estimate, truth, skip=args.skip))
    return 0


def estimate_orientation(path: str, model):  # type: ignore[no-untyped-def]
    from limbtrack.body.orientation import earth_from_base, quat_mul, sensor_orientation
    from limbtrack.io.recording import load_truth

    estimate = load_truth(path, model)
    if len(model.sensor_names) != 1:
        raise ValueError(
            f"model {model.name!r} has several sensors; orientation is scored for one-sensor "
            "models such as segment3"
        )
    quat = quat_mul(earth_from_base(model), sensor_orientation(model, estimate.q))
    return estimate, quat


def on_times(quat: np.ndarray, t: np.ndarray, reference) -> np.ndarray:  # type: ignore[no-untyped-def]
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


def _is_orientation_reference(path: str) -> bool:
    if path.lower().endswith((".hdf5", ".h5")):
        return True
    if path == "-":
        return False
    with open(path, encoding="utf-8-sig") as f:
        header = f.readline()
    return "qw" in [c.strip() for c in header.split(",")]


def _evaluate_reference(args: argparse.Namespace) -> int:
    """``limbtrack evaluate EST --reference REF``: orientation error as BROAD scores it when REF
    is an orientation (a BROAD trial or a t,qw,qx,qy,qz CSV), joint-angle RMSE and correlation
    after time alignment when REF is a joint trajectory."""
    if _is_orientation_reference(args.reference):
        return _evaluate_orientation(args)
    return _evaluate_joint_angles(args)


def _evaluate_orientation(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.evaluation.broad import score_orientation
    from limbtrack.io.reference import load_reference

    model = load_model(args.model or "segment3")
    reference = load_reference(args.reference)
    estimate, quat = estimate_orientation(args.estimate, model)
    quat = on_times(quat, estimate.t, reference)
    magnetometer = "mag" in model.channels(model.sensor_names[0])
    align = args.align_heading or not magnetometer
    print(score_orientation(quat, reference, align_heading_first=align))
    return 0


def _evaluate_joint_angles(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.evaluation.alignment import evaluate_aligned
    from limbtrack.io.recording import load_truth

    model = load_model(args.model) if args.model else None
    estimate = load_truth(args.estimate, model)
    reference = load_truth(args.reference, model)
    evaluation, offset = evaluate_aligned(estimate, reference, max_lag=args.max_lag, skip=args.skip)
    print(f"time offset {offset * 1e3:.1f} ms (estimate behind reference)")
    print(evaluation)
    return 0


def _add_reference_options(parser: argparse.ArgumentParser) -> None:
    """The options ``evaluate`` takes for ``--reference``."""
    parser.add_argument(
        "--reference",
        metavar="REF",
        help="orientation reference (BROAD .hdf5, or t,qw,qx,qy,qz CSV) or joint "
        "trajectory on another clock (aligned by cross-correlation)",
    )
    parser.add_argument(
        "--max-lag",
        type=positive,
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
