"""Each sensor's rotation on its segment, calibrated from a recording's own motion.

What arbitrary motion determines without a pose, from gyroscopes alone: a hinge lets the
segments on either side differ only by a turn about its axis, so the axis is seen in both
sensors' frames (:func:`~limbtrack.calibration.mounting.hinge_axes`, Seel et al.). Where the
model says where that axis lies in each segment, the sensor's rotation follows:

- a sensor on a segment between two hinges sees two axes, which fix its rotation whole
  (Wahba's problem);
- a sensor beside one hinge sees one axis, which fixes two of its three rotation angles; the
  turn about the axis (for the distal sensor, the hinge's zero) no motion shows, and is kept
  from the model;
- a sensor beside no hinge between two sensors keeps its rotation, and is said to.

Each axis's standard deviation comes from batch means: the axes fitted to consecutive
blocks of the recording scatter about the whole recording's as its own error does, whatever
the errors' correlation in time within a block. An axis the motion leaves undetermined
(a hinge never moved, a proximal segment turned about one axis only) scatters widely and is
not used.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model
from limbtrack.body.orientation import joint_axis, quat_from_matrix, quat_to_matrix
from limbtrack.body.spec import model_spec, with_sensor_rotation
from limbtrack.calibration.mounting import hinge_axes, wahba

__all__ = ["AxisFit", "SensorChange", "ModelCalibration", "calibrate_model",
           "calibrate_recording", "summary", "BLOCKS",
           "MAX_AXIS_STD_DEG"]

#: Blocks of the recording whose axes give each axis's spread.
BLOCKS = 8
#: An axis less certain than this [deg] is left unused: the motion does not determine it.
MAX_AXIS_STD_DEG = 5.0


@dataclass(frozen=True)
class AxisFit:
    """One hinge's axis as each of its two sensors sees it (unit vectors, sensor frames)."""

    joint: str
    proximal: str
    distal: str
    axis_proximal: np.ndarray
    axis_distal: np.ndarray
    #: Standard deviation of each axis's direction [deg] (batch means).
    std_deg: float

    @property
    def used(self) -> bool:
        return self.std_deg <= MAX_AXIS_STD_DEG


@dataclass(frozen=True)
class SensorChange:
    """How a sensor's rotation changed: the angle from the model's [deg], its standard
    deviation, and the hinges it came from (none: kept from the model)."""

    sensor: str
    turned_deg: float
    std_deg: float | None
    joints: tuple[str, ...]
    #: What the motion left open: "" (the whole rotation calibrated), "the turn about the
    #: axis of J" (one axis), or why the sensor was kept.
    open: str


@dataclass(frozen=True)
class ModelCalibration:
    model: Model
    axes: list[AxisFit]
    changes: list[SensorChange]


def _gyroscope(recording, sensor: str) -> np.ndarray:  # type: ignore[no-untyped-def]
    name = f"{sensor}_gyr_x"
    if name not in recording.columns:
        raise ValueError(f"the recording has no gyroscope readings of sensor {sensor!r} "
                         f"(column {name})")
    i = recording.columns.index(name)
    return np.asarray(recording.z[:, i : i + 3], dtype=np.float64)


def _line_angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between the lines of two unit vectors [deg]: an axis fits as well either way."""
    return math.degrees(math.acos(float(np.clip(abs(np.dot(a, b)), 0.0, 1.0))))


def _hinges(model: Model) -> list[tuple[str, str, str]]:
    """(joint, proximal sensor, distal sensor) for every joint with a sensor rigid with the
    segment on each side: the gyroscopes then differ by that joint's rate alone."""
    spec = model_spec(model)
    names = [j["name"] for j in spec["joint"]]
    on = {}
    for sensor in spec["sensor"]:
        on.setdefault(sensor["frame"], sensor["name"])
    found = []
    for k, joint in enumerate(spec["joint"]):
        parent = joint.get("parent", names[k - 1] if k else "base")
        if joint["name"] in on and parent in on:
            found.append((joint["name"], on[parent], on[joint["name"]]))
    return found


