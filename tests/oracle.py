"""A slow, plain numpy model of the arm5 IMUs, written from the arm's definition alone.

It computes forward kinematics with 4x4 homogeneous matrices and gets every derivative by
finite differences in time along a trajectory whose q(t) is known in closed form, so it shares
nothing with an analytic implementation (no Jacobians, no velocity propagation) and can check
one.

Conventions of arm5: standard DH, T_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i); base x
down along gravity, y forward, z = x × y to the right; sensors aligned with their parent frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

L_UPPER = 0.30
L_FORE = 0.25

#: (a, alpha, d, offset) of joints 1..5.
DH = [
    (0.0, np.pi / 2, 0.0, 0.0),
    (0.0, np.pi / 2, 0.0, np.pi / 2),
    (0.0, np.pi / 2, L_UPPER, np.pi / 2),
    (0.0, -np.pi / 2, 0.0, 0.0),
    (0.0, 0.0, L_FORE, 0.0),
]

#: sensor name -> (parent frame, position in the parent frame [m]).
SENSORS = {
    "upperarm": (3, np.array([0.0, -0.15, 0.04])),
    "forearm": (5, np.array([0.03, 0.0, -0.05])),
}

GRAVITY = np.array([9.81, 0.0, 0.0])  # base x points down
DIP = np.radians(58.0)
MAGNETIC_FIELD = np.array([np.sin(DIP), np.cos(DIP), 0.0])


def rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], dtype=float)


def rot_x(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]], dtype=float)


def trans_z(d: float) -> np.ndarray:
    out = np.eye(4)
    out[2, 3] = d
    return out


def trans_x(a: float) -> np.ndarray:
    out = np.eye(4)
    out[0, 3] = a
    return out


def frame(q: np.ndarray, k: int) -> np.ndarray:
    """Pose of frame k in the base frame, T_0^k, for joint angles q."""
    pose = np.eye(4)
    for (a, alpha, d, offset), qi in zip(DH[:k], q[:k], strict=True):
        pose = pose @ rot_z(qi + offset) @ trans_z(d) @ trans_x(a) @ rot_x(alpha)
    return pose


def sensor_pose(
    q: np.ndarray, sensor: str, sensors: dict[str, tuple[int, np.ndarray]] = SENSORS
) -> tuple[np.ndarray, np.ndarray]:
    """Orientation R_0^s and position p_0 of a sensor in the base frame."""
    parent, offset = sensors[sensor]
    pose = frame(q, parent)
    rotation = pose[:3, :3]
    return rotation, rotation @ offset + pose[:3, 3]


@dataclass
class SineTrajectory:
    """q_j(t) = centre_j + amplitude_j sin(2 pi freq_j t + phase_j), with exact derivatives."""

    centre: np.ndarray
    amplitude: np.ndarray
    freq: np.ndarray
    phase: np.ndarray

    @classmethod
    def random(cls, rng: np.random.Generator, n: int = 5) -> SineTrajectory:
        return cls(
            centre=rng.uniform(-1.0, 1.0, n),
            amplitude=rng.uniform(0.2, 1.0, n),
            freq=rng.uniform(0.2, 1.5, n),
            phase=rng.uniform(0, 2 * np.pi, n),
        )

    def _arg(self, t: float) -> np.ndarray:
        return 2 * np.pi * self.freq * t + self.phase

    def q(self, t: float) -> np.ndarray:
        return self.centre + self.amplitude * np.sin(self._arg(t))

    def dq(self, t: float) -> np.ndarray:
        return self.amplitude * 2 * np.pi * self.freq * np.cos(self._arg(t))

    def ddq(self, t: float) -> np.ndarray:
        return -self.amplitude * (2 * np.pi * self.freq) ** 2 * np.sin(self._arg(t))


def _vee(skew: np.ndarray) -> np.ndarray:
    antisymmetric = 0.5 * (skew - skew.T)
    return np.array([antisymmetric[2, 1], antisymmetric[0, 2], antisymmetric[1, 0]])


def readings(
    q_of_t: Callable[[float], np.ndarray],
    t: float,
    h: float = 1e-4,
    sensors: dict[str, tuple[int, np.ndarray]] = SENSORS,
) -> dict[str, np.ndarray]:
    """Noise-free readings at time t of every sensor channel, keyed ``<sensor>_<channel>``.

    Angular velocity in the sensor frame is vee(R^T dR/dt) and the sensor point's
    acceleration is d^2p/dt^2, both by central differences with step h (error O(h^2)).
    """
    out = {}
    for sensor in sensors:
        r_before, p_before = sensor_pose(q_of_t(t - h), sensor, sensors)
        r_now, p_now = sensor_pose(q_of_t(t), sensor, sensors)
        r_after, p_after = sensor_pose(q_of_t(t + h), sensor, sensors)
        omega = _vee(r_now.T @ (r_after - r_before) / (2 * h))
        accel = (p_after - 2 * p_now + p_before) / h**2
        out[f"{sensor}_gyr"] = omega
        out[f"{sensor}_acc"] = r_now.T @ (accel - GRAVITY)
        out[f"{sensor}_mag"] = r_now.T @ MAGNETIC_FIELD
    return out


def measurement_vector(reading: dict[str, np.ndarray], columns: list[str]) -> np.ndarray:
    """The readings in the order of named columns such as ``forearm_acc_y``."""
    axis = {"x": 0, "y": 1, "z": 2}
    return np.array([reading[c[:-2]][axis[c[-1]]] for c in columns])
