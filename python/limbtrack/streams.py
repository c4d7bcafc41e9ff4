"""The old path of :mod:`limbtrack.io.streams`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.io.streams import *
from limbtrack.io.streams import __all__
