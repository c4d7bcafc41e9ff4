"""Orientations: quaternion arithmetic, forward kinematics of a model's chain (its frames'
rotations and origins), and the earth frame a model's base frame is tied to.

Quaternions are [w, x, y, z] arrays of shape (4,) or (N, 4); ``a_from_b`` rotates vectors
given in frame b into frame a, so products read right to left:
``earth_from_sensor = quat_mul(earth_from_base, base_from_sensor)``.
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from limbtrack._core import Model
from limbtrack.body.spec import model_spec

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python 3.10 only
    import tomli as tomllib

__all__ = [
    "quat_mul",
    "quat_conj",
    "quat_normalize",
    "quat_from_matrix",
    "quat_to_matrix",
    "quat_about",
    "quat_angle",
    "rotate",
    "sensor_orientation",
    "sensor_pose",
    "sensor_poses",
    "sensor_positions",
    "frame_parents",
    "frame_poses",
    "frame_rotations",
    "joint_axis",
    "earth_from_base",
    "vertical",
    "OrientationErrors",
    "orientation_errors",
]


def quat_normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b``, row by row (either may be a single quaternion)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    w1, x1, y1, z1 = np.moveaxis(a, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """The inverse of a unit quaternion."""
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_about(axis: Sequence[float] | np.ndarray, angle: float | np.ndarray) -> np.ndarray:
    """Rotation by ``angle`` [rad] about ``axis`` (normalized here)."""
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def quat_angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle [rad] of each quaternion, in [0, pi]."""
    q = quat_normalize(q)
    return 2.0 * np.arccos(np.clip(np.abs(q[..., 0]), 0.0, 1.0))


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4)."""
    w, x, y, z = np.moveaxis(quat_normalize(q), -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quat_from_matrix(r: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) with w >= 0 of rotation matrices (..., 3, 3).

    Takes the square root of the largest of the four diagonal combinations, so it is accurate
    for every rotation, including half turns.
    """
    r = np.asarray(r, dtype=np.float64)
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    candidates = np.stack(
        [1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22],
        axis=-1,
    )
    pick = np.argmax(candidates, axis=-1)
    s = np.sqrt(np.maximum(np.take_along_axis(candidates, pick[..., None], -1)[..., 0], 1e-300))
    d21, d02, d10 = (
        r[..., 2, 1] - r[..., 1, 2],
        r[..., 0, 2] - r[..., 2, 0],
        r[..., 1, 0] - r[..., 0, 1],
    )
    s01, s02, s12 = (
        r[..., 0, 1] + r[..., 1, 0],
        r[..., 0, 2] + r[..., 2, 0],
        r[..., 1, 2] + r[..., 2, 1],
    )
    rows = [
        np.stack([s * s, d21, d02, d10], -1),
        np.stack([d21, s * s, s01, s02], -1),
        np.stack([d02, s01, s * s, s12], -1),
        np.stack([d10, s02, s12, s * s], -1),
    ]
    q = np.choose(pick[..., None], rows) / (2.0 * s[..., None])
    q = np.where(q[..., :1] < 0, -q, q)
    return quat_normalize(q)


@dataclass(frozen=True)
class OrientationErrors:
    """Per-sample error angles [rad], each (N,): total, heading and inclination."""

    total: np.ndarray
    heading: np.ndarray
    inclination: np.ndarray


