"""The old path of :mod:`limbtrack.tracking.checks`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.tracking.checks import *
from limbtrack.tracking.checks import __all__
