"""Tracking recordings: in memory and a file at a time (:mod:`limbtrack.tracking.pipeline`),
the trackers' settings (:mod:`limbtrack.tracking.params`), the input checks
(:mod:`limbtrack.tracking.checks`), conditioning before the tracker
(:mod:`limbtrack.tracking.preprocess`), many files on this machine or a cluster
(:mod:`limbtrack.tracking.batch`, :mod:`limbtrack.tracking.cluster`), and notes that repeat
(:mod:`limbtrack.tracking.repeats`).

The names here are those the module ``limbtrack.tracking`` offered before it became this
package.
"""

# ruff: noqa: F401, F403, F405

from limbtrack.tracking.pipeline import *
from limbtrack.tracking.pipeline import (
    CHUNK_SIZE,
    MANY_ROUNDS,
    __all__,
    estimate_process_noise,
    left_out_note,
    missing_note,
    reacquisition_notes,
)