def _fit(gyr_a: np.ndarray, gyr_b: np.ndarray, nominal_a: np.ndarray,
         start: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Both axes, signed as the model's axis seen through the nominal mounting (nominal_a)."""
    ja, jb = hinge_axes(gyr_a, gyr_b, start=start)
    if np.dot(ja, nominal_a) < 0:
        ja, jb = -ja, -jb
    return ja, jb


def calibrate_model(model: Model, recording) -> ModelCalibration:  # type: ignore[no-untyped-def]
    """Every sensor's rotation on its segment that the recording's motion determines through
    the hinges between sensors (see the module's description); the rest of ``model`` as it
    is. ``recording`` holds the model's gyroscope columns (``load_recording``)."""
    zero = np.zeros(model.n_joints)
    mountings = model.mountings
    fits: list[AxisFit] = []
    seen: dict[str, list[tuple[np.ndarray, np.ndarray, float, str]]] = {}
    finite = np.all(np.isfinite(recording.z), axis=1)
    for joint, proximal, distal in _hinges(model):
        gyr_a, gyr_b = _gyroscope(recording, proximal), _gyroscope(recording, distal)
        rows = finite & np.all(np.isfinite(gyr_a), axis=1) & np.all(np.isfinite(gyr_b), axis=1)
        gyr_a, gyr_b = gyr_a[rows], gyr_b[rows]
        in_a = joint_axis(model, joint, proximal, zero)
        in_b = joint_axis(model, joint, distal, zero)
        nominal_a = quat_to_matrix(mountings[proximal][1]).T @ in_a
        if len(gyr_a) < 10 * BLOCKS:
            raise ValueError(f"{len(gyr_a)} samples with both gyroscopes of {proximal!r} and "
                             f"{distal!r}: calibrating needs {10 * BLOCKS} at least")
        ja, jb = _fit(gyr_a, gyr_b, nominal_a)
        spread = []
        for block in np.array_split(np.arange(len(gyr_a)), BLOCKS):
            # From the whole recording's axes: a block's fit is to scatter about them, not
            # to find another basin of a shorter recording's cost.
            ba, bb = _fit(gyr_a[block], gyr_b[block], ja, start=(ja, jb))
            spread += [_line_angle_deg(ba, ja) ** 2, _line_angle_deg(bb, jb) ** 2]
        # Batch means: a block's axis scatters BLOCKS times as much, in variance, as the
        # whole recording's, about it; (BLOCKS - 1) for the mean fitted from the same data.
        std = math.sqrt(np.mean(spread) / (BLOCKS - 1))
        fit = AxisFit(joint, proximal, distal, ja, jb, std)
        fits.append(fit)
        if fit.used:
            seen.setdefault(proximal, []).append((ja, in_a, std, joint))
            seen.setdefault(distal, []).append((jb, in_b, std, joint))
    calibrated = model
    changes = []
    for sensor in model.sensor_names:
        nominal = quat_to_matrix(mountings[sensor][1])
        pairs = seen.get(sensor, [])
        if not pairs:
            why = ("no hinge between it and another sensor's segment"
                   if not any(sensor in (f.proximal, f.distal) for f in fits)
                   else "the motion does not determine its hinges' axes")
            changes.append(SensorChange(sensor, 0.0, None, (), f"kept: {why}"))
            continue
        joints = tuple(p[3] for p in pairs)
        std = math.sqrt(np.mean([p[2] ** 2 for p in pairs]))
        if len(pairs) >= 2:
            rotation = quat_to_matrix(wahba(np.array([p[0] for p in pairs]),
                                            np.array([p[1] for p in pairs])))
            left_open = ""
        else:
            # The smallest turn that lays the axis the sensor sees onto the model's; the
            # turn about it is what the motion cannot show.
            seen_axis, frame_axis = nominal @ pairs[0][0], pairs[0][1] / np.linalg.norm(pairs[0][1])
            rotation = _smallest_turn(seen_axis, frame_axis) @ nominal
            left_open = f"the turn about the axis of {joints[0]}"
        cos_turn = (np.trace(rotation @ nominal.T) - 1) / 2
        turned = math.degrees(math.acos(float(np.clip(cos_turn, -1, 1))))
        changes.append(SensorChange(sensor, turned, std, joints, left_open))
        calibrated = with_sensor_rotation(calibrated, sensor, quat_from_matrix(rotation))
    return ModelCalibration(calibrated, fits, changes)


def summary(calibration: ModelCalibration) -> str:
    """The table a user reads: each sensor's turn from the model's, its std, the hinges it
    came from, and what the motion left open."""
    lines = ["sensor  turned [deg]  std [deg]  hinges  left open"]
    for c in calibration.changes:
        std = f"{c.std_deg:.2f}" if c.std_deg is not None else "-"
        lines.append(f"{c.sensor}  {c.turned_deg:.2f}  {std}  {','.join(c.joints) or '-'}  "
                     f"{c.open or 'nothing'}")
    return "\n".join(lines)


def calibrate_recording(model: Model, tracked: Model, recording,  # type: ignore[no-untyped-def]
                        output: str | None = None) -> Model:
    """``model`` with the sensor rotations :func:`calibrate_model` finds for ``tracked``
    (the model less the channels left out, which ``recording`` is read for); the table
    (:func:`summary`) on standard error, and the model written to ``output`` when given.
    The model keeps every key and channel of its own."""
    import sys

    from limbtrack.io.streams import open_output

    calibration = calibrate_model(tracked, recording)
    print(summary(calibration), file=sys.stderr)
    calibrated = model
    for sensor, (_, rotation) in calibration.model.mountings.items():
        calibrated = with_sensor_rotation(calibrated, sensor, rotation)
    if output is not None:
        with open_output(output) as f:
            f.write(calibrated.to_toml())
    return calibrated


def _smallest_turn(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The rotation matrix of the smallest turn taking unit vector a onto unit vector b."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # Opposite: a half turn about any axis perpendicular to a.
        p = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        p /= np.linalg.norm(p)
        return 2 * np.outer(p, p) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * kx @ kx
