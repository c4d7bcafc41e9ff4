"""The old path of :mod:`limbtrack.tracking.cluster`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.tracking.cluster import *
from limbtrack.tracking.cluster import __all__
