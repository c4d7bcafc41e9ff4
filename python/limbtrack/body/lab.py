"""The lab's axes, as ISB and OpenSim take them (x forward, y up, z right), in the coordinates
of a model's base, whose axes a model file names in anatomical words (``[base] axes``,
docs/conventions.md, "Sides")."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def lab_axes(words: Sequence[str]) -> np.ndarray:
    """X forward, Y up and Z right as columns, in the coordinates of a base whose axes point
    as ``words`` say."""
    opposite = {"forward": "backward", "up": "down", "right": "left"}
    return np.array(
        [[(word == direction) - (word == opposite[direction]) for direction in opposite]
         for word in words],
        dtype=np.float64,
    )
