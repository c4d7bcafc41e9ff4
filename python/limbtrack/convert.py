"""The old path of :mod:`limbtrack.io.convert`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.io.convert import *
from limbtrack.io.convert import __all__
