"""qmt example ``.mat`` files: one struct per body segment with ``gyr`` and ``acc`` and a time
vector ``t``, read as a :class:`~limbtrack.io.recording.Recording` whose columns are
``<sensor>_<channel>_<axis>``. Time stamps may come at any rate and need not be evenly spaced;
they must increase strictly. Needs scipy.
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np

from limbtrack.io.formats.table import (
    RecordingError,
    check_finite,
    check_increasing,
    require_module,
)
from limbtrack.io.recording import AXES, Recording

__all__ = ["QMT_LEFT_ARM", "QMT_RIGHT_ARM", "load_qmt"]

#: The left arm of the qmt full-body example, as the arm5-left model's sensors.
QMT_LEFT_ARM = {"upperarm": "upper_arm_left", "forearm": "forearm_left"}
#: Its right arm, as the arm5 model's sensors.
QMT_RIGHT_ARM = {"upperarm": "upper_arm_right", "forearm": "forearm_right"}


def load_qmt(path: str | os.PathLike[str], segments: Mapping[str, str] | None = None) -> Recording:
    """Read segments of a qmt-style ``.mat`` file (a time vector ``t`` and one struct per
    segment with ``gyr`` and ``acc``, N x 3) as a recording.

    ``segments`` maps limbtrack sensor names to struct names (default: the left arm,
    :data:`QMT_LEFT_ARM`, for arm5-left; :data:`QMT_RIGHT_ARM` is the right arm, for arm5). Columns
    are ``<sensor>_gyr_<axis>`` and ``<sensor>_acc_<axis>``; a struct's ``mag``, when present, is
    read too.
    """
    scipy_io = require_module("scipy.io", "data", ".mat files")
    source = os.fspath(path)
    segments = dict(QMT_LEFT_ARM if segments is None else segments)
    if not segments:
        raise ValueError("load_qmt: name at least one segment")
    try:
        data = scipy_io.loadmat(source, squeeze_me=True, struct_as_record=False)
    except FileNotFoundError:
        raise FileNotFoundError(2, "No such file or directory", source) from None
    except (ValueError, TypeError, OSError) as e:
        raise RecordingError(source, f"not a MATLAB .mat file ({e})") from None
    structs = sorted(k for k in data if not k.startswith("__") and k != "t")
    if "t" not in data:
        raise RecordingError(
            source,
            "no time vector 't'",
            column="t",
            fix="the file needs 't' (s), one entry per sample",
        )
    t = np.atleast_1d(np.asarray(data["t"], dtype=np.float64)).ravel()
    check_increasing(source, "t", t)
    columns: list[str] = []
    blocks: list[np.ndarray] = []
    for sensor, struct in segments.items():
        if struct not in data:
            raise RecordingError(
                source,
                f"no segment {struct!r}; the file has {', '.join(structs)}",
                column=struct,
                fix="choose segments among those the file has",
            )
        entry = data[struct]
        for channel in ("gyr", "acc", "mag"):
            if not hasattr(entry, channel):
                if channel == "mag":
                    continue
                raise RecordingError(
                    source, f"segment {struct!r} has no {channel!r}", column=f"{struct}.{channel}"
                )
            values = np.asarray(getattr(entry, channel), dtype=np.float64)
            field = f"{struct}.{channel}"
            if values.shape != (len(t), 3):
                raise RecordingError(
                    source,
                    f"shape {values.shape}, expected ({len(t)}, 3) like 't'",
                    column=field,
                    fix="one row of x, y, z per time stamp",
                )
            check_finite(source, field, values, "readings must be finite in every sample")
            blocks.append(values)
            columns += [f"{sensor}_{channel}_{a}" for a in AXES]
    return Recording(t, np.hstack(blocks), columns, source)
