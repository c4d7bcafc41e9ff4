"""The old path of :mod:`limbtrack.live.view`, kept for one release: import from there."""

# ruff: noqa: F401, F403, F405

from limbtrack.live.view import *
from limbtrack.live.view import (
    ACC_SCALE,
    APPLICATION,
    AXIS_LENGTH,
    COLORS,
    MAG_SCALE,
    SIGMAS,
    __all__,
)
