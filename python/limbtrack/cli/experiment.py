"""``limbtrack experiment``: Monte Carlo experiments on simulated recordings."""

from __future__ import annotations

import argparse
import os
import sys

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
    positive,
)


def add_parser(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from limbtrack.experiment.conditions import ESTIMATORS, SMOOTHED, SMOOTHED_EM, TWICE
    from limbtrack.experiment.runs import SWEEPS
    from limbtrack.experiment.simulation import SCENARIOS

    exp = command(
        commands,
        "experiment",
        help="run Monte Carlo experiments on simulated recordings",
        description=("Run Monte Carlo experiments on simulated recordings. 'synthetic' is the "
        "seed paper's test: accuracy (Table I), consistency (NEES) and sweeps."),
        epilog="example:\n  limbtrack experiment synthetic --runs 10 --sweep-noise",
    )
    exp.set_defaults(run=_experiment_missing)
    exp_commands = exp.add_subparsers(dest="experiment_command", metavar="COMMAND")
    syn = command(
        exp_commands,
        "synthetic",
        help="simulate and track the seed's synthetic test: Table I, NEES, sweeps",
        description=("Simulate --runs recordings (run i with seed --seed + i), track each "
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
    )
    add_model(syn)
    syn.add_argument("--runs", type=count, default=10, metavar="N",
                     help="simulated recordings per condition (default: 10)")
    syn.add_argument("--seed", type=int, default=0,
                     help="seed of the first run; run i uses seed + i (default: 0)")
    syn.add_argument("--scenario", default="paper", choices=list(SCENARIOS),
                     help="motion to simulate (default: paper, seed eq. 30)")
    syn.add_argument("--duration", type=positive, default=60.0, metavar="S",
                     help="length of each recording, s (default: 60)")
    syn.add_argument("--rate", type=positive, default=100.0, metavar="HZ",
                     help="sampling rate, Hz (default: 100)")
    syn.add_argument("--gamma", type=positive, default=0.5, metavar="RAD_S",
                     help="speed of the paper motion, rad/s (default: 0.5)")
    syn.add_argument("--noise-scale", type=positive, default=1.0, metavar="X",
                     help="sensor noise as a multiple of the model's, in the recordings and "
                     "as told to the trackers (default: 1)")
    syn.add_argument("--assumed-noise-scale", type=positive, default=1.0, metavar="X",
                     help="the trackers' sensor noise as a multiple of the true noise "
                     "(default: 1)")
    syn.add_argument("--gyr-bias", type=non_negative, default=0.0, metavar="STD",
                     help="std of a constant gyroscope bias per sensor, rad/s, not modelled by "
                     "the trackers (default: 0)")
    syn.add_argument("--init-error", type=non_negative, metavar="RAD",
                     help="start the trackers this far from the true joint angles instead of "
                     "fitting the first samples (default: fitted)")
    syn.add_argument("--process-noise", type=positive, metavar="PSD",
                     help="the trackers' white-jerk spectral density, rad^2/s^5 (default: the "
                     "model's)")
    syn.add_argument("--estimators", type=names, default=list(ESTIMATORS), metavar="NAME,...",
                     help=f"estimators to compare (default: {','.join(ESTIMATORS)}); "
                     f"{TWICE} adds the UKF given the readings s2s1s2 uses twice; "
                     f"NAME{SMOOTHED} smooths NAME's estimates, NAME{SMOOTHED_EM} with the "
                     "jerk densities estimated from each recording first")
    syn.add_argument("--smooth", action="store_true",
                     help="add each estimator's estimates smoothed over the whole recording "
                     f"(NAME{SMOOTHED}: the backward pass over its moments) beside it")
    syn.add_argument("--skip", type=non_negative, default=0.0, metavar="S",
                     help="leave out the first S seconds of each run from every statistic "
                     "(default: 0, the whole recording as in the seed)")
    syn.add_argument("--jobs", type=count, metavar="N",
                     help="tracker runs at once (default: one per core)")
    for sweep in SWEEPS.values():
        values = ",".join(f"{v:g}" for v in sweep.values)
        syn.add_argument(
            f"--sweep-{sweep.name}", type=numbers, nargs="?", const=list(sweep.values),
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


def _experiment_missing(args: argparse.Namespace) -> int:
    raise UsageError("experiment: choose one: synthetic")


def _experiment_synthetic(args: argparse.Namespace) -> int:
    import time

    from limbtrack.experiment.conditions import Condition, smoothed
    from limbtrack.experiment.runs import SWEEPS, run_sweep, run_synthetic
    from limbtrack.experiment.tables import report, to_markdown, write_outputs
    from limbtrack.io.streams import output_folder

    figure = os.path.join(args.figures, args.name) if args.figures else None
    markdown = os.path.join(args.output_dir, f"{args.name}.md") if args.output_dir else None
    figures = [f"{figure}_{kind}.png" for kind in ("tracking", "errors")] if figure else []
    check_writes([("the tables", markdown), *(("a figure", f) for f in figures)],
                 [model_input(args.model)], parents=True)
    if args.figures:
        from limbtrack.experiment.plots import require_matplotlib

        require_matplotlib()
    for directory in (args.output_dir, args.figures):
        if directory:
            os.makedirs(output_folder(directory), exist_ok=True)
    condition = Condition(
        scenario=args.scenario, duration=args.duration, rate_hz=args.rate, gamma=args.gamma,
        noise_scale=args.noise_scale, assumed_noise_scale=args.assumed_noise_scale,
        gyr_bias=args.gyr_bias, init_error=args.init_error, process_noise=args.process_noise,
    )
    requested = [
        (sweep, values)
        for sweep, values in (
            (sweep, getattr(args, "sweep_" + sweep.name.replace("-", "_")))
            for sweep in SWEEPS.values()
        )
        if values is not None
    ]
    # Settings that cannot be run are reported before minutes of work, not after.
    for sweep, values in requested:
        sweep.conditions(condition, values)
    estimators = smoothed(args.estimators) if args.smooth else args.estimators
    common = dict(
        runs=args.runs, seed=args.seed, estimators=estimators, model=args.model,
        skip=args.skip, jobs=args.jobs, progress=True,
    )
    start = time.perf_counter()
    result = run_synthetic(condition, keep_example=bool(args.figures), **common)
    sweeps = [
        run_sweep(sweep, values, base=condition, **common)
        for sweep, values in requested
    ]
    elapsed = time.perf_counter() - start
    tables = report(result, sweeps)
    sys.stdout.write(to_markdown(tables))
    if args.output_dir:
        write_outputs(args.output_dir, tables, args.name)
    if figure:
        from limbtrack.experiment import plots

        plots.plot_tracking(result, f"{figure}_tracking.png")
        plots.plot_errors_over_time(result, f"{figure}_errors.png")
        for s in sweeps:
            plots.plot_sweep(s, f"{figure}_sweep_{s.sweep.name}.png")
    runs = sum(len(r.seeds) * len(r.estimators) for r in [result, *(
        res for s in sweeps for res in s.results)])
    print(f"limbtrack: {runs} tracker runs in {elapsed:.1f} s", file=sys.stderr)
    return 0
