"""OpenSim motion files (``.mot``): the joint angles of an estimate or a ground truth in
degrees (``inDegrees=yes``), one column per joint named by its OpenSim coordinate (the model
file's ``opensim_coordinate``, else the joint's name), in the form OpenSim's inverse
kinematics writes. ``opensim.TimeSeriesTable`` and ``opensim.Storage`` read them; limbtrack
does not (:mod:`limbtrack.formats.opensim`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from limbtrack.formats.opensim import read_blocks, table_writer, write_rows
from limbtrack.formats.table import float_arrays
from limbtrack.streams import PathOrFile

if TYPE_CHECKING:
    from limbtrack._core import Model

__all__ = ["read_blocks", "table_writer", "write_angles"]


def write_angles(path_or_file: PathOrFile, t: np.ndarray, q: np.ndarray, model: Model) -> None:
    """Write the joint angles ``q`` [rad], (N, n) in the model's joint order, at times ``t``."""
    header = ["Coordinates", "version=1", f"nRows={len(t)}", f"nColumns={model.n_joints + 1}",
              "inDegrees=yes"]
    write_rows(path_or_file, header, model.opensim_coordinates, t,
               lambda rows: float_arrays(np.degrees(q[rows])))
