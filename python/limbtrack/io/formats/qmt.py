"""qmt example ``.mat`` files: a time vector ``t`` and one struct per body segment with
``gyr`` and ``acc`` (and ``mag`` where there is one). Read whole as a recording by
:func:`limbtrack.io.convert.load_qmt`, or here as one source of ``limbtrack convert`` per
segment (:func:`read`), which knows the segments of qmt's full-body example as the sensors of
the ``full-body``, ``arm5`` and ``arm5-left`` models (:data:`MODEL_SENSORS`). Time stamps may
come at any rate and need not be evenly spaced; they must increase strictly. Needs scipy.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from limbtrack.io.formats.sources import ReadOptions, SensorStream, in_si
from limbtrack.io.formats.table import (
    RecordingError,
    check_finite,
    check_increasing,
    require_module,
)
from limbtrack.io.formats.units import check_mag_unit

__all__ = ["MODEL_SENSORS", "NAME", "QMT_FULL_BODY", "QMT_LEFT_ARM", "QMT_RIGHT_ARM", "detect",
           "read", "read_segments"]

NAME = "qmt"
DESCRIPTION = "qmt example .mat (a time vector t, one struct per segment with gyr, acc, mag)"
#: The first bytes of a MATLAB 5 file, which scipy reads.
SIGNATURE = "MATLAB 5.0 MAT-file"

#: The left arm of the qmt full-body example, as the arm5-left model's sensors.
QMT_LEFT_ARM = {"upperarm": "upper_arm_left", "forearm": "forearm_left"}
#: Its right arm, as the arm5 model's sensors.
QMT_RIGHT_ARM = {"upperarm": "upper_arm_right", "forearm": "forearm_right"}
#: The full-body example's segments as the full-body model's sensors. Its ``lower_back``
#: sensor has no segment of the model (the trunk is one, from pelvis to sternum) and is left
#: out; ``upper_back``, on the thorax, reads what the sternum sensor does.
QMT_FULL_BODY = {
    "pelvis": "hip", "sternum": "upper_back", "head": "head",
    "lupperarm": "upper_arm_left", "lforearm": "forearm_left", "lhand": "hand_left",
    "rupperarm": "upper_arm_right", "rforearm": "forearm_right", "rhand": "hand_right",
    "lthigh": "upper_leg_left", "lshank": "lower_leg_left", "lfoot": "foot_left",
    "rthigh": "upper_leg_right", "rshank": "lower_leg_right", "rfoot": "foot_right",
}
#: Per built-in model, the model sensor each segment is.
MODEL_SENSORS = {
    model: {segment: sensor for sensor, segment in sensors.items()}
    for model, sensors in (("full-body", QMT_FULL_BODY), ("arm5", QMT_RIGHT_ARM),
                           ("arm5-left", QMT_LEFT_ARM))
}


def detect(path: str, head: str) -> bool:
    return head.startswith(SIGNATURE)


def read_segments(
    path: str | os.PathLike[str], segments: Sequence[str] | None = None
) -> tuple[str, np.ndarray, dict[str, dict[str, np.ndarray]]]:
    """The file's name, its time vector ``t`` and, per segment (``segments``, default every
    one the file has), its ``gyr`` and ``acc`` and, when present, ``mag``, each N x 3."""
    source, data, t = _open(path)
    for struct in segments or []:
        if struct not in data:
            raise RecordingError(
                source,
                f"no segment {struct!r}; the file has {', '.join(_segments(data))}",
                column=struct,
                fix="choose segments among those the file has",
            )
    return source, t, {s: _readings(source, data, s, t) for s in segments or _segments(data)}


def read(path: str, options: ReadOptions) -> list[SensorStream]:
    """Every segment of the file as one sensor labelled with its struct's name, known in the
    models of :data:`MODEL_SENSORS` by their sensors' names; the readings are qmt's, rad/s
    and m/s^2 (``options.units`` may say otherwise)."""
    source, t, segments = read_segments(path)
    units = {"gyr": "rad/s", "acc": "m/s^2", "mag": "normalized", **options.units}
    streams = []
    for segment, readings in segments.items():
        streams.append(SensorStream(
            label=segment, source=source, key=t, exact=False, t=t, wrap=None,
            readings=in_si(readings, units),
            mag_unit=check_mag_unit(units["mag"]) if "mag" in readings else None,
            aliases={model: names[segment] for model, names in MODEL_SENSORS.items()
                     if segment in names},
        ))
    return streams


def _open(path: str | os.PathLike[str]) -> tuple[str, dict, np.ndarray]:  # type: ignore[type-arg]
    """The file's name, its variables and its time vector."""
    scipy_io = require_module("scipy.io", "data", ".mat files")
    source = os.fspath(path)
    try:
        data = scipy_io.loadmat(source, squeeze_me=True, struct_as_record=False)
    except FileNotFoundError:
        raise FileNotFoundError(2, "No such file or directory", source) from None
    except (ValueError, TypeError, OSError) as e:
        raise RecordingError(source, f"not a MATLAB .mat file ({e})") from None
    if "t" not in data:
        raise RecordingError(
            source,
            "no time vector 't'",
            column="t",
            fix="the file needs 't' (s), one entry per sample",
        )
    t = np.atleast_1d(np.asarray(data["t"], dtype=np.float64)).ravel()
    check_increasing(source, "t", t)
    return source, data, t


def _segments(data: dict) -> list[str]:  # type: ignore[type-arg]
    return sorted(k for k in data if not k.startswith("__") and k != "t")


def _readings(source: str, data: dict, struct: str, t: np.ndarray) -> dict[str, np.ndarray]:  # type: ignore[type-arg]
    """The segment's gyr and acc, and its mag if it has one, each (N, 3)."""
    entry = data[struct]
    readings = {}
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
        readings[channel] = values
    return readings
