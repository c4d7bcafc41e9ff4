"""The old path of :mod:`limbtrack.evaluation.alignment`,
kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.evaluation.alignment import *
from limbtrack.evaluation.alignment import __all__
