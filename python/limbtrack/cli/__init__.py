"""The ``limbtrack`` command, one module per command group: simulate, track, evaluate, angles,
models, experiment, calibrate, benchmark, live, replay, view, convert."""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from limbtrack.cli import (
    angles,
    benchmark,
    calibrate,
    convert,
    evaluate,
    experiment,
    live,
    models,
    replay,
    simulate,
    track,
    view,
)
from limbtrack.cli.common import Formatter, UsageError, wrap

__all__ = ["main", "build_parser"]

EPILOG = """\
examples:
  limbtrack simulate --duration 30 -o rec.csv --truth truth.csv
  limbtrack track rec.csv -o est.csv
  limbtrack evaluate est.csv --truth truth.csv --skip 5
  limbtrack track rec.csv -o est.mot
  limbtrack angles est.csv --convention isb -o angles.csv
  limbtrack simulate --seed 3 | limbtrack track - > est.csv
  limbtrack track rec.csv --schedule forearm,upperarm,forearm --reapply replace
  limbtrack models show arm5 > my_arm.toml
  limbtrack track rec.csv --model my_arm.toml -o est.csv
  limbtrack experiment synthetic --figures figures
  limbtrack view est.csv --truth truth.csv --save est.rrd
  limbtrack replay rec.csv --lsl imu & limbtrack live --lsl-in imu --lsl-out arm
  limbtrack convert upperarm=MT_01_00B421E6.txt forearm=MT_01_00B421ED.txt -o rec.csv

Recordings are CSV files with a header 't,<sensor>_<gyr|acc|mag>_<x|y|z>,...' and one row
per sample; estimates have 't', the joint states q, dq, ddq (rad, rad/s, rad/s^2) and their
standard deviations '<column>_std'. '-' reads standard input or writes standard output. A
file name ending in .parquet is read or written as Parquet, with the same columns. An
estimate or a truth written to .mot is OpenSim's motion file of the joint angles (degrees),
to .sto OpenSense's table of the sensors' orientations (quaternions).
Run 'limbtrack COMMAND --help' for the options of a command.
"""


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("limbtrack")
    except PackageNotFoundError:
        return "unknown"


class Parser(argparse.ArgumentParser):
    """The parser of ``limbtrack`` and, as argparse makes subparsers of their parent's class,
    of each command: a mistake is reported with the usage of the command it was made in."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # A subparser's defaults override its parent's, so this is the command that was run,
        # for a usage error found after parsing.
        self.set_defaults(parser=self)
        # A value such as -48uT or -0.3,0.2 is a value, not an option: no option of limbtrack
        # starts with a digit, and argparse alone takes only a bare negative number for one.
        self._negative_number_matcher = re.compile(r"^-\.?\d")

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        # An argument a command does not know is its error: left over, it would reach the
        # top-level parser, whose usage does not show the command's options.
        namespace, extras = super().parse_known_args(args, namespace)
        if extras:
            self.error(f"unrecognized arguments: {' '.join(extras)}")
        return namespace, extras


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="limbtrack",
        description=wrap("Track human arm motion from wearable IMUs (gyroscope, accelerometer, "
        "magnetometer) on a kinematic chain, and simulate and evaluate such tracking."),
        epilog=EPILOG,
        formatter_class=Formatter,
    )
    parser.add_argument("--version", action="version", version=f"limbtrack {_version()}")
    commands = parser.add_subparsers(dest="command", metavar="COMMAND")
    for group in (simulate, track, evaluate, angles, models, experiment, calibrate, benchmark,
                  live, replay, view, convert):
        group.add_parser(commands)
    return parser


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
    from limbtrack.io.formats.sources import ConvertWarning
    from limbtrack.io.recording import IgnoredColumnsWarning
    from limbtrack.io.streams import Terminated, signals_raise
    from limbtrack.tracking.checks import InputWarning

    try:
        with warnings.catch_warnings(), signals_raise():
            warnings.showwarning = _show_warning
            # Every file's ignored columns, not only the first file's of a process.
            warnings.simplefilter("always", IgnoredColumnsWarning)
            warnings.simplefilter("always", InputWarning)
            warnings.simplefilter("always", ConvertWarning)
            return int(args.run(args))
    except UsageError as e:
        args.parser.print_usage(sys.stderr)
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
    to_stdout = args.command in ("simulate", "track", "convert") and args.output in (None, "-")
    if args.command == "track" and track.many(args):
        to_stdout = False
    note = "; the output on standard output is incomplete" if to_stdout else ""
    with contextlib.suppress(OSError, AttributeError):
        print(f"limbtrack: {how}{note}", file=sys.stderr)
