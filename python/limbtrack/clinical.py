"""The old path of :mod:`limbtrack.evaluation.clinical`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.evaluation.clinical import *
from limbtrack.evaluation.clinical import __all__
