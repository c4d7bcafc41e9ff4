"""OpenSense orientation files (``.sto``, ``DataType=Quaternion``): the orientation of every
sensor of the model in its base frame, the ``base_from_sensor`` quaternion [w, x, y, z] given
by forward kinematics of the joint angles and the sensor's mounting rotation, one
``w,x,y,z`` column per sensor named ``<sensor>_imu``. ``opensim.TimeSeriesTableQuaternion``
reads them, and OpenSense's IMU inverse kinematics tracks a model's ``<sensor>_imu`` frames
with them, its ``sensor_to_opensim_rotations`` turning the base frame into OpenSim's ground;
limbtrack does not read them (:mod:`limbtrack.io.formats.opensim`). Every column of such a
table is a quaternion, and OpenSense fits orientations alone: a free base's translation has
no place in it, and goes to the ``.mot`` file (:mod:`limbtrack.io.formats.mot`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from limbtrack.io.formats.opensim import read_blocks, table_writer, write_rows
from limbtrack.io.formats.table import float_arrays
from limbtrack.io.streams import PathOrFile

if TYPE_CHECKING:
    from limbtrack._core import Model

__all__ = ["read_blocks", "table_writer", "write_angles"]

#: What names a sensor's column: OpenSense looks for the model's frame of that name.
IMU_SUFFIX = "_imu"


def write_angles(
    path_or_file: PathOrFile, t: np.ndarray, q: np.ndarray, model: Model,
    base: np.ndarray | None = None,
) -> None:
    """Write the sensors' orientations at the joint angles ``q`` [rad], (N, n) in the model's
    joint order, at times ``t``; a free base's position ``base`` is left out (see above)."""
    import pyarrow as pa
    import pyarrow.compute as pc

    from limbtrack.body.orientation import sensor_orientation

    def cells(rows: slice) -> list[pa.Array]:
        quaternions = [sensor_orientation(model, q[rows], s) for s in model.sensor_names]
        return [
            pc.binary_join_element_wise(
                *(pc.cast(a, pa.string()) for a in float_arrays(quaternion)), ","
            )
            for quaternion in quaternions
        ]

    header = ["DataType=Quaternion", "version=3"]
    if len(t) > 1:
        # OpenSense's readers write the sampling rate; the median step stands for it when
        # the time stamps jitter.
        header.insert(0, f"DataRate={1.0 / float(np.median(np.diff(t))):.6f}")
    write_rows(path_or_file, header, [s + IMU_SUFFIX for s in model.sensor_names], t, cells)
