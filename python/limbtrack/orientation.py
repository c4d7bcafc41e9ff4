"""The old path of :mod:`limbtrack.body.orientation`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.body.orientation import *
from limbtrack.body.orientation import __all__
