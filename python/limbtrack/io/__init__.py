"""Files: recordings, estimates and truths (:mod:`limbtrack.io.recording`), orientation
references (:mod:`limbtrack.io.reference`), the file formats and other tools' recordings
(:mod:`limbtrack.io.formats`), their conversion (:mod:`limbtrack.io.convert`), and opening
inputs and outputs safely (:mod:`limbtrack.io.streams`).

The names here are those the module ``limbtrack.io`` offered before it became this package.
"""

# ruff: noqa: F401, F403, F405

from limbtrack.io.recording import *
from limbtrack.io.recording import (
    AXES,
    CHANNELS,
    STD_SUFFIX,
    __all__,
    angles_of,
    measurement_indices,
    writes_rows,
)
