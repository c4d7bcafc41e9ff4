"""The old path of :mod:`limbtrack.evaluation.broad`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.evaluation.broad import *
from limbtrack.evaluation.broad import (
    LATENCY,
    TrialRun,
    __all__,
    benchmark_and_report,
    format_table,
    plot_errors,
    save_results,
    trial_files,
)
