"""Tracking as it happens: Lab Streaming Layer streams in and out (:mod:`limbtrack.live.lsl`)
and the 3D view of a chain, live or from files (:mod:`limbtrack.live.view`).

The names here are those the module ``limbtrack.live`` offered before it became this package.
"""

# ruff: noqa: F401, F403, F405

from limbtrack.live.lsl import *
from limbtrack.live.lsl import (
    DEFAULT_TIMEOUT,
    GAP_FACTOR,
    GONE_CHECK,
    INPUT_TYPE,
    LINGER,
    NOTE_INTERVAL,
    OUTPUT_TYPE,
    POLL,
    STEPS_SEEN,
    WRITE_INTERVAL,
    __all__,
)
