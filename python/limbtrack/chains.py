"""The old path of :mod:`limbtrack.body.chains`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.body.chains import *
from limbtrack.body.chains import __all__
