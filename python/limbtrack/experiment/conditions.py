"""The conditions of an experiment (how its recordings are simulated and tracked), the
estimators it compares, and what one run and one experiment give."""

from __future__ import annotations

import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model

__all__ = [
    "ESTIMATORS",
    "SMOOTHED",
    "SMOOTHED_EM",
    "Condition",
    "Example",
    "ModelDefaults",
    "Result",
    "Run",
    "TWICE",
    "model_defaults",
    "smoothed",
]

#: The estimators compared, in the order of the seed's Table I, then the replacing variant.
ESTIMATORS = ("s2s1", "s2s1s2", "ukf", "s2s1s2-replace")

#: A control to run beside them: the UKF told that every sensor ``s2s1s2`` visits twice is
#: sqrt(2) less noisy than it is, i.e. the UKF given that sensor's reading twice. In a
#: linear-Gaussian model this equals ``s2s1s2`` exactly (docs/estimators.md); numbers that
#: match on arm5 say that counting the reading twice is what makes ``s2s1s2`` differ.
TWICE = "ukf-twice"

#: What an estimator's name ends with for its estimates smoothed over the whole recording
#: (``"ukf-smoothed"``): the filter's forward pass, then the backward pass over its moments.
SMOOTHED = "-smoothed"

#: What an estimator's name ends with for its estimates smoothed with each joint's jerk
#: density first estimated from the recording (``"ukf-smoothed-em"``): :data:`EM_ROUNDS`
#: rounds of expectation maximization (:func:`limbtrack.tracking.pipeline.estimate_process_noise`).
SMOOTHED_EM = "-smoothed-em"
EM_ROUNDS = 5


def smoothed(estimators: Sequence[str], em: bool = False) -> list[str]:
    """Each of ``estimators`` followed by its smoothed twin, and with ``em`` by its twin
    smoothed with the jerk densities estimated."""
    twins = (SMOOTHED, SMOOTHED_EM) if em else (SMOOTHED,)
    return [name for e in estimators for name in (e, *(e + twin for twin in twins))]


#: State derivatives reported, with their units.
QUANTITIES = (("q", "rad"), ("dq", "rad/s"), ("ddq", "rad/s^2"))


#: Units of the noise of each channel, for descriptions.
_UNITS = {"gyr": "rad/s", "acc": "m/s^2", "mag": ""}


@dataclass(frozen=True)
class ModelDefaults:
    """The noise levels a model sets for all its sensors and joints (``[noise]`` of its TOML)."""

    #: Noise standard deviation per channel (``gyr`` rad/s, ``acc`` m/s^2, ``mag``).
    noise: dict[str, float]
    #: White-jerk spectral density, rad^2/s^5; None when joints set their own.
    jerk: float | None
    #: Whether some sensor sets its own noise.
    per_sensor: bool


