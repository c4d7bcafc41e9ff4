"""Random serial chains as model files, for testing and timing estimators beyond ``arm5``.

A chain of n revolute joints gets a sensor on every k-th segment and on the last one::

    from limbtrack import Model
    from limbtrack.body.chains import serial_chain

    model = Model.from_toml(serial_chain(9, sensor_every=3, seed=1))
    model.sensor_names  # ['s3', 's6', 's9']

The text is an ordinary model file (docs/conventions.md), so it can be saved and edited, and
``limbtrack track --model chain.toml`` reads it.
"""

from __future__ import annotations

import numpy as np

from limbtrack.body.spec import _to_toml

__all__ = ["limbed_tree", "serial_chain"]

#: Gravity and field of ``arm5``: base x down, field at 58 degrees dip.
_GRAVITY = (9.81, 0.0, 0.0)
_FIELD = (0.848048096156426, 0.529919264233205, 0.0)
#: Link lengths (DH a and d) are drawn from this range, m: the size of human segments.
_LENGTH_M = (0.05, 0.30)
#: Sensors sit within this distance of their frame's origin along each axis, m.
_MOUNT_M = 0.05


def serial_chain(n_joints: int, sensor_every: int = 1, seed: int = 0) -> str:
    """TOML text of a serial chain with ``n_joints`` revolute joints ``q1..qn``.

    Sensors ``s<j>`` (gyr, acc, mag) are rigid with the frames of joints ``sensor_every``,
    ``2 * sensor_every``, ... and always with the last joint's, each at a random point near
    the frame's origin with a random mounting rotation. Each joint has random DH lengths
    ``a`` and ``d`` in 0.05-0.30 m and a random twist ``alpha``. Noise: gyr 0.01 rad/s, acc
    0.05 m/s^2, mag 0.01 (std), white jerk 20 rad^2/s^5. The same arguments give the same text.
    """
    if isinstance(n_joints, bool) or not isinstance(n_joints, (int, np.integer)) or n_joints < 1:
        raise ValueError(f"n_joints must be a positive integer, not {n_joints!r}")
    if (
        isinstance(sensor_every, bool)
        or not isinstance(sensor_every, (int, np.integer))
        or sensor_every < 1
    ):
        raise ValueError(f"sensor_every must be a positive integer, not {sensor_every!r}")
    rng = np.random.default_rng(seed)
    joints = []
    for j in range(1, n_joints + 1):
        a, d = rng.uniform(*_LENGTH_M, size=2)
        joints.append({
            "name": f"q{j}",
            "a": _rounded(a),
            "d": _rounded(d),
            "alpha_deg": _rounded(rng.uniform(-180.0, 180.0)),
        })
    sensors = []
    for j in sorted({*range(sensor_every, n_joints + 1, sensor_every), n_joints}):
        position = rng.uniform(-_MOUNT_M, _MOUNT_M, size=3)
        rotation = rng.normal(size=4)
        rotation *= np.sign(rotation[0]) / np.linalg.norm(rotation)
        sensors.append({
            "name": f"s{j}",
            "frame": f"q{j}",
            "position": [_rounded(v) for v in position],
            "rotation": [_rounded(v, 12) for v in rotation],
        })
    return _to_toml({
        "name": f"chain{n_joints}",
        "gravity": list(_GRAVITY),
        "field": list(_FIELD),
        "noise": {"gyr": 0.01, "acc": 0.05, "mag": 0.01, "jerk": 20.0},
        "joint": joints,
        "sensor": sensors,
    })


#: One limb of ``limbed_tree``: arm5's joints (spherical shoulder, elbow, forearm), with the
#: upper-arm and forearm lengths, m, and its two sensors' positions in their frames, m.
_LIMB = (
    {"alpha_deg": 90.0, "offset_deg": 90.0},
    {"alpha_deg": 90.0, "offset_deg": 90.0},
    {"alpha_deg": 90.0, "offset_deg": 90.0, "d": 0.30},
    {"alpha_deg": -90.0},
    {"d": 0.25},
)
_LIMB_SENSORS = ((2, [0.0, -0.15, 0.04]), (4, [0.03, 0.0, -0.05]))


def limbed_tree(limbs: int) -> str:
    """TOML text of a tree: a root segment (three Euler-type joints ``r1..r3`` on a free
    base, one sensor ``root``) carrying ``limbs`` limbs of arm5's build, each of 5 joints and
    two sensors (``u<i>`` on the upper segment, ``f<i>`` on the lower). The limbs hang from
    points 0.1 m apart along the root frame's z axis, as arms and legs from a trunk: each
    sensor depends on the root and its own limb only. ``limbs`` = 1 is a chain of 8 joints;
    6 limbs make 33 joints and 13 sensors, the size of ``full-body``."""
    if isinstance(limbs, bool) or not isinstance(limbs, (int, np.integer)) or limbs < 1:
        raise ValueError(f"limbs must be a positive integer, not {limbs!r}")
    joints: list[dict] = [
        {"name": "r1", "alpha_deg": 90.0},
        {"name": "r2", "alpha_deg": 90.0, "offset_deg": 90.0},
        {"name": "r3", "alpha_deg": 90.0, "offset_deg": 90.0},
    ]
    sensors = [{"name": "root", "frame": "r3", "position": [0.0, 0.1, 0.05]}]
    for i in range(1, limbs + 1):
        names = [f"l{i}q{j}" for j in range(1, len(_LIMB) + 1)]
        for j, (name, link) in enumerate(zip(names, _LIMB, strict=True)):
            joint = {"name": name, **link}
            if j == 0:
                # Side by side along the root's z; the 90 degrees offset of the limb's first
                # joint turns the root frame (arm5's base turned about z) back to arm5's.
                joint["parent"] = "r3"
                joint["d"] = _rounded(0.1 * (i - (limbs + 1) / 2))
            joints.append(joint)
        for (frame, position), prefix in zip(_LIMB_SENSORS, "uf", strict=True):
            sensors.append({"name": f"{prefix}{i}", "frame": names[frame], "position": position})
    return _to_toml({
        "name": f"tree{limbs}",
        "gravity": list(_GRAVITY),
        "field": list(_FIELD),
        "base": {"free": True},
        "noise": {"gyr": 0.01, "acc": 0.05, "mag": 0.01, "jerk": 20.0},
        "joint": joints,
        "sensor": sensors,
    })


def _rounded(value: float, digits: int = 4) -> float:
    # Short numbers keep the file readable; millimetres and 1e-4 degrees are plenty.
    return round(float(value), digits)
