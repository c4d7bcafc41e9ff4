"""Random serial chains as model files, for testing and timing estimators beyond ``arm5``.

A chain of n revolute joints gets a sensor on every k-th segment and on the last one::

    from limbtrack import Model
    from limbtrack.chains import serial_chain

    model = Model.from_toml(serial_chain(9, sensor_every=3, seed=1))
    model.sensor_names  # ['s3', 's6', 's9']

The text is an ordinary model file (docs/conventions.md), so it can be saved and edited, and
``limbtrack track --model chain.toml`` reads it.
"""

from __future__ import annotations

import numpy as np

from limbtrack.spec import _to_toml

__all__ = ["serial_chain"]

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


def _rounded(value: float, digits: int = 4) -> float:
    # Short numbers keep the file readable; millimetres and 1e-4 degrees are plenty.
    return round(float(value), digits)
