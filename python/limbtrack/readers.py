"""The old path of :mod:`limbtrack.io.formats.broad`, :mod:`limbtrack.io.formats.qmt`
(``load_qmt`` is in :mod:`limbtrack.io.convert`) and :mod:`limbtrack.io.reference` (``Reference`` is in :mod:`limbtrack.io.recording`), kept for
one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.io.formats.broad import *
from limbtrack.io.convert import load_qmt
from limbtrack.io.formats.qmt import QMT_LEFT_ARM, QMT_RIGHT_ARM
from limbtrack.io.recording import QUAT_COLUMNS, Reference
from limbtrack.io.reference import *

__all__ = [
    "BroadTrial",
    "Reference",
    "load_broad",
    "load_qmt",
    "load_reference",
    "save_reference",
]