def orientation_errors(
    estimate: np.ndarray,
    reference: np.ndarray,
    vertical: Sequence[float] | np.ndarray = (0.0, 0.0, 1.0),
) -> OrientationErrors:
    """Error angles of ``frame_from_sensor`` quaternions (N, 4) against a reference (N, 4),
    both relative to one frame in which ``vertical`` points up (default z, as in the ENU
    earth frame).

    With the error quaternion e = estimate * reference^-1 (a rotation in that frame) and e_v
    the part of its vector along the vertical: total = 2 acos |e_w| (the geodesic angle),
    heading = 2 atan(|e_v| / |e_w|) (the rotation about the vertical), inclination =
    2 acos sqrt(e_w^2 + e_v^2) (the rest: the angle between the estimated and the true
    vertical seen from the sensor). Rows with a NaN give NaN.
    """
    estimate = np.asarray(estimate, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if estimate.shape != reference.shape or estimate.ndim != 2 or estimate.shape[1] != 4:
        raise ValueError(
            f"expected estimate and reference of shape (N, 4), got {estimate.shape} and "
            f"{reference.shape}"
        )
    up = np.asarray(vertical, dtype=np.float64)
    up = up / np.linalg.norm(up)
    with np.errstate(invalid="ignore", divide="ignore"):
        e = quat_normalize(quat_mul(quat_normalize(estimate), quat_conj(quat_normalize(reference))))
        w, v = np.abs(e[:, 0]), e[:, 1:] @ up
        total = 2.0 * np.arccos(np.clip(w, 0.0, 1.0))
        heading = 2.0 * np.arctan2(np.abs(v), w)
        inclination = 2.0 * np.arccos(np.clip(np.sqrt(w**2 + v**2), 0.0, 1.0))
    return OrientationErrors(total, heading, inclination)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v`` (..., 3) rotated by ``q``: ``a_from_b`` applied to vectors in frame b."""
    return np.einsum("...ij,...j->...i", quat_to_matrix(q), np.asarray(v, dtype=np.float64))


def _dh_rotation(theta: np.ndarray, alpha: float) -> np.ndarray:
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    zero, one = np.zeros_like(theta), np.ones_like(theta)
    return np.stack(
        [
            np.stack([ct, -st * ca, st * sa], -1),
            np.stack([st, ct * ca, -ct * sa], -1),
            np.stack([zero, sa * one, ca * one], -1),
        ],
        axis=-2,
    )


def frame_poses(model: Model, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``base_from_frame`` rotation matrices (N, 3, 3) and origins (N, 3), m, in the base
    frame, of every frame of the chain ("base" and one per joint, by joint name) at joint
    angles ``q`` (N, n), by forward kinematics (standard DH,
    ``Rz(q + offset) Tz(d) Tx(a) Rx(alpha)``)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    joints = _chain_spec(model)["joint"]
    if q.shape[1] != len(joints):
        raise ValueError(
            f"model {model.name!r} has {len(joints)} joints, got joint angles of shape {q.shape}"
        )
    frames: dict[str, tuple[np.ndarray, np.ndarray]] = {
        "base": (np.broadcast_to(np.eye(3), (len(q), 3, 3)), np.zeros((len(q), 3)))
    }
    previous = "base"
    for k, joint in enumerate(joints):
        rotation, origin = frames[joint.get("parent", previous)]
        theta = q[:, k] + np.radians(joint.get("offset_deg", 0.0))
        link = _dh_rotation(theta, np.radians(joint.get("alpha_deg", 0.0)))
        # The child's origin: d along the parent's z, then a along the child's x.
        offset = joint.get("d", 0.0) * rotation[:, :, 2] + joint.get("a", 0.0) * (
            np.cos(theta)[:, None] * rotation[:, :, 0] + np.sin(theta)[:, None] * rotation[:, :, 1]
        )
        frames[joint["name"]] = (rotation @ link, origin + offset)
        previous = joint["name"]
    return frames


def frame_rotations(model: Model, q: np.ndarray) -> dict[str, np.ndarray]:
    """``base_from_frame`` rotation matrices (N, 3, 3) of every frame of the chain ("base" and
    one per joint, by joint name) at joint angles ``q`` (N, n): the rotations of
    :func:`frame_poses`."""
    return {name: rotation for name, (rotation, _) in frame_poses(model, q).items()}


def _chain_spec(model: Model) -> dict[str, Any]:
    """The model's document, parsed once per model text: forward kinematics runs per block
    of a live stream, and parsing the TOML would cost more than the kinematics. Read only."""
    return _parsed(model.to_toml())


@functools.lru_cache(maxsize=8)
def _parsed(toml: str) -> dict[str, Any]:
    return tomllib.loads(toml)


def _sensor_entry(model: Model, sensor: str | None) -> dict:  # type: ignore[type-arg]
    sensors = {s["name"]: s for s in _chain_spec(model)["sensor"]}
    if sensor is None:
        if len(sensors) != 1:
            raise ValueError(
                f"model {model.name!r} has several sensors ({', '.join(sensors)}); name one"
            )
        sensor = next(iter(sensors))
    if sensor not in sensors:
        raise ValueError(
            f"model {model.name!r} has no sensor {sensor!r}; its sensors are {', '.join(sensors)}"
        )
    return sensors[sensor]


def sensor_orientation(model: Model, q: np.ndarray, sensor: str | None = None) -> np.ndarray:
    """``base_from_sensor`` quaternions (N, 4) at joint angles ``q`` (N, n): forward
    kinematics of the chain and the sensor's mounting rotation. ``sensor`` defaults to the
    model's only sensor.
    """
    return sensor_pose(model, q, sensor)[1]


def sensor_pose(
    model: Model, q: np.ndarray, sensor: str | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The sensor's origin in the base frame (N, 3), m, and its ``base_from_sensor``
    quaternions (N, 4) at joint angles ``q`` (N, n); ``sensor`` defaults to the model's only
    sensor."""
    return sensor_poses(model, q)[_sensor_entry(model, sensor)["name"]]


def sensor_poses(model: Model, q: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """:func:`sensor_pose` of every sensor, by name, from one pass of forward kinematics."""
    frames = frame_poses(model, q)
    poses = {}
    for entry in _chain_spec(model)["sensor"]:
        base_from_frame = frames[entry["frame"]][0]
        frame_from_sensor = quat_to_matrix(np.asarray(entry.get("rotation", [1.0, 0, 0, 0])))
        poses[entry["name"]] = (_sensor_origin(entry, frames),
                                quat_from_matrix(base_from_frame @ frame_from_sensor))
    return poses


def sensor_positions(model: Model, q: np.ndarray) -> dict[str, np.ndarray]:
    """The origins of :func:`sensor_poses` alone, (N, 3) per sensor, m."""
    frames = frame_poses(model, q)
    return {entry["name"]: _sensor_origin(entry, frames)
            for entry in _chain_spec(model)["sensor"]}


def _sensor_origin(entry: dict[str, Any],
                   frames: dict[str, tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    base_from_frame, origin = frames[entry["frame"]]
    return origin + base_from_frame @ np.asarray(entry.get("position", [0.0, 0.0, 0.0]))


def frame_parents(model: Model) -> dict[str, str]:
    """The frame each joint's frame hangs from, by joint name ("base" for the root)."""
    parents, previous = {}, "base"
    for joint in _chain_spec(model)["joint"]:
        parents[joint["name"]] = joint.get("parent", previous)
        previous = joint["name"]
    return parents


def joint_axis(model: Model, joint: str, sensor: str, q: np.ndarray) -> np.ndarray:
    """The axis of ``joint`` (z of its parent frame) in the coordinates of the frame ``sensor``
    is rigid with (its segment frame, before the mounting rotation), at joint angles ``q``
    (n,); shape (3,)."""
    spec = model_spec(model)
    names = [j["name"] for j in spec["joint"]]
    if joint not in names:
        raise ValueError(f"model {model.name!r} has no joint {joint!r}; joints: {', '.join(names)}")
    k = names.index(joint)
    parent = spec["joint"][k].get("parent", names[k - 1] if k else "base")
    frames = frame_rotations(model, np.asarray(q, dtype=np.float64)[None, :])
    segment = frames[_sensor_entry(model, sensor)["frame"]][0]
    return segment.T @ frames[parent][0][:, 2]


def vertical(model: Model) -> np.ndarray:
    """The unit vector pointing up in the model's base frame: against its gravity."""
    up = -np.asarray(model_spec(model)["gravity"], dtype=np.float64)
    if np.linalg.norm(up) == 0:
        raise ValueError(f"model {model.name!r}: gravity is zero, so 'up' is undefined")
    return up / np.linalg.norm(up)


def earth_from_base(model: Model) -> np.ndarray:
    """The rotation from the model's base frame to the ENU earth frame (x east, y north, z up).

    Up is against the model's gravity; north is the horizontal part of its field, which the
    model's field therefore must have (a field along the vertical leaves north undefined).
    """
    up = vertical(model)
    field = np.asarray(model_spec(model)["field"], dtype=np.float64)
    north = field - np.dot(field, up) * up
    if np.linalg.norm(north) < 1e-9 * max(1.0, float(np.linalg.norm(field))):
        raise ValueError(
            f"model {model.name!r}: the field has no horizontal part, so north is undefined"
        )
    north = north / np.linalg.norm(north)
    east = np.cross(north, up)
    # Rows are the earth axes in base coordinates, so this matrix maps base to earth.
    return quat_from_matrix(np.stack([east, north, up]))
