"""``limbtrack replay``: publish a recording as a Lab Streaming Layer stream of IMU samples."""

from __future__ import annotations

import argparse
import sys

from limbtrack.cli.common import add_model, command, non_negative, positive


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``replay``."""
    rep = command(
        commands,
        "replay",
        help="publish a recording as an LSL stream of IMU samples",
        description=("Publish a recording as a Lab Streaming Layer (LSL) stream that "
        "'limbtrack live' tracks: one channel per column (t first, then the model's "
        "measurement columns, named in the stream's description), one sample per row, sent "
        "at the recording's pace times --speed and time-stamped when sent. Sending starts "
        "when a consumer has connected (samples sent before would be lost). Needs pylsl: pip "
        "install 'limbtrack[lsl]'."),
        epilog="examples:\n  limbtrack replay rec.csv --lsl imu\n"
        "  limbtrack replay rec.csv --lsl imu --speed 4 --wait 0",
    )
    rep.add_argument("recording", metavar="REC.csv", help="recording to publish ('-' for stdin)")
    rep.add_argument("--lsl", required=True, metavar="NAME", help="name of the LSL stream")
    add_model(rep)
    rep.add_argument("--speed", type=positive, default=1.0, metavar="X",
                     help="how many times as fast as recorded (default: 1, real time)")
    rep.add_argument("--wait", type=non_negative, default=60.0, metavar="S",
                     help="how long to wait for a consumer before sending, s (default: 60; "
                     "0: send at once)")
    rep.set_defaults(run=_replay)


def _replay(args: argparse.Namespace) -> int:
    from limbtrack.body.model import load_model
    from limbtrack.io.recording import load_recording
    from limbtrack.live.lsl import replay

    model = load_model(args.model)
    # Gaps are sent as they are (NaN): what becomes of them is the tracker's business.
    recording = load_recording(args.recording, model, missing="skip")

    def started() -> None:
        print(f"limbtrack: replay: sending {len(recording)} samples of {recording.source} as "
              f"LSL stream {args.lsl!r} at {args.speed:g} times real time", file=sys.stderr)

    if args.wait > 0:
        print(f"limbtrack: replay: LSL stream {args.lsl!r} waits up to {args.wait:g} s for a "
              "consumer", file=sys.stderr)
    report = replay(recording, args.lsl, args.speed, args.wait, started=started)
    print(f"limbtrack: replay: sent {report.samples} samples in {report.seconds:.2f} s",
          file=sys.stderr)
    return 0
