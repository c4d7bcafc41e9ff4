"""Calibration of a real IMU's own readings before tracking.

- :func:`detect_rest` and :func:`gyro_bias`: the gyroscope's offset, from samples at rest;
- :func:`fit_ellipsoid`: magnetometer hard iron (offset) and soft iron (a symmetric matrix),
  from readings in many orientations;
- :func:`estimate_dip`: the local field's dip below the horizontal, from the angle between
  the accelerometer and magnetometer directions at rest; :func:`with_dip` writes it into a
  model;
- :func:`apply_calibration`: a recording with the biases and magnetometer corrections applied.

Vectors are per-sample rows (N, 3) in the sensor frame unless said otherwise.
"""


from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model
from limbtrack.body.spec import model_spec, with_field
from limbtrack.io.recording import Recording

__all__ = [
    "MagCalibration",
    "apply_calibration",
    "detect_rest",
    "estimate_dip",
    "fit_ellipsoid",
    "gyro_bias",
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


def checked_rows(name: str, values: np.ndarray | Sequence[Sequence[float]]) -> np.ndarray:
    """``values`` as float rows of three, or a ``ValueError`` naming ``name`` and the fault."""
    values = np.asarray(values, dtype=np.float64)
    if values.ndim != 2 or values.shape[1] != 3:
        raise ValueError(f"{name}: expected shape (N, 3), got {values.shape}")
    if not np.isfinite(values).all():
        row = int(np.argwhere(~np.isfinite(values))[0, 0])
        raise ValueError(f"{name}: row {row} is not finite")
    return values


def unit_rows(v: np.ndarray) -> np.ndarray:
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
    gyr = checked_rows("gyr", gyr)
    if len(t) != len(gyr):
        raise ValueError(f"t has {len(t)} samples but gyr has {len(gyr)}")
    if len(t) < 2:
        return np.zeros(len(t), dtype=bool)
    half = max(1, int(round(0.5 * window / float(np.median(np.diff(t))))))
    still = np.sqrt(_moving_mean(np.sum(gyr**2, axis=1), half)) < gyr_threshold
    if acc is not None:
        acc = checked_rows("acc", acc)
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
    gyr = checked_rows("gyr", gyr)
    if acc is not None:
        acc = checked_rows("acc", acc)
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
        mag = checked_rows("mag", mag)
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
    mag = checked_rows("mag", mag)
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
    directions = unit_rows(corrected)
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
    acc = checked_rows("acc", acc)
    mag = checked_rows("mag", mag)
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
    sine = -np.sum(unit_rows(acc) * unit_rows(mag), axis=1)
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
                z[:, i : i + 3] = unit_rows(z[:, i : i + 3])
    return Recording(recording.t, z, recording.columns, recording.source)
