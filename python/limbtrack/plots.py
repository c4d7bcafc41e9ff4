"""The old path of :mod:`limbtrack.experiment.plots`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.experiment.plots import *
from limbtrack.experiment.plots import COINCIDE, COLORS, DASHES, MARKERS, SMOOTHING, __all__
