"""The old path of :mod:`limbtrack.tracking.preprocess`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.tracking.preprocess import *
from limbtrack.tracking.preprocess import __all__
