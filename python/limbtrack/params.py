"""The old path of :mod:`limbtrack.tracking.params`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.tracking.params import *
from limbtrack.tracking.params import __all__
