"""limbtrack and VQF side by side on the BROAD trials: orientation RMSE per trial.

    python benchmarks/broad.py ../shared/data/broad/data_hdf5 --out broad.csv --plots plots/

Needs h5py, vqf and (for --plots) matplotlib: pip install '.[data,benchmark,plot]'. Prints the
table that docs/results.md records; the same run is `limbtrack benchmark broad PATH`.
"""

from __future__ import annotations

import argparse
import os
import sys

from limbtrack.broad import (
    BroadSettings,
    format_table,
    plot_errors,
    run_benchmark,
    save_results,
    trial_files,
)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("path", help="folder with the BROAD trials (*.hdf5)")
    parser.add_argument("--out", help="CSV file, one row per trial")
    parser.add_argument("--plots", metavar="DIR", help="write one error-over-time plot per trial")
    parser.add_argument(
        "--model", default="segment3", help="segment3 (with magnetometer) or segment3-nomag"
    )
    args = parser.parse_args()
    if args.plots:
        os.makedirs(args.plots, exist_ok=True)

    def report(result) -> None:  # type: ignore[no-untyped-def]
        print(
            f"{result.trial}: limbtrack {result.limbtrack.total_deg:.2f} deg, "
            f"VQF {result.vqf.total_deg:.2f} deg ({result.seconds:.1f} s)",
            file=sys.stderr,
            flush=True,
        )
        if args.plots:
            plot_errors(result, os.path.join(args.plots, f"{result.trial}.png"))

    results = run_benchmark(trial_files(args.path), BroadSettings(model=args.model), report)
    print(format_table(results))
    if args.out:
        save_results(args.out, results)
    return 0


if __name__ == "__main__":
    sys.exit(main())
