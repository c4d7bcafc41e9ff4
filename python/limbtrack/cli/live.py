"""``limbtrack live``: track a Lab Streaming Layer stream of IMU samples as it comes."""

from __future__ import annotations

import argparse
import sys

from limbtrack.cli.common import add_model, check_writes, command, model_input, positive
from limbtrack.cli.track import add_tracker_options, tracker_settings


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``live``."""
    live = command(
        commands,
        "live",
        help="track an LSL stream of IMU samples into an LSL stream of estimates",
        description=("Track a Lab Streaming Layer (LSL) stream of IMU samples as it comes and "
        "publish the estimates as another LSL stream (and, with -o, to a file). The input's "
        "channels are named in its description (desc/channels/channel/label) like a "
        "recording's columns: t (s), then "
        "<sensor>_<gyr|acc|mag>_<x|y|z>. The output has an estimate file's columns (t, the "
        "joint states, their _std), one sample per tracked input sample, time-stamped with "
        "the input sample's LSL time stamp. A sample that comes late or out of order (its t "
        "not after the last one's), without a time, or that the tracker refuses is skipped, "
        "and so are gaps, on standard error. Live stops when the input has sent nothing "
        "for --timeout seconds, or sooner when it has left the network, and on SIGINT or "
        "SIGTERM, with a line saying what it tracked and its latency (exit status 0). "
        "Needs pylsl: pip install 'limbtrack[lsl]'."),
        epilog="examples:\n  limbtrack live --lsl-in imu --lsl-out arm\n"
        "  limbtrack replay rec.csv --lsl imu &  limbtrack live --lsl-in imu --lsl-out arm "
        "--view\n"
        "  limbtrack live --lsl-in imu --lsl-out arm --algorithm ukf --missing skip "
        "--max-delay 0.05",
    )
    live.add_argument("--lsl-in", required=True, metavar="NAME",
                      help="name of the LSL stream of IMU samples to track")
    live.add_argument("--lsl-out", required=True, metavar="NAME",
                      help="name of the LSL stream of estimates to publish")
    add_model(live)
    add_tracker_options(live)
    live.add_argument("--timeout", type=positive, default=10.0, metavar="S",
                      help="how long to wait for the input stream to appear, and how long it "
                      "may send nothing before live stops, s (default: 10); live stops after "
                      "a second of silence when the input has left the network")
    live.add_argument("--max-delay", type=positive, metavar="S",
                      help="skip a sample that reaches the tracker more than S seconds after "
                      "its time stamp, to catch up after a stall (default: every sample is "
                      "tracked)")
    live.add_argument("--view", action="store_true",
                      help="show the estimates in a 3D view (rerun viewer; needs "
                      "'limbtrack[view]')")
    live.add_argument("--view-save", metavar="FILE.rrd",
                      help="write the 3D view to a rerun file instead, complete when live stops")
    live.add_argument("-o", "--output", metavar="EST.csv",
                      help="also write the estimates published to this file, as track's -o "
                      "(CSV, or Parquet for a name ending in .parquet), complete when live "
                      "stops")
    live.set_defaults(run=_live)


def _live(args: argparse.Namespace) -> int:
    import contextlib

    from limbtrack.live.lsl import track_live

    check_writes([("the view", args.view_save), ("the estimate", args.output)],
                 [model_input(args.model)])
    model, algorithm, params = tracker_settings(args)
    with contextlib.ExitStack() as stack:
        view = None
        if args.view or args.view_save:
            from limbtrack.live.view import LiveView

            view = stack.enter_context(LiveView(model, args.view_save))
        print(f"limbtrack: live: tracking LSL stream {args.lsl_in!r} with model "
              f"{model.name!r} ({algorithm}) into LSL stream {args.lsl_out!r}", file=sys.stderr)
        report = track_live(model, args.lsl_in, args.lsl_out, algorithm, params,
                            timeout=args.timeout, max_delay=args.max_delay, view=view,
                            say=lambda message: print(f"limbtrack: {message}", file=sys.stderr),
                            output=args.output)
    print(f"limbtrack: live: {report.summary()}", file=sys.stderr)
    return 0
