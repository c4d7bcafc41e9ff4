"""``limbtrack benchmark``: benchmarks on public data sets."""

from __future__ import annotations

import argparse

from limbtrack.cli.common import check_writes, choose_one, command


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Register ``benchmark``."""
    bench = command(
        commands,
        "benchmark",
        help="run limbtrack and VQF side by side on BROAD",
        description=(
            "Run benchmarks on real recordings. 'broad' runs limbtrack and VQF on "
            "every BROAD trial (*.hdf5) in PATH and prints the orientation RMSE of "
            "both per trial (needs h5py and vqf: pip install "
            "'limbtrack[data,benchmark]')."
        ),
        epilog="example:\n  limbtrack benchmark broad data_hdf5 --out broad.csv --plots plots",
    )
    bench.set_defaults(run=choose_one("benchmark", "broad"))
    benches = bench.add_subparsers(dest="benchmark_command", metavar="COMMAND")
    br = command(
        benches,
        "broad",
        help="run limbtrack and VQF on every BROAD trial in PATH: the orientation "
        "benchmark",
        description="Run limbtrack and VQF on every BROAD trial in PATH.",
    )
    br.add_argument("path", metavar="PATH", help="folder with the BROAD trials (*.hdf5)")
    br.add_argument("--out", metavar="FILE.csv", help="write one row per trial")
    br.add_argument("--plots", metavar="DIR", help="write one error-over-time plot per trial")
    br.add_argument(
        "--model",
        default="segment3",
        help="segment3 (with magnetometer, default) or segment3-nomag",
    )
    br.add_argument("--smooth", action="store_true",
                    help="smooth each trial, against offline VQF (default: both causal)")
    br.set_defaults(run=_benchmark_broad)


def _benchmark_broad(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from limbtrack.evaluation.broad import BroadSettings, benchmark_and_report, trial_files

    trials = trial_files(args.path)
    check_writes([("the table", args.out)], [("a trial", t) for t in trials])
    settings = BroadSettings(model=args.model)
    if args.smooth:
        settings = replace(settings, params=replace(settings.params, smooth=True))
    benchmark_and_report(trials, settings, args.plots, args.out)
    return 0
