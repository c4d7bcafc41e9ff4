"""limbtrack and VQF side by side on the BROAD trials: orientation RMSE per trial.

    python benchmarks/broad.py ../shared/data/broad/data_hdf5 --out broad.csv --plots plots/
    python benchmarks/broad.py ../shared/data/broad/data_hdf5 --smooth
    python benchmarks/broad.py ../shared/data/broad/data_hdf5 --half tuning

`--half tuning` runs the 8 trials that mechanisms and constants are chosen on, `--half report`
the other 8, which they are reported on (`HALVES`, docs/results.md); the default runs all 16.

With --smooth, limbtrack smooths each trial (the whole recording for every sample) and is
compared with offline VQF (`vqf.offlineVQF`), which does the same, in the same run.

Needs h5py, vqf and (for --plots) matplotlib: pip install '.[data,benchmark,plot]'. Prints the
table that docs/results.md records; the same run is `limbtrack benchmark broad PATH`.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import replace

from limbtrack.evaluation.broad import BroadSettings, benchmark_and_report, trial_files

# The split of the 16 trials, by their numbers: every kind of disturbance has a trial to choose
# on (tapping, vibration, the stationary magnet, the attached magnet near and far), and so do
# slow and fast rotation and translation; the rest, the same kinds as far as there are two,
# is what a choice is reported on.
HALVES = {
    "tuning": ("02", "07", "15", "24", "27", "30", "32", "35"),
    "report": ("05", "10", "11", "14", "18", "25", "33", "36"),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", help="folder with the BROAD trials (*.hdf5)")
    parser.add_argument("--out", help="CSV file, one row per trial")
    parser.add_argument("--plots", metavar="DIR", help="write one error-over-time plot per trial")
    parser.add_argument(
        "--model", default="segment3", help="segment3 (with magnetometer) or segment3-nomag"
    )
    parser.add_argument(
        "--gate", type=float, help="turn on the tracker's innovation gate with this probability"
    )
    parser.add_argument(
        "--gyr-bias-walk", type=float, default=0.0,
        help="gyroscope-bias states with this walk (rad/s/sqrt(s); default 0: none)"
    )
    parser.add_argument(
        "--gyr-bias-std", type=float, help="initial std of the bias states (rad/s)"
    )
    parser.add_argument(
        "--magnetometer", choices=["vector", "heading"],
        help="how the tracker reads the magnetometer (default: vector)"
    )
    parser.add_argument(
        "--smooth", action="store_true",
        help="smooth each trial, against offline VQF (default: both causal)"
    )
    parser.add_argument(
        "--em-iterations", type=int, metavar="N",
        help="with --smooth: each trial's jerk density first estimated from it by N rounds of "
        "expectation maximization (default: the settings' fixed density)"
    )
    parser.add_argument("--half", choices=sorted(HALVES),
                        help="only the trials of this half of the split (default: all 16)")
    args = parser.parse_args()
    files = trial_files(args.path)
    if args.half is not None:
        files = [f for f in files if os.path.basename(f)[:2] in HALVES[args.half]]
    settings = BroadSettings(model=args.model)
    settings = replace(
        settings,
        params=replace(
            settings.params,
            gate=args.gate,
            gyr_bias_walk=args.gyr_bias_walk,
            gyr_bias_std=args.gyr_bias_std,
            magnetometer=args.magnetometer,
            smooth=args.smooth or None,
            em_iterations=args.em_iterations,
        ),
    )
    benchmark_and_report(files, settings, args.plots, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
