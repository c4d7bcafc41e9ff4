"""The old path of :mod:`limbtrack.body.model`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.body.model import *
from limbtrack.body.model import __all__
