"""The old path of :mod:`limbtrack.tracking.repeats`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.tracking.repeats import *
from limbtrack.tracking.repeats import __all__
