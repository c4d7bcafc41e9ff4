"""The old path of :mod:`limbtrack.body.spec`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.body.spec import *
from limbtrack.body.spec import __all__
