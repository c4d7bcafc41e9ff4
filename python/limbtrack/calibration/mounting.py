"""Where a real IMU sits on its segment, and how its earth frame is turned.

- :func:`mounting_from_poses` (an N-pose and a T-pose, as the seed does) and
  :func:`mounting_from_functional` (rest plus a movement of one known joint): the rotation
  from the sensor to the segment frame it is rigid with (the model's sensor ``rotation``);
- :func:`hinge_axes`: a hinge joint's axis in the frames of the two sensors on either side,
  from their gyroscopes alone (Seel et al., 2012), for recordings without a known movement;
- :func:`heading_offset`: the rotation about the vertical between two earth frames that agree
  on the vertical (e.g. an optical frame and a magnetometer-free estimate's).

Vectors are per-sample rows (N, 3) in the sensor frame unless said otherwise; quaternions
[w, x, y, z].
"""


from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from limbtrack._core import Model
from limbtrack.body.orientation import (
    frame_rotations,
    joint_axis,
    quat_about,
    quat_conj,
    quat_from_matrix,
    quat_mul,
    quat_normalize,
)
from limbtrack.body.spec import model_spec
from limbtrack.calibration.sensors import MIN_REST_SAMPLES, checked_rows, unit_rows

__all__ = [
    "heading_offset",
    "align_heading",
    "hinge_axes",
    "hinge_information",
    "mounting_from_axis",
    "mounting_from_functional",
    "mounting_from_poses",
    "wahba",
]


def wahba(
    sensor_vectors: np.ndarray, frame_vectors: np.ndarray, weights: Sequence[float] | None = None
) -> np.ndarray:
    """The rotation ``frame_from_sensor`` (quaternion) that best maps each vector seen in the
    sensor frame onto the same vector known in the segment frame (Wahba's problem, by SVD).

    Needs at least two vectors that are not parallel.
    """
    s = unit_rows(checked_rows("sensor_vectors", sensor_vectors))
    f = unit_rows(checked_rows("frame_vectors", frame_vectors))
    if s.shape != f.shape:
        raise ValueError(f"wahba: {len(s)} sensor vectors but {len(f)} frame vectors")
    w = np.ones(len(s)) if weights is None else np.asarray(weights, dtype=np.float64)
    b = (w[:, None, None] * f[:, :, None] * s[:, None, :]).sum(axis=0)
    u, sv, vt = np.linalg.svd(b)
    if sv[1] < 1e-6 * max(sv[0], 1e-300):
        raise ValueError(
            "the vectors are (nearly) parallel, which leaves the rotation about them free; "
            "use poses or movements whose directions differ"
        )
    d = np.diag([1.0, 1.0, np.linalg.det(u) * np.linalg.det(vt)])
    return quat_from_matrix(u @ d @ vt)


def _frame_up(model: Model, sensor: str, q: Sequence[float] | np.ndarray) -> np.ndarray:
    """Up (against gravity) in the coordinates of the frame ``sensor`` is rigid with, at pose q."""
    spec = model_spec(model)
    frame = next((s["frame"] for s in spec["sensor"] if s["name"] == sensor), None)
    if frame is None:
        raise ValueError(f"model {model.name!r} has no sensor {sensor!r}")
    base_from_frame = frame_rotations(model, np.asarray(q, dtype=np.float64)[None, :])[frame][0]
    return unit_rows(base_from_frame.T @ -np.asarray(spec["gravity"], dtype=np.float64))


def _check_pose(model: Model, q: Sequence[float] | np.ndarray, what: str) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64).ravel()
    if q.shape != (model.n_joints,):
        raise ValueError(f"{what}: expected {model.n_joints} joint angles, got {q.size}")
    return q


def mounting_from_poses(
    model: Model, sensor: str, poses: Sequence[tuple[Sequence[float] | np.ndarray, np.ndarray]]
) -> np.ndarray:
    """``frame_from_sensor`` from still poses of known joint angles (e.g. the N-pose and the
    T-pose): each pose pairs its joint angles with the accelerometer readings taken there,
    (N, 3) or the mean (3,). Two poses whose gravity directions differ in the segment frame fix
    the rotation (the seed's calibration).
    """
    if len(poses) < 2:
        raise ValueError("mounting_from_poses: need at least two poses (e.g. N-pose and T-pose)")
    seen, known = [], []
    for k, (q, acc) in enumerate(poses):
        q = _check_pose(model, q, f"pose {k + 1}")
        acc = np.atleast_2d(np.asarray(acc, dtype=np.float64))
        seen.append(unit_rows(checked_rows(f"pose {k + 1} acc", acc).mean(axis=0)))
        known.append(_frame_up(model, sensor, q))
    return wahba(np.array(seen), np.array(known))


