"""The old path of :mod:`limbtrack.experiment.simulation`,
kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.experiment.simulation import *
from limbtrack.experiment.simulation import __all__
