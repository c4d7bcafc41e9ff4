"""``limbtrack view``: the 3D view of an estimate (rerun), or a figure of it."""

from __future__ import annotations

import argparse

from limbtrack.cli.common import add_model, check_writes, command, count, model_input


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``view``."""
    view = command(
        commands,
        "view",
        help="show an estimate in 3D: the chain, the IMUs, the uncertainty (rerun)",
        description=("Show an estimate in 3D with rerun: the chain as segments and the IMUs as "
        "frames over time, by forward kinematics of the joint angles, in the earth frame (z "
        "up); the ellipsoid of two standard deviations of each IMU's position and the joint "
        "angles with their band of two standard deviations; the truth beside it, and the "
        "recording's accelerometer and magnetometer readings as arrows in the estimated "
        "sensor frames. Without --save or --figure a rerun viewer is spawned. Needs "
        "rerun-sdk: pip install 'limbtrack[view]'."),
        epilog="examples:\n  limbtrack view est.csv\n"
        "  limbtrack view est.csv --truth truth.csv --recording rec.csv --save est.rrd\n"
        "  rerun est.rrd\n"
        "  limbtrack view est.csv --truth truth.csv --figure chain.png",
    )
    view.add_argument("estimate", metavar="EST.csv", help="estimate to draw ('-' for stdin)")
    add_model(view, of_file=True)
    view.add_argument("--truth", metavar="TRUTH.csv", help="true joint state to draw beside it")
    view.add_argument("--recording", metavar="REC.csv",
                      help="recording whose readings to draw in the estimated sensor frames")
    view.add_argument("--save", metavar="FILE.rrd",
                      help="write the view to a rerun file (open it with 'rerun FILE.rrd')")
    view.add_argument("--figure", metavar="FILE.png",
                      help="write a figure of the chain and the truth at a few instants "
                      "(matplotlib 3D, the same forward kinematics; needs 'limbtrack[plot]')")
    view.add_argument("--instants", type=count, default=6, metavar="N",
                      help="instants in --figure (default: 6)")
    view.set_defaults(run=_view)


def _view(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.io.recording import load_estimate, load_recording, load_truth, model_of
    from limbtrack.live.view import plot_chain, write_view

    check_writes([("the view", args.save), ("the figure", args.figure)],
                 [("the estimate", args.estimate), ("the truth", args.truth),
                  ("the recording", args.recording), model_input(args.model)])
    given = load_model(args.model) if args.model is not None else None
    estimate = load_estimate(args.estimate, given)
    model = given or model_of(estimate)
    truth = load_truth(args.truth, model) if args.truth else None
    recording = load_recording(args.recording, model, missing="skip") if args.recording else None
    if args.figure:
        plot_chain(model, estimate, args.figure, truth, args.instants)
    if args.save or not args.figure:
        write_view(model, estimate, args.save, truth, recording)
    return 0
