"""OpenSim motion files (``.mot``): the joint angles of an estimate or a ground truth in
degrees (``inDegrees=yes``), one column per joint named by its OpenSim coordinate (the model
file's ``opensim_coordinate``, else the joint's name), then a free base's position as the
pelvis translation ``pelvis_tx``, ``pelvis_ty``, ``pelvis_tz`` in metres in OpenSim's ground
(x forward, y up, z right, by the model's ``[base] axes``), in the form OpenSim's inverse
kinematics writes. ``opensim.TimeSeriesTable`` and ``opensim.Storage`` read them; limbtrack
does not (:mod:`limbtrack.io.formats.opensim`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from limbtrack.io.formats.opensim import read_blocks, table_writer, write_rows
from limbtrack.io.formats.table import float_arrays
from limbtrack.io.streams import PathOrFile

if TYPE_CHECKING:
    from limbtrack._core import Model

__all__ = ["PELVIS_TRANSLATION", "ground_position", "read_blocks", "table_writer",
           "write_angles"]

#: OpenSim's coordinates of the pelvis's translation in ground, along ground's x, y, z.
PELVIS_TRANSLATION = ("pelvis_tx", "pelvis_ty", "pelvis_tz")


def write_angles(
    path_or_file: PathOrFile, t: np.ndarray, q: np.ndarray, model: Model,
    base: np.ndarray | None = None,
) -> None:
    """Write the joint angles ``q`` [rad], (N, n) in the model's joint order, at times ``t``,
    and a free base's position ``base`` [m], (N, 3) along the base axes, if given."""
    coordinates = list(model.opensim_coordinates)
    ground = None
    if base is not None:
        taken = [c for c in coordinates if c in PELVIS_TRANSLATION]
        if taken:
            raise ValueError(
                f"{path_or_file}: model {model.name!r} names a joint's coordinate "
                f"{taken[0]!r}, which a .mot file gives the free base's translation; give the "
                "joint another opensim_coordinate"
            )
        ground = ground_position(model, base)
        coordinates += PELVIS_TRANSLATION
    header = ["Coordinates", "version=1", f"nRows={len(t)}", f"nColumns={len(coordinates) + 1}",
              "inDegrees=yes"]

    def cells(rows: slice) -> list:  # type: ignore[type-arg]
        angles = float_arrays(np.degrees(q[rows]))
        return angles if ground is None else angles + float_arrays(ground[rows])

    write_rows(path_or_file, header, coordinates, t, cells)


def ground_position(model: Model, base: np.ndarray) -> np.ndarray:
    """Positions ``base`` [m], (N, 3) along the model's base axes, in OpenSim's ground: x
    forward, y up, z right, the directions the model's ``[base] axes`` name."""
    from limbtrack.body.lab import lab_axes
    from limbtrack.body.spec import model_spec

    words = model_spec(model).get("base", {}).get("axes")
    if words is None:
        raise ValueError(
            f"model {model.name!r} does not say which way its base axes point, so its base's "
            "translation has no direction in OpenSim's ground; declare them in the model "
            "file, e.g. [base] axes = [\"down\", \"forward\", \"right\"] (docs/conventions.md, "
            "\"Sides\"), or write the estimate as .csv"
        )
    # The lab's axes (ISB's and OpenSim's: x forward, y up, z right) as columns in base
    # coordinates, so a row of base coordinates times them is the row in ground.
    return np.asarray(base, dtype=np.float64) @ lab_axes(words)
