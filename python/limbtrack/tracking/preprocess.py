"""Conditioning of accelerometer and magnetometer readings before tracking.

The tracker treats every reading as the gravity or field direction plus white noise. Real
readings break that in two ways this module addresses:

- the linear acceleration of a free-moving segment, which the single-segment models do not
  predict, adds to the accelerometer for seconds at a time (not white);
- magnetic disturbances bend the field for seconds at a time.

:func:`stabilized_lowpass` low-pass filters a reading in a frame that the gyroscope keeps
fixed with the earth (as VQF does with the accelerometer), so that linear accelerations,
which average out over a few seconds, fade while the gravity direction is kept; it can also
hold the last trusted reading, turned by the gyroscope, through samples that are not trusted.
:func:`field_trust` says which magnetometer samples look undisturbed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from limbtrack.body.orientation import quat_about, quat_to_matrix

__all__ = ["field_trust", "gyro_frames", "stabilized_lowpass"]


def gyro_frames(t: np.ndarray, gyr: np.ndarray) -> np.ndarray:
    """Orientation of the sensor (N, 3, 3) in a frame the gyroscope alone keeps fixed: the
    integral of ``gyr`` (rad/s, bias removed) from the identity at the first sample. It drifts
    slowly with the gyroscope's errors, which cancel over the few seconds it is used for here.
    """
    t = np.asarray(t, dtype=np.float64)
    gyr = np.asarray(gyr, dtype=np.float64)
    if gyr.shape != (len(t), 3):
        raise ValueError(f"gyro_frames: expected t (N,) and gyr (N, 3), got {t.shape}, {gyr.shape}")
    dt = np.diff(t, prepend=t[:1] if len(t) else t)
    steps = quat_to_matrix(
        quat_about(np.where(gyr == 0, 1e-300, gyr), np.linalg.norm(gyr, axis=1) * dt)
    )
    frames = np.empty_like(steps)
    current = np.eye(3)
    for k in range(len(t)):
        current = current @ steps[k]
        frames[k] = current
    return frames


def stabilized_lowpass(
    t: np.ndarray,
    gyr: np.ndarray,
    values: np.ndarray,
    tau: float,
    trust: np.ndarray | None = None,
    lookback: float = 0.0,
) -> np.ndarray:
    """First-order low-pass with time constant ``tau`` [s] of an earth-fixed vector seen by a
    rotating sensor (``values``, (N, 3), sensor frame), computed in the frame of
    :func:`gyro_frames` so that the sensor's own rotation is not smoothed.

    With ``trust`` (N,) the samples marked False do not enter the filter: through a run of
    them the output holds the earth-fixed filter state from ``lookback`` seconds before the run
    began, turned into the sensor frame by the gyroscope, so that a disturbance that crept in
    before it was detected is not what is held. ``tau = 0`` passes trusted samples through.
    Causal: each output depends on the samples up to it only.
    """
    t = np.asarray(t, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if values.shape != (len(t), 3):
        raise ValueError(f"stabilized_lowpass: expected values (N, 3), got {values.shape}")
    if not (math.isfinite(tau) and tau >= 0):
        raise ValueError(f"tau must be >= 0 s, not {tau!r}")
    if trust is None:
        trust = np.ones(len(t), dtype=bool)
    trust = np.asarray(trust, dtype=bool)
    if trust.shape != t.shape:
        raise ValueError(f"trust: expected shape {t.shape}, got {trust.shape}")
    frames = gyro_frames(t, gyr)
    fixed = np.einsum("nij,nj->ni", frames, values)
    gains = np.ones(len(t)) if tau == 0 else -np.expm1(-np.diff(t, prepend=t[:1]) / tau)
    # The filter runs sample by sample over plain floats: it is a recursion, and per-sample
    # numpy calls would cost more than its arithmetic.
    rows = fixed.tolist()
    gain = gains.tolist()
    trusted = trust.tolist()
    times = t.tolist()
    # Rows from tolist() are lists and filtered states tuples; both are (x, y, z) triples.
    out: list[Sequence[float]] = [(0.0, 0.0, 0.0)] * len(rows)
    state: Sequence[float] = rows[0] if rows else [0.0, 0.0, 0.0]
    first_seen = False
    back = 0
    for k, (x, y, z) in enumerate(rows):
        if trusted[k]:
            g = gain[k] if first_seen else 1.0
            first_seen = True
            state = (
                state[0] + g * (x - state[0]),
                state[1] + g * (y - state[1]),
                state[2] + g * (z - state[2]),
            )
        elif k and trusted[k - 1]:
            while back < k and times[back + 1] <= times[k] - lookback:
                back += 1
            state = out[min(back, k - 1)]
        out[k] = state
    return np.einsum("nji,nj->ni", frames, np.array(out))


def field_trust(
    t: np.ndarray,
    acc: np.ndarray,
    mag: np.ndarray,
    norm: float,
    dip: float,
    norm_tolerance: float = 0.05,
    dip_tolerance: float = math.radians(4.0),
    min_duration: float = 0.5,
) -> np.ndarray:
    """Magnetometer samples that look like the undisturbed field: for the last
    ``min_duration`` seconds up to them, the norm has stayed within ``norm_tolerance`` (a
    fraction) of ``norm`` and the dip (from ``acc`` taken as up) within ``dip_tolerance`` [rad]
    of ``dip``.

    The duration matters: a field bent by a magnet that moves with the sensor sweeps through
    readings of the right norm and dip now and then as the sensor turns, but does not stay
    there. ``acc`` should be low-passed (see :func:`stabilized_lowpass`) so that linear
    acceleration does not fake a dip change. Causal, like the tracker.
    """
    t = np.asarray(t, dtype=np.float64)
    acc = np.asarray(acc, dtype=np.float64)
    mag = np.asarray(mag, dtype=np.float64)
    if acc.shape != mag.shape or acc.shape != (len(t), 3):
        raise ValueError(
            f"field_trust: expected t (N,), acc and mag (N, 3); got {t.shape}, {acc.shape}, "
            f"{mag.shape}"
        )
    if not norm > 0:
        raise ValueError(f"field_trust: the field norm must be positive, not {norm!r}")
    m = np.linalg.norm(mag, axis=1)
    a = np.linalg.norm(acc, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        sine = -np.sum(acc * mag, axis=1) / (a * m)
    dips = np.arcsin(np.clip(sine, -1.0, 1.0))
    plausible = (np.abs(m / norm - 1.0) <= norm_tolerance) & (np.abs(dips - dip) <= dip_tolerance)
    # Index of the first sample of the trailing window of each sample.
    start = np.searchsorted(t, t - min_duration, side="left")
    implausible = np.concatenate([[0], np.cumsum(~plausible)])
    return (implausible[np.arange(len(t)) + 1] - implausible[start]) == 0