def _principal_axis(gyr: np.ndarray) -> np.ndarray:
    """The rotation axis of a single-axis movement, signed so that the movement starts
    (reaches its largest excursion) in the positive sense about it."""
    _, _, vt = np.linalg.svd(gyr, full_matrices=False)
    axis = vt[0]
    angle = np.cumsum(gyr @ axis)
    return axis if angle[np.argmax(np.abs(angle))] >= 0 else -axis


def mounting_from_axis(
    model: Model,
    sensor: str,
    q_rest: Sequence[float] | np.ndarray,
    acc_rest: np.ndarray,
    joint: str,
    axis_sensor: Sequence[float] | np.ndarray,
    q_axis: Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """``frame_from_sensor`` from a still pose and one joint axis seen by the sensor.

    At rest in pose ``q_rest`` the accelerometer (``acc_rest``, (N, 3) or (3,)) gives the
    vertical; ``axis_sensor`` is the axis of ``joint`` in the sensor frame (at pose ``q_axis``,
    default ``q_rest``), e.g. from :func:`hinge_axes` or a movement of that joint alone. The two
    directions fix the rotation when the axis is not vertical.
    """
    q_rest = _check_pose(model, q_rest, "q_rest")
    q_axis = q_rest if q_axis is None else _check_pose(model, q_axis, "q_axis")
    up_seen = unit_rows(checked_rows("acc_rest", np.atleast_2d(acc_rest)).mean(axis=0))
    axis_seen = unit_rows(np.asarray(axis_sensor, dtype=np.float64))
    known = np.array(
        [_frame_up(model, sensor, q_rest), unit_rows(joint_axis(model, joint, sensor, q_axis))]
    )
    return wahba(np.array([up_seen, axis_seen]), known)


def mounting_from_functional(
    model: Model,
    sensor: str,
    q_rest: Sequence[float] | np.ndarray,
    acc_rest: np.ndarray,
    joint: str,
    gyr_movement: np.ndarray,
    q_movement: Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """``frame_from_sensor`` from a still pose plus a movement of one joint alone: out in the
    joint's positive direction and back, about pose ``q_movement`` (default ``q_rest``).

    The gyroscope turns about the joint's axis during the movement: its principal axis of
    ``gyr_movement`` (bias removed), signed by the direction the movement starts in, goes to
    :func:`mounting_from_axis`.
    """
    names = list(model.joint_names)
    if joint not in names:
        raise ValueError(f"model {model.name!r} has no joint {joint!r}; joints: {', '.join(names)}")
    if names.index(joint) not in model.depends_on(sensor):
        raise ValueError(f"joint {joint!r} does not move sensor {sensor!r}")
    gyr_movement = checked_rows("gyr_movement", gyr_movement)
    if len(gyr_movement) < MIN_REST_SAMPLES:
        raise ValueError(f"gyr_movement: only {len(gyr_movement)} samples")
    return mounting_from_axis(
        model, sensor, q_rest, acc_rest, joint, _principal_axis(gyr_movement), q_movement
    )


def _sphere(theta: float, phi: float) -> np.ndarray:
    return np.array([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)])


def _spherical(v: np.ndarray) -> list[float]:
    v = v / np.linalg.norm(v)
    return [float(np.arcsin(np.clip(v[2], -1.0, 1.0))), float(np.arctan2(v[1], v[0]))]


def _hinge_residual(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """|gyr_a x j_a| - |gyr_b x j_b| per sample, the axes as spherical coordinates ``p``."""
    ja, jb = _sphere(p[0], p[1]), _sphere(p[2], p[3])
    return np.linalg.norm(np.cross(a, ja), axis=1) - np.linalg.norm(np.cross(b, jb), axis=1)


def _hinge_jacobian(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The residual's derivatives in ``p`` (N x 4), by central differences."""
    jac = np.empty((len(a), 4))
    for i in range(4):
        step = np.zeros(4)
        step[i] = 1e-6
        jac[:, i] = (_hinge_residual(a, b, p + step) - _hinge_residual(a, b, p - step)) / 2e-6
    return jac


def hinge_information(gyr_a: np.ndarray, gyr_b: np.ndarray, ja: np.ndarray,
                      jb: np.ndarray) -> float:
    """How much the samples tell of the hinge's axes ``ja``, ``jb`` (those of
    :func:`hinge_axes`): the smallest eigenvalue of J^T J, J the constraint's derivatives in
    the axes' spherical coordinates there. Samples in which the two segments turn together,
    the joint still, fit many axes as well as the true one and tell little; those in which
    the joint moves while the segments turn about other axes tell the most."""
    p = np.array(_spherical(np.asarray(ja, dtype=np.float64))
                 + _spherical(np.asarray(jb, dtype=np.float64)))
    jac = _hinge_jacobian(checked_rows("gyr_a", gyr_a), checked_rows("gyr_b", gyr_b), p)
    return float(np.linalg.eigvalsh(jac.T @ jac)[0])


def hinge_axes(
    gyr_a: np.ndarray,
    gyr_b: np.ndarray,
    iterations: int = 50,
    start: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Axis of a hinge joint in the frames of sensor a and sensor b on either side of it.

    A hinge lets the two segments differ only by a rotation about its axis, so the angular
    rate perpendicular to the axis has the same size on both sides:
    ``|gyr_a x j_a| = |gyr_b x j_b|`` (Seel, Schauer, Raisch 2012); solved by Gauss-Newton over
    the axes' spherical coordinates. The signs are free (each axis and its opposite fit equally
    well): :func:`hinge_axes` returns them such that the rates about the two axes correlate
    positively, as they do when both point the same way.

    Needs movement about more than one axis of the proximal segment (a hinge moved alone fits
    any axis on one side). ``start``: axes to start from alone (e.g. a longer recording's), in
    place of a few spread starts.
    """
    a = checked_rows("gyr_a", gyr_a)
    b = checked_rows("gyr_b", gyr_b)
    if len(a) != len(b):
        raise ValueError(f"gyr_a has {len(a)} samples but gyr_b has {len(b)}")

    def residual(p: np.ndarray) -> np.ndarray:
        return _hinge_residual(a, b, p)

    best: tuple[float, np.ndarray] | None = None
    # A few starts: the cost has a basin per sign pattern and can have shallow local minima.
    starts = ([0.3, 0.4, 0.3, 0.4], [-0.5, 2.0, 0.5, -1.0], [1.0, -2.5, -1.0, 2.5])
    if start is not None:
        starts = (_spherical(np.asarray(start[0], dtype=np.float64))
                  + _spherical(np.asarray(start[1], dtype=np.float64)),)
    for first in starts:
        p = np.array(first, dtype=np.float64)
        for _ in range(iterations):
            r = residual(p)
            jac = _hinge_jacobian(a, b, p)
            delta, *_ = np.linalg.lstsq(jac, -r, rcond=None)
            p = p + delta
            if np.linalg.norm(delta) < 1e-10:
                break
        cost = float(np.sum(residual(p) ** 2))
        if best is None or cost < best[0]:
            best = (cost, p)
    assert best is not None
    ja, jb = _sphere(best[1][0], best[1][1]), _sphere(best[1][2], best[1][3])
    if np.dot(a @ ja - (a @ ja).mean(), b @ jb - (b @ jb).mean()) < 0:
        jb = -jb
    return ja, jb


def heading_offset(
    estimate: np.ndarray, reference: np.ndarray, valid: np.ndarray | None = None
) -> float:
    """The angle psi [rad] about the vertical (earth z) such that rotating the estimate's
    earth frame by psi best matches the reference: ``reference ~ Rz(psi) * estimate``.

    Both are ``earth_from_sensor`` quaternions (N, 4) whose earth frames share the vertical;
    ``valid`` selects the samples to use (default: every finite one). The result is the
    circular mean of the per-sample heading differences.
    """
    est = np.asarray(estimate, dtype=np.float64)
    ref = np.asarray(reference, dtype=np.float64)
    if est.shape != ref.shape or est.ndim != 2 or est.shape[1] != 4:
        raise ValueError(f"expected two (N, 4) quaternion arrays, got {est.shape} and {ref.shape}")
    use = np.isfinite(est).all(axis=1) & np.isfinite(ref).all(axis=1)
    if valid is not None:
        use &= np.asarray(valid, dtype=bool)
    if not use.any():
        raise ValueError("heading_offset: no sample with both orientations")
    error = quat_normalize(quat_mul(ref[use], quat_conj(est[use])))
    heading = 2.0 * np.arctan2(error[:, 3], error[:, 0])
    return float(np.arctan2(np.sin(heading).mean(), np.cos(heading).mean()))


def align_heading(estimate: np.ndarray, psi: float) -> np.ndarray:
    """The estimate with its earth frame turned by ``psi`` about the vertical."""
    return quat_mul(quat_about([0.0, 0.0, 1.0], psi), np.asarray(estimate, dtype=np.float64))
