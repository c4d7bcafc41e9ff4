"""Typed tracker settings, converted to the keyword dictionary that :class:`Tracker` takes."""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from limbtrack.io.recording import CHANNELS

if TYPE_CHECKING:
    from limbtrack._core import Model

__all__ = ["TrackerParams", "ALGORITHMS"]

#: Tracker algorithms: an unscented Kalman filter on the whole chain (``"ukf"``), and
#: Gaussian message passing that updates the chain with one sensor at a time: the forearm
#: then the upper arm (``"s2s1"``), the same followed by the forearm again, adding its
#: information once more (``"s2s1s2"``) or replacing its first update
#: (``"s2s1s2-replace"``), or any order of sensors given as ``schedule`` (``"schedule"``).
ALGORITHMS = ("ukf", "s2s1", "s2s1s2", "s2s1s2-replace", "schedule")

_REAPPLY = ("add", "replace")
_INIT = ("samples", "zero", "state")


@dataclass
class TrackerParams:
    """Settings of a :class:`Tracker`; every field left at None takes the core's default.

    Angles are in rad, time in s. Noise levels are standard deviations, not variances.
    """

    #: Process noise: spectral density of the white jerk (third derivative of the joint
    #: angle) driving each joint, rad^2/s^5; one number for all joints or one per joint in
    #: model order. Larger values let the estimate follow faster motion, and noisier readings.
    process_noise: float | Sequence[float] | None = None
    #: Gyroscope noise, rad/s (std), for every sensor unless ``sensor_noise`` says otherwise.
    gyr_noise: float | None = None
    #: Accelerometer noise, m/s^2 (std).
    acc_noise: float | None = None
    #: Magnetometer noise, unit-free (std of each component of the unit field direction).
    mag_noise: float | None = None
    #: Per-sensor, per-channel noise overriding the three above, e.g.
    #: ``{"forearm": {"acc": 0.5}}``; same units. :func:`track` refuses a sensor or channel
    #: the model lacks.
    sensor_noise: Mapping[str, Mapping[str, float]] | None = None
    #: Unscented transform spread of the sigma points (dimensionless, 0 < alpha <= 1;
    #: default 1).
    alpha: float | None = None
    #: Unscented transform prior-distribution parameter (default 2, optimal for Gaussians).
    beta: float | None = None
    #: Unscented transform secondary scaling parameter (default 0).
    kappa: float | None = None
    #: Add each unscented update's linearization error to the measurement noise, which makes
    #: one message-passing update equal to the UKF update for that sensor.
    linearization_error: bool | None = None
    #: Sensor names updated in turn at each sample (with algorithm ``"schedule"``), e.g.
    #: ``["forearm", "upperarm", "forearm"]``.
    schedule: Sequence[str] | None = None
    #: How a sensor that appears again in the schedule is used: ``"add"`` its information
    #: once more, or ``"replace"`` its earlier update.
    reapply: Literal["add", "replace"] | None = None
    #: Initial state: joint angles fitted to the gravity and field directions over the first
    #: ``init_window`` seconds with zero velocity and acceleration (``"samples"``, the
    #: default), all zero (``"zero"``), or ``x0`` (``"state"``).
    init: Literal["samples", "zero", "state"] | None = None
    #: Length of the start of the recording used by ``init="samples"``, s (default 0.1).
    init_window: float | None = None
    #: Initial state in ``model.state_columns()`` order (rad, rad/s, rad/s^2); given without
    #: ``init``, it implies ``init="state"``.
    x0: Sequence[float] | np.ndarray | None = None
    #: Initial standard deviations of joint angle, velocity and acceleration
    #: (rad, rad/s, rad/s^2), all three together; the bias's is ``gyr_bias_std``.
    init_std: Sequence[float] | None = None
    #: Innovation gate: a channel (3 axes of one modality of one sensor) whose innovation
    #: fails a chi-square test passed by a consistent reading with this probability (e.g.
    #: 0.9999) is left out of that sample's update; the gate then tests the accelerometers
    #: and the magnetometers. None (default): the core's gate of a model with magnetometers,
    #: which tests them alone, at 0.999 (docs/estimators.md, "The gate").
    gate: float | None = None
    #: Time from the first sample before the gate closes, s (default 1).
    gate_warmup: float | None = None
    #: Modalities the gate tests (default ``["acc", "mag"]`` with ``gate``, ``["mag"]``
    #: without: the gyroscope carries the motion itself and is never gated unless listed);
    #: ``[]`` lets every reading in.
    gate_modalities: Sequence[str] | None = None
    #: ``"error"`` (default): a NaN or infinite reading stops tracking with an error naming
    #: it; ``"skip"``: its channel is left out of that sample's update and reported.
    missing: Literal["error", "skip"] | None = None
    #: Random walk of the gyroscope bias, rad/s/sqrt(s). Each sensor with a gyroscope has a
    #: bias state (3 axes) estimated online alongside the joints, with this walk (None: the
    #: default, 1e-4); 0 leaves the bias out of the model, as the seed paper does.
    gyr_bias_walk: float | None = None
    #: Initial standard deviation of each bias state, rad/s (default 0.05, above a MEMS
    #: gyroscope's typical offset of about 0.02 rad/s).
    gyr_bias_std: float | None = None
    #: How long the readings lag the motion, s (an IMU's internal filtering, a clock offset):
    #: each estimate is the filtered state predicted this far ahead by the process model, so
    #: that it refers to its sample's time. None or 0 (default): no compensation.
    latency: float | None = None
    #: How magnetometer readings enter the update: ``"vector"``, the field vector of the
    #: model (the seed's measurement), or ``"heading"``, a heading only, in each sensor's
    #: own field measured at the start, with readings of implausible strength or dip left
    #: out as disturbances: a disturbed or inhomogeneous field can then turn the chain but
    #: not tilt it.
    magnetometer: Literal["vector", "heading"] | None = None
    #: With ``magnetometer="heading"``: the time constant, s, with which each sensor's
    #: reference field follows the heading its magnetometer reads at the tracked posture
    #: (default 10; ``math.inf`` keeps the start's), so that a reference taken at a start
    #: whose heading split between segments was wrong comes right as the motion shows it.
    field_time_constant: float | None = None
    #: Whether the chain's base translates (a hand-held or carried root): its translation is
    #: then estimated with the joints, and the acceleration every accelerometer shares is
    #: not read as a tilt. None (default): as the model file's ``[base] free`` says.
    free_base: bool | None = None
    #: With a free base: the standard deviation of its position about its mean, m, per
    #: axis (default: the model file's, else 0.3).
    base_excursion: float | None = None
    #: With a free base: the standard deviation of its acceleration, m/s^2, per axis
    #: (default: the model file's, else 3).
    base_acceleration: float | None = None
    #: Offline smoothing: every estimate uses the whole recording, the readings after its
    #: sample as well as before (a Rauch-Tung-Striebel backward pass over the filter's
    #: moments, the gyroscope biases and the base smoothed too). Same columns, smoothed means
    #: and standard deviations. None or False (default): the causal filter.
    smooth: bool | None = None
    #: Fixed-lag smoothing for live use, s: each estimate uses the readings up to this long
    #: after its sample and is reported then. None or 0 (default): no lag.
    lag: float | None = None
    #: With ``smooth``: memory for the filter's moments, MB (default 100). A recording whose
    #: moments need more is smoothed in segments, each recomputed from a checkpoint in the
    #: backward pass: the same estimates, at the cost of a second forward pass. With ``lag``:
    #: the most the lag's window may take; a longer lag at the recording's rate is an error.
    smooth_memory: float | None = None
    #: With ``smooth``: rounds of expectation maximization of each joint's white-jerk density
    #: before the smoothing that is reported. Each round tracks and smooths the recording
    #: with the current densities (``process_noise`` at first) and takes those its smoothed
    #: trajectory makes most likely, by a secant step in log density
    #: (:func:`limbtrack.tracking.pipeline.estimate_process_noise`); each costs one more smoothing.
    #: None or 0 (default): the densities as given.
    em_iterations: int | None = None

    def __post_init__(self) -> None:
        for name in ("gyr_noise", "acc_noise", "mag_noise", "gyr_bias_std", "base_excursion",
                     "base_acceleration"):
            _check_positive(name, getattr(self, name))
        if self.latency is not None and not (math.isfinite(self.latency) and self.latency >= 0):
            raise ValueError(f"latency must be >= 0 s, not {self.latency!r}")
        self._check_smoothing()
        walk = self.gyr_bias_walk
        if walk is not None and not (math.isfinite(walk) and walk >= 0):
            raise ValueError(
                f"gyr_bias_walk must be >= 0 rad/s/sqrt(s) (0: no bias states), not {walk!r}"
            )
        if self.init_window is not None and not (
            math.isfinite(self.init_window) and self.init_window >= 0
        ):
            raise ValueError(f"init_window must be >= 0 s, not {self.init_window!r}")
        if self.process_noise is not None:
            values = (
                [self.process_noise]
                if isinstance(self.process_noise, (int, float))
                else list(self.process_noise)
            )
            for v in values:
                _check_positive("process_noise", v)
        if self.sensor_noise is not None:
            for sensor, channels in self.sensor_noise.items():
                for channel, std in channels.items():
                    if channel not in CHANNELS:
                        raise ValueError(
                            f"sensor_noise[{sensor!r}]: unknown channel {channel!r}; channels "
                            f"are {', '.join(CHANNELS)}"
                        )
                    _check_positive(f"sensor_noise[{sensor!r}][{channel!r}]", std)
        if self.reapply is not None and self.reapply not in _REAPPLY:
            raise ValueError(f"reapply must be one of {', '.join(_REAPPLY)}, not {self.reapply!r}")
        if self.init is not None and self.init not in _INIT:
            raise ValueError(f"init must be one of {', '.join(_INIT)}, not {self.init!r}")
        if self.init == "state" and self.x0 is None:
            raise ValueError("init='state' needs x0, the initial state")
        if self.x0 is not None and self.init not in (None, "state"):
            raise ValueError(f"x0 is the initial state of init='state', not of init={self.init!r}")
        if self.init_std is not None:
            if len(self.init_std) != 3:
                raise ValueError(
                    "init_std holds three standard deviations: joint angle, velocity, "
                    "acceleration"
                )
            for what, std in zip(("q", "dq", "ddq"), self.init_std, strict=True):
                _check_positive(f"init_std ({what})", std)
        if isinstance(self.schedule, str):
            raise ValueError("schedule is a list of sensor names, e.g. ['forearm', 'upperarm']")

    def _check_smoothing(self) -> None:
        if self.smooth is not None and not isinstance(self.smooth, bool):
            raise TypeError(f"parameter 'smooth' must be True or False, not {self.smooth!r}")
        if self.lag is not None:
            if isinstance(self.lag, bool) or not isinstance(self.lag, numbers.Real):
                raise TypeError(f"parameter 'lag' must be a number of seconds, not {self.lag!r}")
            if not (math.isfinite(self.lag) and self.lag >= 0):
                raise ValueError(f"lag must be >= 0 s (0: no smoothing), not {self.lag!r}")
        if self.smooth and self.lag:
            raise ValueError(
                "smooth and lag: smooth=True uses the whole recording for every estimate, lag "
                "the readings up to that long after it; give one of them"
            )
        _check_positive("smooth_memory", self.smooth_memory, "size in MB")
        if self.smooth_memory is not None and not (self.smooth or self.lag):
            raise ValueError(
                "smooth_memory sizes what smooth=True or a lag keeps; set smooth=True or lag with it"
            )
        if self.em_iterations is not None:
            if isinstance(self.em_iterations, bool) or not isinstance(self.em_iterations, int):
                raise TypeError(
                    f"parameter 'em_iterations' must be a whole number, not {self.em_iterations!r}"
                )
            if self.em_iterations < 0:
                raise ValueError(f"em_iterations must be >= 0, not {self.em_iterations}")
            if self.em_iterations and not self.smooth:
                raise ValueError(
                    "em_iterations estimates the jerk densities from the smoothed trajectory; "
                    "set smooth=True with it"
                )

    @property
    def smoothing(self) -> bool:
        """Whether estimates use readings after their sample (``smooth`` or ``lag``)."""
        return bool(self.smooth or self.lag)

    @classmethod
    def from_dict(cls, params: Mapping[str, Any]) -> TrackerParams:
        """The settings of a params dictionary; an unknown key is a ``ValueError`` naming it."""
        known = {f.name for f in fields(cls)}
        unknown = [k for k in params if k not in known]
        if unknown:
            raise ValueError(
                f"unknown tracker parameter {', '.join(map(repr, unknown))}; known: "
                f"{', '.join(sorted(known))}"
            )
        return cls(**params)

    def check_model(self, model: Model) -> None:
        """Refuse settings that name what ``model`` lacks: a ``sensor_noise`` entry for a
        sensor or channel it does not have (the core would ignore the channel silently)."""
        for sensor, channels in (self.sensor_noise or {}).items():
            if sensor not in model.sensor_names:
                raise ValueError(
                    f"noise for sensor {sensor!r}: model {model.name!r} has no such sensor; its "
                    f"sensors are {', '.join(model.sensor_names)}"
                )
            has = model.channels(sensor)
            for channel in channels:
                if channel not in has:
                    raise ValueError(
                        f"noise for {sensor}.{channel}: sensor {sensor!r} of model "
                        f"{model.name!r} has no {channel!r} channel; it has {', '.join(has)}"
                    )

    def to_dict(self) -> dict[str, Any]:
        """The params dictionary for :class:`Tracker`, without the fields left at None; an
        ``x0`` without ``init`` is the initial state (``init="state"``)."""
        out: dict[str, Any] = {}
        if self.x0 is not None and self.init is None:
            out["init"] = "state"
        for f in fields(self):
            value = getattr(self, f.name)
            # The rounds of expectation maximization are tracks of their own
            # (limbtrack.tracking.pipeline), not a setting of one tracker.
            if value is None or f.name == "em_iterations":
                continue
            # Plain lists: the core reads sequences of numbers, not arrays.
            if f.name in ("x0", "process_noise") and not isinstance(value, (int, float)):
                value = [float(v) for v in np.asarray(value, dtype=np.float64).ravel()]
            elif f.name in ("schedule", "init_std", "gate_modalities"):
                value = list(value)
            elif f.name == "sensor_noise":
                value = {s: dict(c) for s, c in value.items()}
            out[f.name] = value
        return out


def _check_positive(name: str, value: float | None, what: str = "standard deviation") -> None:
    if value is not None and (isinstance(value, bool) or not isinstance(value, numbers.Real)):
        raise TypeError(f"parameter {name!r} must be a number, not {type(value).__name__}")
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive {what}, not {value!r}")
