"""The old path of :mod:`limbtrack.tracking.batch`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.tracking.batch import *
from limbtrack.tracking.batch import __all__