def model_defaults(model: Model) -> ModelDefaults:
    """The :class:`ModelDefaults` of ``model``, read from its TOML."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:
        import tomli as tomllib

    description = tomllib.loads(model.to_toml())
    table = description.get("noise", {})
    joints_own = any("jerk" in joint for joint in description.get("joint", []))
    return ModelDefaults(
        noise={c: float(v) for c, v in table.items() if c != "jerk"},
        jerk=None if joints_own or "jerk" not in table else float(table["jerk"]),
        per_sensor=any("noise" in sensor for sensor in description.get("sensor", [])),
    )


@dataclass(frozen=True)
class Condition:
    """How the recordings of one experiment are simulated and tracked.

    Sensor noise levels are multiples of the model's defaults (``[noise]`` of its TOML).
    """

    #: Simulated motion: ``"paper"`` (seed eq. 30), ``"static"``, ``"functional"``, ``"random"``.
    scenario: str = "paper"
    #: Length of each recording, s.
    duration: float = 60.0
    #: Sampling rate, Hz.
    rate_hz: float = 100.0
    #: Speed of the ``"paper"`` motion (gamma of eq. 30), rad/s.
    gamma: float = 0.5
    #: Sensor noise in the recordings, as a multiple of the model's default; the trackers are
    #: told the same noise (times ``assumed_noise_scale``).
    noise_scale: float = 1.0
    #: Standard deviation of a constant gyroscope bias drawn per sensor and axis, rad/s. The
    #: trackers have no bias state: this measures what an unmodelled bias costs.
    gyr_bias: float = 0.0
    #: None: the trackers fit the initial posture to the first samples (the default). A number
    #: (rad): they start from the true joint angles, each moved by this much with a random sign,
    #: at zero velocity and acceleration, with the core's prior for a given start.
    init_error: float | None = None
    #: The trackers' white-jerk spectral density, rad^2/s^5; None: the model's.
    process_noise: float | None = None
    #: The trackers' sensor noise as a multiple of the noise actually in the recordings.
    assumed_noise_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ("duration", "rate_hz", "gamma", "noise_scale", "assumed_noise_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be positive, not {value!r}")
        if not (math.isfinite(self.gyr_bias) and self.gyr_bias >= 0):
            raise ValueError(f"gyr_bias must be >= 0 rad/s, not {self.gyr_bias!r}")
        if self.init_error is not None and not (
            math.isfinite(self.init_error) and self.init_error >= 0
        ):
            raise ValueError(f"init_error must be >= 0 rad, not {self.init_error!r}")
        if self.process_noise is not None and not (
            math.isfinite(self.process_noise) and self.process_noise > 0
        ):
            raise ValueError(f"process_noise must be positive, not {self.process_noise!r}")

    def describe(self, omit: str | None = None, defaults: ModelDefaults | None = None) -> str:
        """One line saying how the recordings were made and tracked, leaving out what depends
        on the field ``omit`` (the setting a sweep varies); with the model's ``defaults``, their
        values too."""
        noise = jerk = ""
        if defaults is not None:
            noise = " (" + ", ".join(
                f"{c} {v:g}{' ' + _UNITS[c] if _UNITS.get(c) else ''}"
                for c, v in defaults.noise.items()
            ) + ")"
            jerk = f", {defaults.jerk:g} rad^2/s^5" if defaults.jerk is not None else ""
        parts = {
            "gamma": f"paper motion (eq. 30, gamma {self.gamma:g} rad/s)"
            if self.scenario == "paper"
            else f"{self.scenario} motion",
            "duration": f"{self.duration:g} s",
            "rate_hz": f"{self.rate_hz:g} Hz",
            "noise_scale": f"sensor noise x{self.noise_scale:g} of the model's{noise}",
            "assumed_noise_scale": "trackers told the true noise"
            if self.assumed_noise_scale == 1
            else f"trackers told x{self.assumed_noise_scale:g} of the true noise",
            "gyr_bias": f"gyroscope bias std {self.gyr_bias:g} rad/s"
            if self.gyr_bias
            else "no gyroscope bias",
            "init_error": "initial posture fitted to the first samples"
            if self.init_error is None
            else f"start {self.init_error:g} rad from the true joint angles",
            "process_noise": f"the model's process noise{jerk}"
            if self.process_noise is None
            else f"process noise {self.process_noise:g} rad^2/s^5",
        }
        if omit == "gamma" and self.scenario == "paper":
            parts["gamma"] = "paper motion (eq. 30)"
        else:
            parts.pop(omit or "", None)
        return ", ".join(parts.values())


@dataclass(frozen=True)
class Run:
    """One estimator on one simulated recording."""

    estimator: str
    seed: int
    #: RMSE of each state column over the samples kept (rad, rad/s, rad/s^2).
    rmse: np.ndarray
    #: Root of the mean reported variance of each state column over the same samples.
    reported_std: np.ndarray
    #: NEES of the whole state at each sample kept (dimension 3n).
    nees: np.ndarray
    #: NEES of the joint angles alone at each sample kept (dimension n).
    nees_q: np.ndarray
    #: Per sample, the squared error and the reported variance, each averaged over the joints,
    #: for q, dq and ddq: shape (samples kept, 3). Kept only when asked for (plots).
    squared_error: np.ndarray | None = None
    variance: np.ndarray | None = None


@dataclass(frozen=True)
class Example:
    """One recording's truth and every estimator's mean and std, for plots."""

    t: np.ndarray
    truth: np.ndarray
    mean: dict[str, np.ndarray]
    std: dict[str, np.ndarray]


@dataclass
class Result:
    """Every run of every estimator under one condition."""

    condition: Condition
    model: str
    joints: list[str]
    joint_labels: list[str]
    seeds: list[int]
    estimators: list[str]
    #: Estimator name to its runs, in seed order.
    runs: dict[str, list[Run]]
    #: Start of each recording left out of every statistic, s.
    skip: float
    #: The model's noise defaults, for descriptions.
    defaults: ModelDefaults
    #: Times of the samples kept, from the first recording.
    t: np.ndarray
    #: The first recording, when plots were asked for.
    example: Example | None = None

    def rmse(self, estimator: str) -> np.ndarray:
        """Per-run RMSE of each state column, shape (runs, 3n)."""
        return np.array([r.rmse for r in self.runs[estimator]])

    def joint_mean_rmse(self, estimator: str) -> np.ndarray:
        """Per-run RMSE averaged over the joints (as in Table I), shape (runs, 3): q, dq, ddq."""
        n = len(self.joints)
        return self.rmse(estimator).reshape(-1, 3, n).mean(axis=2)

    def run_averaged_nees(self, estimator: str, q_only: bool = False) -> np.ndarray:
        """NEES averaged over the runs at each sample kept."""
        return np.mean([r.nees_q if q_only else r.nees for r in self.runs[estimator]], axis=0)

    def describe(self) -> str:
        return (
            f"{self.model}, {self.condition.describe(defaults=self.defaults)}; "
            f"{_runs(self.seeds)}"
            + (f"; first {self.skip:g} s of each run left out" if self.skip else "")
        )


def _runs(seeds: Sequence[int]) -> str:
    """``"10 runs, seeds 0-9"``, for consecutive seeds (as every experiment uses)."""
    if len(seeds) == 1:
        return f"1 run, seed {seeds[0]}"
    return f"{len(seeds)} runs, seeds {seeds[0]}-{seeds[-1]}"
