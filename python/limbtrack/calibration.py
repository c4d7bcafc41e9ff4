"""Calibration of real IMUs before tracking.

Each routine estimates one thing that differs between a real recording and the model:

- :func:`detect_rest` and :func:`gyro_bias`: the gyroscope's offset, from samples at rest;
- :func:`fit_ellipsoid`: magnetometer hard iron (offset) and soft iron (a symmetric matrix),
  from readings in many orientations;
- :func:`estimate_dip`: the local field's dip below the horizontal, from the angle between
  the accelerometer and magnetometer directions at rest; :func:`with_dip` writes it into a
  model;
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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model
from limbtrack.io import Recording
from limbtrack.orientation import (
    frame_rotations,
    joint_axis,
    quat_about,
    quat_conj,
    quat_from_matrix,
    quat_mul,
    quat_normalize,
)
from limbtrack.spec import model_spec, with_field

__all__ = [
    "MagCalibration",
    "apply_calibration",
    "detect_rest",
    "estimate_dip",
    "fit_ellipsoid",
    "gyro_bias",
    "heading_offset",
    "align_heading",
    "hinge_axes",
    "mounting_from_axis",
    "mounting_from_functional",
    "mounting_from_poses",
    "wahba",
    "with_dip",
]

#: Fewest samples a mean over rest is taken from: below this, noise dominates the estimate.
MIN_REST_SAMPLES = 20
#: Smallest eigenvalue of the scatter matrix of the corrected field directions that
#: :func:`fit_ellipsoid` accepts: 1/3 when they cover the sphere evenly, near 0 for a cluster
#: or a single circle.
MIN_DIRECTION_SPREAD = 0.05
#: Largest relative spread of the corrected field strength that :func:`fit_ellipsoid` accepts.
MAX_NORM_MISFIT = 0.1
#: Spread of the angular rate at rest, as a multiple of the gyroscope's noise std, above which
#: :func:`gyro_bias` takes its samples to be moving. At rest, the BROAD and qmt recordings
#: (in the qmt, a subject standing still) spread by up to 2.5 times their model's noise; the
#: paper scenario's motion spreads by 30 times arm5's over its first 2 s.
REST_NOISE_FACTOR = 5.0
#: How far from gravity an accelerometer at rest reads, beyond its noise, as a share of
#: gravity: the scale error of an uncalibrated MEMS accelerometer.
ACC_SCALE_TOLERANCE = 0.03


def _rows(name: str, values: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (N, 3), got {values.shape}")
    if not np.isfinite(values).all():
        row = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise ValueError(f"{name}: row {row} is not finite")
    return values


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _moving_mean(x: np.ndarray, half: int) -> np.ndarray:
    kernel = np.ones(2 * half + 1) / (2 * half + 1)
    return np.convolve(np.pad(x, half, mode="edge"), kernel, "valid")


def detect_rest(
    t: np.ndarray,
    gyr: np.ndarray,
    acc: np.ndarray | None = None,
    window: float = 0.5,
    gyr_threshold: float = 0.1,
    acc_threshold: float = 0.2,
) -> np.ndarray:
    """Samples at rest: over ``window`` seconds around them the RMS angular rate stays below
    ``gyr_threshold`` [rad/s] and, with ``acc``, the specific force's RMS deviation from its
    window mean stays below ``acc_threshold`` [m/s^2].

    The default thresholds sit above a MEMS gyroscope's typical bias (about 0.02 rad/s), an
    accelerometer's noise and the sway of a person standing still, and below deliberate
    movement.
    """
    t = np.asarray(t, dtype=np.float64)
    gyr = _rows("gyr", gyr)
    if len(t) != len(gyr):
        raise ValueError(f"t has {len(t)} samples but gyr has {len(gyr)}")
    if len(t) < 2:
        return np.zeros(len(t), dtype=bool)
    half = max(1, int(round(0.5 * window / float(np.median(np.diff(t))))))
    still = np.sqrt(_moving_mean(np.sum(gyr**2, axis=1), half)) < gyr_threshold
    if acc is not None:
        acc = _rows("acc", acc)
        if len(acc) != len(t):
            raise ValueError(f"t has {len(t)} samples but acc has {len(acc)}")
        mean = np.stack([_moving_mean(acc[:, i], half) for i in range(3)], axis=1)
        deviation = np.sum((acc - mean) ** 2, axis=1)
        still &= np.sqrt(_moving_mean(deviation, half)) < acc_threshold
    return still


def gyro_bias(
    gyr: np.ndarray,
    rest: np.ndarray | None = None,
    acc: np.ndarray | None = None,
    gyr_noise: float = 0.01,
    acc_noise: float = 0.05,
    gravity: float = 9.81,
) -> np.ndarray:
    """Gyroscope bias [rad/s]: the mean angular rate over the samples at rest (all samples
    when ``rest`` is None; see :func:`detect_rest`).

    A mean over moving samples is the movement's, not the bias: samples whose angular rate
    spreads (RMS deviation from its mean, per axis) more than :data:`REST_NOISE_FACTOR` times
    ``gyr_noise`` [rad/s], or, with ``acc`` (the same samples' accelerometer readings), whose
    specific force's norm is farther from ``gravity`` [m/s^2] (RMS) than that many times
    ``acc_noise`` plus :data:`ACC_SCALE_TOLERANCE` of gravity, are a ``ValueError`` giving
    those numbers. The defaults are the arm5 model's noise.
    """
    gyr = _rows("gyr", gyr)
    if acc is not None:
        acc = _rows("acc", acc)
        if len(acc) != len(gyr):
            raise ValueError(f"gyr has {len(gyr)} samples but acc has {len(acc)}")
    if rest is not None:
        rest = np.asarray(rest, dtype=bool)
        if rest.shape != (len(gyr),):
            raise ValueError(f"rest: expected shape ({len(gyr)},), got {rest.shape}")
        gyr = gyr[rest]
        acc = None if acc is None else acc[rest]
    if len(gyr) < MIN_REST_SAMPLES:
        raise ValueError(
            f"only {len(gyr)} samples at rest; the gyroscope bias needs at least "
            f"{MIN_REST_SAMPLES} (record the sensor lying still for a second or two)"
        )
    bias = gyr.mean(axis=0)
    moving = []
    spread = float(np.sqrt(np.mean((gyr - bias) ** 2)))
    limit = REST_NOISE_FACTOR * gyr_noise
    if spread > limit:
        moving.append(
            f"the angular rate spreads by {spread:.3g} rad/s (RMS about its mean), more than "
            f"{limit:.3g} ({REST_NOISE_FACTOR:g} times the gyroscope noise, {gyr_noise:g})"
        )
    if acc is not None:
        off = float(np.sqrt(np.mean((np.linalg.norm(acc, axis=1) - gravity) ** 2)))
        limit = REST_NOISE_FACTOR * acc_noise + ACC_SCALE_TOLERANCE * gravity
        if off > limit:
            moving.append(
                f"the accelerometer's norm is {off:.3g} m/s^2 from gravity ({gravity:g}; "
                f"RMS), more than {limit:.3g} ({REST_NOISE_FACTOR:g} times its noise, "
                f"{acc_noise:g}, plus {100 * ACC_SCALE_TOLERANCE:g} % of gravity)"
            )
    if moving:
        raise ValueError(
            f"the {len(gyr)} samples are not at rest: {'; '.join(moving)}; the bias needs "
            "samples where the sensor lies still"
        )
    return bias


@dataclass(frozen=True)
class MagCalibration:
    """Magnetometer distortion: ``reading = hard_iron + soft_iron @ field``.

    ``soft_iron`` is symmetric with determinant 1 (a rotation of it cannot be told from a
    rotation of the sensor, and its overall scale not from the field's strength);
    ``field_norm`` is the strength of the undistorted field, in the readings' unit.
    """

    hard_iron: np.ndarray
    soft_iron: np.ndarray
    field_norm: float

    def correct(self, mag: np.ndarray) -> np.ndarray:
        """Undistorted field readings, same unit (norm ``field_norm``)."""
        mag = _rows("mag", mag)
        return np.linalg.solve(self.soft_iron, (mag - self.hard_iron).T).T

    @property
    def ellipsoid(self) -> np.ndarray:
        """The matrix that maps unit field directions onto the readings' ellipsoid (less the
        hard iron): ``soft_iron * field_norm``."""
        return self.soft_iron * self.field_norm


def fit_ellipsoid(mag: np.ndarray) -> MagCalibration:
    """Hard and soft iron from magnetometer readings taken in many orientations.

    Least-squares fit of the quadric ``m^T A m + b^T m = 1`` (9 unknowns) to the readings,
    whose centre is the hard iron and whose shape gives the soft iron. The readings must cover
    directions all around the sphere; a fit that is not an ellipsoid is a ``ValueError``.
    """
    mag = _rows("mag", mag)
    if len(mag) < 9:
        raise ValueError(f"fit_ellipsoid: need at least 9 readings, got {len(mag)}")
    # Centre and scale first so that the least-squares problem is well conditioned in any unit.
    centre0 = mag.mean(axis=0)
    scale = float(np.sqrt(np.mean(np.sum((mag - centre0) ** 2, axis=1))))
    if scale == 0:
        raise ValueError("fit_ellipsoid: all readings are equal")
    x, y, z = ((mag - centre0) / scale).T
    design = np.column_stack(
        [x * x, y * y, z * z, 2 * y * z, 2 * x * z, 2 * x * y, 2 * x, 2 * y, 2 * z]
    )
    coef, *_ = np.linalg.lstsq(design, np.ones(len(mag)), rcond=None)
    a = np.array(
        [[coef[0], coef[5], coef[4]], [coef[5], coef[1], coef[3]], [coef[4], coef[3], coef[2]]]
    )
    b = coef[6:]
    try:
        centre = -np.linalg.solve(a, b)
    except np.linalg.LinAlgError:
        centre = None
    if centre is not None:
        k = 1.0 + centre @ a @ centre
        shape = a / k
        eigenvalues, eigenvectors = np.linalg.eigh(shape)
    if centre is None or k <= 0 or eigenvalues.min() <= 0:
        raise ValueError(
            "fit_ellipsoid: the readings do not lie on an ellipsoid; rotate the sensor through "
            "all directions (away from magnetic disturbances) while recording"
        )
    if eigenvalues.max() / eigenvalues.min() > 1e4:
        raise ValueError(
            "fit_ellipsoid: the readings cover too few directions to fix every axis of the "
            "ellipsoid; rotate the sensor through all directions while recording"
        )
    # (m - c)^T shape (m - c) = 1, so m - c = shape^(-1/2) u with |u| = 1.
    ellipsoid = scale * (eigenvectors / np.sqrt(eigenvalues)) @ eigenvectors.T
    field_norm = float(np.cbrt(np.linalg.det(ellipsoid)))
    calibration = MagCalibration(
        hard_iron=centre0 + scale * centre,
        soft_iron=ellipsoid / field_norm,
        field_norm=field_norm,
    )
    corrected = calibration.correct(mag)
    misfit = float(np.std(np.linalg.norm(corrected, axis=1)) / field_norm)
    if misfit > MAX_NORM_MISFIT:
        raise ValueError(
            f"fit_ellipsoid: the corrected field strength still varies by {100 * misfit:.0f} %, "
            "so the readings do not lie on an ellipsoid; rotate the sensor through all "
            "directions, away from magnetic disturbances, while recording"
        )
    # A few directions fit many ellipsoids: demand that the corrected field points all around.
    directions = _unit(corrected)
    spread = np.linalg.eigvalsh(directions.T @ directions / len(directions))
    if spread[0] < MIN_DIRECTION_SPREAD:
        raise ValueError(
            "fit_ellipsoid: the readings cover too few directions to fix the ellipsoid (their "
            f"narrowest spread is {100 * spread[0] / (1 / 3):.0f} % of a full sphere's); rotate "
            "the sensor through all directions while recording"
        )
    return calibration


def estimate_dip(acc: np.ndarray, mag: np.ndarray, rest: np.ndarray | None = None) -> float:
    """Dip of the field below the horizontal [rad], from the angle between the accelerometer
    (up, at rest) and the magnetometer directions; over the samples at rest when ``rest`` is
    given, else over all (then linear acceleration biases it a little).

    The angle between up and the field does not depend on the sensor's orientation, so any
    still posture serves; ``mag`` should be corrected for hard and soft iron first.
    """
    acc = _rows("acc", acc)
    mag = _rows("mag", mag)
    if len(acc) != len(mag):
        raise ValueError(f"acc has {len(acc)} samples but mag has {len(mag)}")
    if rest is not None:
        rest = np.asarray(rest, dtype=bool)
        acc, mag = acc[rest], mag[rest]
    if len(acc) < MIN_REST_SAMPLES:
        raise ValueError(
            f"only {len(acc)} samples to estimate the dip from; need at least "
            f"{MIN_REST_SAMPLES} at rest"
        )
    sine = -np.sum(_unit(acc) * _unit(mag), axis=1)
    return float(np.arcsin(np.clip(np.mean(sine), -1.0, 1.0)))


def with_dip(model: Model, dip: float, norm: float | None = None) -> Model:
    """The model with its field turned to ``dip`` [rad] below the horizontal, keeping its
    magnetic north (the horizontal part of its field) and, unless ``norm`` is given, its
    strength."""
    spec = model_spec(model)
    up = -np.asarray(spec["gravity"], dtype=np.float64)
    field = np.asarray(spec["field"], dtype=np.float64)
    up = up / np.linalg.norm(up)
    north = field - (field @ up) * up
    if np.linalg.norm(north) < 1e-9 * np.linalg.norm(field):
        raise ValueError(
            f"model {model.name!r}: its field is vertical, so it names no magnetic north to keep"
        )
    north = north / np.linalg.norm(north)
    strength = float(np.linalg.norm(field)) if norm is None else float(norm)
    return with_field(model, strength * (np.cos(dip) * north - np.sin(dip) * up))


def wahba(
    sensor_vectors: np.ndarray, frame_vectors: np.ndarray, weights: Sequence[float] | None = None
) -> np.ndarray:
    """The rotation ``frame_from_sensor`` (quaternion) that best maps each vector seen in the
    sensor frame onto the same vector known in the segment frame (Wahba's problem, by SVD).

    Needs at least two vectors that are not parallel.
    """
    s = _unit(_rows("sensor_vectors", sensor_vectors))
    f = _unit(_rows("frame_vectors", frame_vectors))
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
    return _unit(base_from_frame.T @ -np.asarray(spec["gravity"], dtype=np.float64))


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
        seen.append(_unit(_rows(f"pose {k + 1} acc", acc).mean(axis=0)))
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
    up_seen = _unit(_rows("acc_rest", np.atleast_2d(acc_rest)).mean(axis=0))
    axis_seen = _unit(np.asarray(axis_sensor, dtype=np.float64))
    known = np.array(
        [_frame_up(model, sensor, q_rest), _unit(joint_axis(model, joint, sensor, q_axis))]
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
    gyr_movement = _rows("gyr_movement", gyr_movement)
    if len(gyr_movement) < MIN_REST_SAMPLES:
        raise ValueError(f"gyr_movement: only {len(gyr_movement)} samples")
    return mounting_from_axis(
        model, sensor, q_rest, acc_rest, joint, _principal_axis(gyr_movement), q_movement
    )


def _sphere(theta: float, phi: float) -> np.ndarray:
    return np.array([np.cos(theta) * np.cos(phi), np.cos(theta) * np.sin(phi), np.sin(theta)])


def hinge_axes(
    gyr_a: np.ndarray, gyr_b: np.ndarray, iterations: int = 50
) -> tuple[np.ndarray, np.ndarray]:
    """Axis of a hinge joint in the frames of sensor a and sensor b on either side of it.

    A hinge lets the two segments differ only by a rotation about its axis, so the angular
    rate perpendicular to the axis has the same size on both sides:
    ``|gyr_a x j_a| = |gyr_b x j_b|`` (Seel, Schauer, Raisch 2012); solved by Gauss-Newton over
    the axes' spherical coordinates. The signs are free (each axis and its opposite fit equally
    well): :func:`hinge_axes` returns them such that the rates about the two axes correlate
    positively, as they do when both point the same way.

    Needs movement about more than one axis of the proximal segment (a hinge moved alone fits
    any axis on one side).
    """
    a = _rows("gyr_a", gyr_a)
    b = _rows("gyr_b", gyr_b)
    if len(a) != len(b):
        raise ValueError(f"gyr_a has {len(a)} samples but gyr_b has {len(b)}")

    def residual(p: np.ndarray) -> np.ndarray:
        ja, jb = _sphere(p[0], p[1]), _sphere(p[2], p[3])
        return np.linalg.norm(np.cross(a, ja), axis=1) - np.linalg.norm(np.cross(b, jb), axis=1)

    best: tuple[float, np.ndarray] | None = None
    # A few starts: the cost has a basin per sign pattern and can have shallow local minima.
    for start in ([0.3, 0.4, 0.3, 0.4], [-0.5, 2.0, 0.5, -1.0], [1.0, -2.5, -1.0, 2.5]):
        p = np.array(start, dtype=np.float64)
        for _ in range(iterations):
            r = residual(p)
            jac = np.empty((len(r), 4))
            for i in range(4):
                step = np.zeros(4)
                step[i] = 1e-6
                jac[:, i] = (residual(p + step) - residual(p - step)) / 2e-6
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


def apply_calibration(
    recording: Recording,
    gyr_bias: Mapping[str, np.ndarray] | None = None,
    mag: Mapping[str, MagCalibration] | None = None,
    normalize_mag: bool = False,
) -> Recording:
    """A copy of the recording with gyroscope biases subtracted and magnetometers corrected
    (per sensor name); with ``normalize_mag`` the corrected field becomes a unit direction, as
    a model with a unit-free field expects."""
    z = recording.z.copy()

    def block(sensor: str, channel: str) -> slice:
        name = f"{sensor}_{channel}_x"
        if name not in recording.columns:
            raise ValueError(f"the recording has no {channel!r} readings of sensor {sensor!r}")
        i = recording.columns.index(name)
        return slice(i, i + 3)

    for sensor, bias in (gyr_bias or {}).items():
        z[:, block(sensor, "gyr")] -= np.asarray(bias, dtype=np.float64)
    for sensor, calibration in (mag or {}).items():
        z[:, block(sensor, "mag")] = calibration.correct(z[:, block(sensor, "mag")])
    if normalize_mag:
        for i, column in enumerate(recording.columns):
            if column.endswith("_mag_x"):
                z[:, i : i + 3] = _unit(z[:, i : i + 3])
    return Recording(recording.t, z, recording.columns, recording.source)
