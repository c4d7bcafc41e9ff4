"""Monte Carlo experiments on simulated recordings: accuracy (the seed's Table I), consistency of
the reported uncertainty (NEES), and sweeps of one setting at a time.

Typical use::

    from limbtrack.experiment import Condition, run_synthetic, table_one

    result = run_synthetic(Condition(), runs=10, seed=0)
    print(table_one(result).to_markdown())

Run ``i`` of an experiment simulates with seed ``seed + i``; every point of a sweep uses the
same seeds, so that differences between points and between estimators are paired.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
import sys
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import numpy as np

from limbtrack._core import Model, Tracker
from limbtrack.io import open_output
from limbtrack.model import load_model
from limbtrack.params import TrackerParams
from limbtrack.simulation import simulate
from limbtrack.streams import output_folder
from limbtrack.tracking import _progress_bar, estimate_process_noise

__all__ = [
    "ESTIMATORS",
    "SMOOTHED",
    "SMOOTHED_EM",
    "SWEEPS",
    "Condition",
    "Example",
    "ModelDefaults",
    "Result",
    "Run",
    "Spread",
    "Sweep",
    "SweepResult",
    "TWICE",
    "Table",
    "model_defaults",
    "smoothed",
    "nees",
    "nees_band",
    "nees_table",
    "per_joint_table",
    "report",
    "run_sweep",
    "run_synthetic",
    "runs_table",
    "spread",
    "sweep_tables",
    "table_one",
    "to_markdown",
    "wrap_angle",
    "write_outputs",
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
#: rounds of expectation maximization (:func:`limbtrack.tracking.estimate_process_noise`).
SMOOTHED_EM = "-smoothed-em"
EM_ROUNDS = 5


def smoothed(estimators: Sequence[str], em: bool = False) -> list[str]:
    """Each of ``estimators`` followed by its smoothed twin, and with ``em`` by its twin
    smoothed with the jerk densities estimated."""
    twins = (SMOOTHED, SMOOTHED_EM) if em else (SMOOTHED,)
    return [name for e in estimators for name in (e, *(e + twin for twin in twins))]


def _filter_of(estimator: str) -> tuple[str, bool, int]:
    """The filter an estimator runs, whether its estimates are smoothed, and the rounds of
    expectation maximization of the jerk densities before."""
    if estimator.endswith(SMOOTHED_EM):
        return estimator[: -len(SMOOTHED_EM)], True, EM_ROUNDS
    if estimator.endswith(SMOOTHED):
        return estimator[: -len(SMOOTHED)], True, 0
    return estimator, False, 0


#: State derivatives reported, with their units.
QUANTITIES = (("q", "rad"), ("dq", "rad/s"), ("ddq", "rad/s^2"))

#: Confidence level of every interval and band.
LEVEL = 0.95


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


# ---------------------------------------------------------------------------------------------
# Statistics


@dataclass(frozen=True)
class Spread:
    """Mean of a statistic over runs, its sample standard deviation, and the Student-t 95 %
    confidence interval of the mean (NaN with fewer than two runs)."""

    mean: float
    std: float
    low: float
    high: float
    n: int


def _scipy_stats() -> Any:
    try:
        from scipy import stats
    except ModuleNotFoundError:
        raise ValueError(
            "the experiment's statistics need scipy: pip install 'limbtrack[experiment]'"
        ) from None
    return stats


def spread(values: Iterable[float]) -> Spread:
    """The :class:`Spread` of ``values`` (one per run)."""
    stats = _scipy_stats()
    x = np.asarray(list(values), dtype=np.float64)
    if x.size == 0:
        raise ValueError("no runs to summarize")
    mean = float(np.mean(x))
    if x.size < 2:
        return Spread(mean, math.nan, math.nan, math.nan, 1)
    std = float(np.std(x, ddof=1))
    half = float(stats.t.ppf(0.5 + LEVEL / 2, x.size - 1)) * std / math.sqrt(x.size)
    return Spread(mean, std, mean - half, mean + half, int(x.size))


def nees(error: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Normalized estimation error squared ``e^T P^-1 e`` of each row: ``error`` (N, d),
    ``covariance`` (N, d, d). Solved through the Cholesky factor of each P."""
    try:
        factor = np.linalg.cholesky(covariance)
    except np.linalg.LinAlgError:
        raise ValueError("NEES: a reported covariance is not positive definite") from None
    whitened = np.linalg.solve(factor, error[..., None])[..., 0]
    return np.sum(whitened**2, axis=-1)


def nees_band(dof: int, runs: int) -> tuple[float, float]:
    """The two-sided 95 % band of the NEES of a ``dof``-dimensional state averaged over ``runs``
    independent runs at one instant, for a consistent estimator: ``runs`` times that average is
    chi-square with ``dof * runs`` degrees of freedom, so the band is
    ``chi2.ppf([0.025, 0.975], dof * runs) / runs``."""
    low, high = _scipy_stats().chi2.ppf([0.5 - LEVEL / 2, 0.5 + LEVEL / 2], dof * runs) / runs
    return float(low), float(high)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles moved into [-pi, pi)."""
    # Readings are 2 pi-periodic in every joint angle, so an error of 2 pi is no error.
    return (angle + math.pi) % (2 * math.pi) - math.pi


# ---------------------------------------------------------------------------------------------
# Running


def _simulation_options(condition: Condition, noise: Mapping[str, float]) -> dict[str, Any]:
    options: dict[str, Any] = {}
    if condition.scenario == "paper":
        options["gamma"] = condition.gamma
    if condition.noise_scale != 1:
        options.update({f"{c}_noise": condition.noise_scale * v for c, v in noise.items()})
    if condition.gyr_bias:
        options["gyr_bias"] = condition.gyr_bias
    return options


def _visited_twice(model: Model) -> list[str]:
    """The sensors that ``s2s1s2`` updates with twice: its schedule runs from the sensor with
    the most joints above it to the one with the fewest and back, so all but that last one."""
    by_depth = sorted(model.sensor_names, key=lambda s: len(model.depends_on(s)), reverse=True)
    return by_depth[:-1]


def _tracker_params(
    model: Model,
    condition: Condition,
    estimator: str,
    noise: Mapping[str, float],
    truth0: np.ndarray,
    seed: int,
) -> TrackerParams:
    scale = condition.noise_scale * condition.assumed_noise_scale
    told = {c: scale * v for c, v in noise.items()} if scale != 1 else {}
    sensor_noise = None
    if estimator == TWICE:
        sensor_noise = {
            s: {c: scale * noise[c] / math.sqrt(2) for c in model.channels(s)}
            for s in _visited_twice(model)
        }
    start: dict[str, Any] = {}
    if condition.init_error is not None:
        n = len(truth0) // 3
        # Signs from the run's own seed: reproducible, and not the same offset in every run.
        signs = np.random.default_rng(seed).choice([-1.0, 1.0], size=n)
        x0 = np.zeros_like(truth0)
        x0[:n] = truth0[:n] + condition.init_error * signs
        start = {"init": "state", "x0": x0}
    # The seed's model, without gyroscope-bias states, as Table I is.
    return TrackerParams(
        gyr_bias_walk=0.0,
        process_noise=condition.process_noise,
        gyr_noise=told.get("gyr"),
        acc_noise=told.get("acc"),
        mag_noise=told.get("mag"),
        sensor_noise=sensor_noise,
        **start,
    )


@dataclass(frozen=True)
class _Task:
    condition: int
    seed: int
    estimator: str


def _run_one(
    model: Model,
    condition: Condition,
    noise: Mapping[str, float],
    seed: int,
    estimator: str,
    skip: float,
    series: bool,
    example: bool,
) -> tuple[Run, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray] | None]:
    """One estimator on one recording: its :class:`Run`, the times of the samples kept and,
    with ``example``, the truth, mean and std at those samples."""
    recording, truth = simulate(
        model, condition.scenario, condition.duration, condition.rate_hz, seed,
        **_simulation_options(condition, noise),
    )
    name, smooth, rounds = _filter_of(estimator)
    params = _tracker_params(model, condition, name, noise, truth.mean[0], seed)
    params = dataclasses.replace(params, smooth=smooth or None)
    algorithm = "ukf" if name == TWICE else name
    if rounds:
        found = estimate_process_noise(model, recording, algorithm,
                                       dataclasses.replace(params, em_iterations=rounds))
        params = dataclasses.replace(params, process_noise=found)
    tracker = Tracker(model, algorithm, params.to_dict())
    mean, std, covariance = tracker.run(recording.t, recording.z, covariance=True)
    if smooth:
        mean, std, covariance = tracker.finish(covariance=True)
    n = model.n_joints
    keep = recording.t >= recording.t[0] + skip
    if not keep.any():
        raise ValueError(
            f"skipping {skip:g} s leaves no samples of a {condition.duration:g} s recording"
        )
    error = mean[keep] - truth.mean[keep]
    error[:, :n] = wrap_angle(error[:, :n])
    covariance = covariance[keep]
    variance = std[keep] ** 2
    by_quantity = (-1, 3, n)
    run = Run(
        estimator=estimator,
        seed=seed,
        rmse=np.sqrt(np.mean(error**2, axis=0)),
        reported_std=np.sqrt(np.mean(variance, axis=0)),
        nees=nees(error, covariance),
        nees_q=nees(error[:, :n], covariance[:, :n, :n]),
        squared_error=(error**2).reshape(by_quantity).mean(axis=2) if series else None,
        variance=variance.reshape(by_quantity).mean(axis=2) if series else None,
    )
    trajectories = (truth.mean[keep], mean[keep], std[keep]) if example else None
    return run, recording.t[keep], trajectories


def _run_conditions(
    model: Model | str | os.PathLike[str],
    conditions: Sequence[Condition],
    runs: int,
    seed: int,
    estimators: Sequence[str],
    skip: float,
    jobs: int | None,
    progress: bool,
    keep_example: bool,
    description: str,
) -> list[Result]:
    model = load_model(model)
    if runs < 1:
        raise ValueError(f"runs must be at least 1, not {runs}")
    if skip < 0:
        raise ValueError(f"skip must not be negative, not {skip!r} s")
    if not estimators:
        raise ValueError("no estimators to compare")
    unknown = [e for e in estimators if _filter_of(e)[0] not in (*ESTIMATORS, TWICE)]
    if unknown:
        raise ValueError(
            f"unknown estimator {', '.join(unknown)}; choose from {', '.join(ESTIMATORS)} "
            f"or the control {TWICE}, each with {SMOOTHED} for its smoothed estimates or "
            f"{SMOOTHED_EM} for those with the jerk estimated"
        )
    if len(set(estimators)) != len(estimators):
        raise ValueError("an estimator is listed twice")
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs must be at least 1, not {jobs}")
    defaults = model_defaults(model)
    scaled = any(c.noise_scale != 1 or c.assumed_noise_scale != 1 for c in conditions)
    if defaults.per_sensor and (scaled or TWICE in estimators):
        raise ValueError(
            f"model {model.name!r} sets noise per sensor; scaling the noise needs one level per "
            "channel for all sensors (the [noise] table)"
        )
    noise = defaults.noise
    seeds = [seed + i for i in range(runs)]
    tasks = [_Task(c, s, e) for c in range(len(conditions)) for s in seeds for e in estimators]
    done: dict[_Task, tuple[Run, np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray] | None]]
    done = {}
    workers = jobs or os.cpu_count() or 1
    bar = _progress_bar(len(tasks), progress, description, "run", unit_scale=False)
    with bar, ThreadPoolExecutor(workers) as pool:
        futures = {
            pool.submit(
                _run_one, model, conditions[task.condition], noise, task.seed, task.estimator,
                skip, keep_example, keep_example and task.seed == seeds[0],
            ): task
            for task in tasks
        }
        try:
            for future in as_completed(futures):
                done[futures[future]] = future.result()
                bar.update(1)
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    results = []
    for c, condition in enumerate(conditions):
        first = {e: done[_Task(c, seeds[0], e)][2] for e in estimators}
        t = done[_Task(c, seeds[0], estimators[0])][1]
        example = None
        if keep_example:
            trajectories = {e: x for e, x in first.items() if x is not None}
            example = Example(
                t=t,
                truth=trajectories[estimators[0]][0],
                mean={e: x[1] for e, x in trajectories.items()},
                std={e: x[2] for e, x in trajectories.items()},
            )
        results.append(
            Result(
                condition=condition,
                model=model.name,
                joints=list(model.joint_names),
                joint_labels=list(model.joint_labels),
                seeds=seeds,
                estimators=list(estimators),
                runs={e: [done[_Task(c, s, e)][0] for s in seeds] for e in estimators},
                skip=skip,
                defaults=defaults,
                t=t,
                example=example,
            )
        )
    return results


def run_synthetic(
    condition: Condition | None = None,
    runs: int = 10,
    seed: int = 0,
    estimators: Sequence[str] = ESTIMATORS,
    model: Model | str | os.PathLike[str] = "arm5",
    skip: float = 0.0,
    jobs: int | None = None,
    progress: bool = False,
    keep_example: bool = False,
) -> Result:
    """Simulate ``runs`` recordings (seeds ``seed``, ``seed + 1``, ...) under ``condition`` and
    track each with every estimator.

    Statistics leave out the first ``skip`` seconds of each recording. ``jobs`` tracker runs go
    at once (default: one per core; the core releases the GIL). With ``progress`` a progress
    bar is drawn on standard error when that is a terminal. ``keep_example`` keeps the first
    recording's estimates and the per-sample errors, for plots. The same arguments give the
    same result.
    """
    return _run_conditions(
        model, [condition or Condition()], runs, seed, estimators, skip, jobs, progress,
        keep_example, "synthetic",
    )[0]


@dataclass(frozen=True)
class Sweep:
    """A setting of :class:`Condition` varied over a list of values, the rest held."""

    #: Name on the command line (``--sweep-NAME``) and in file names.
    name: str
    #: The :class:`Condition` field varied.
    field: str
    values: tuple[float, ...]
    #: Axis label, with the unit.
    label: str

    def conditions(
        self, base: Condition | None = None, values: Sequence[float] | None = None
    ) -> list[Condition]:
        """``base`` with the swept setting at each value (default: the sweep's own)."""
        values = list(self.values if values is None else values)
        if not values:
            raise ValueError(f"sweep {self.name}: no values")
        try:
            changes: list[dict[str, Any]] = [{self.field: v} for v in values]
            return [dataclasses.replace(base or Condition(), **c) for c in changes]
        except ValueError as e:
            raise ValueError(f"sweep {self.name}: {e}") from None


#: The sweeps the experiment knows: of the recordings (noise, gamma, rate, gyr-bias,
#: init-error), to see where each estimator wins, and of the trackers' settings (jerk,
#: assumed-noise), to choose their defaults.
SWEEPS: dict[str, Sweep] = {
    s.name: s
    for s in (
        Sweep("noise", "noise_scale", (0.25, 0.5, 1.0, 2.0, 4.0, 8.0),
              "sensor noise [multiple of the model's default]"),
        Sweep("gamma", "gamma", (0.125, 0.25, 0.5, 1.0, 2.0), "gamma of eq. 30 [rad/s]"),
        Sweep("rate", "rate_hz", (25.0, 50.0, 100.0, 200.0, 400.0), "sample rate [Hz]"),
        Sweep("gyr-bias", "gyr_bias", (0.0, 0.002, 0.005, 0.01, 0.02, 0.05),
              "gyroscope bias std [rad/s]"),
        Sweep("init-error", "init_error", (0.0, 0.1, 0.25, 0.5, 1.0),
              "initial joint angle error [rad]"),
        Sweep("jerk", "process_noise",
              (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0),
              "trackers' white-jerk spectral density [rad^2/s^5]"),
        Sweep("assumed-noise", "assumed_noise_scale", (0.5, 0.71, 1.0, 1.41, 2.0, 4.0),
              "trackers' sensor noise [multiple of the true noise]"),
    )
}


@dataclass
class SweepResult:
    """A :class:`Result` for every value of a sweep, in the order of the values."""

    sweep: Sweep
    #: The condition at every value but for the swept setting.
    base: Condition
    values: list[float]
    results: list[Result]


def run_sweep(
    sweep: Sweep | str,
    values: Sequence[float] | None = None,
    base: Condition | None = None,
    runs: int = 10,
    seed: int = 0,
    estimators: Sequence[str] = ESTIMATORS,
    model: Model | str | os.PathLike[str] = "arm5",
    skip: float = 0.0,
    jobs: int | None = None,
    progress: bool = False,
) -> SweepResult:
    """Run the experiment at each value of one setting (default: the sweep's own values), the
    others as in ``base``; every value uses the same seeds. Arguments as :func:`run_synthetic`."""
    if isinstance(sweep, str):
        if sweep not in SWEEPS:
            raise ValueError(f"unknown sweep {sweep!r}; choose from {', '.join(SWEEPS)}")
        sweep = SWEEPS[sweep]
    base = base or Condition()
    conditions = sweep.conditions(base, values)
    results = _run_conditions(
        model, conditions, runs, seed, estimators, skip, jobs, progress, False,
        f"sweep {sweep.name}",
    )
    return SweepResult(sweep, base, [getattr(c, sweep.field) for c in conditions], results)


# ---------------------------------------------------------------------------------------------
# Tables


@dataclass(frozen=True)
class Table:
    """A table as formatted text cells (for Markdown) and as numbers (for CSV)."""

    #: File name stem of the CSV.
    name: str
    title: str
    header: list[str]
    rows: list[list[str]]
    #: One dictionary per CSV row, the same keys in each.
    records: list[dict[str, Any]]
    #: Text under the table: what the numbers are.
    note: str = ""

    def to_markdown(self) -> str:
        lines = [
            f"**{self.title}**",
            "",
            "| " + " | ".join(self.header) + " |",
            "|" + "|".join("---" for _ in self.header) + "|",
            *("| " + " | ".join(row) + " |" for row in self.rows),
        ]
        if self.note:
            lines += ["", self.note]
        return "\n".join(lines)

    def write_csv(self, path: str | os.PathLike[str]) -> None:
        with open_output(path) as f:
            writer = csv.DictWriter(f, fieldnames=list(self.records[0]), lineterminator="\n")
            writer.writeheader()
            writer.writerows(self.records)


def _decimals(value: float) -> int:
    """Decimals that show three significant digits of ``value``."""
    if not math.isfinite(value) or value == 0:
        return 3
    return max(0, 2 - math.floor(math.log10(abs(value))))


def _format_spread(s: Spread, decimals: int) -> str:
    if s.n < 2:
        return f"{s.mean:.{decimals}f}"
    d = decimals
    return f"{s.mean:.{d}f} ± {s.std:.{d}f} [{s.low:.{d}f}, {s.high:.{d}f}]"


def _spread_record(s: Spread) -> dict[str, float]:
    return {"mean": s.mean, "std": s.std, "ci95_low": s.low, "ci95_high": s.high, "runs": s.n}


_SPREAD_NOTE = (
    "Cells: mean over runs ± sample standard deviation across runs [95 % confidence interval "
    "of the mean, Student t with runs - 1 degrees of freedom]."
)


def _spread_rows(
    result: Result, label: Callable[[int], list[str]], per_run: Callable[[str], np.ndarray],
    keys: Callable[[int], dict[str, Any]],
) -> tuple[list[list[str]], list[dict[str, Any]]]:
    """One row per column of ``per_run(estimator)`` (runs x rows), one cell per estimator."""
    values = {e: per_run(e) for e in result.estimators}
    rows, records = [], []
    for i in range(values[result.estimators[0]].shape[1]):
        spreads = {e: spread(v[:, i]) for e, v in values.items()}
        # One number of decimals per row, so that the estimators line up.
        d = _decimals(min(s.mean for s in spreads.values()))
        rows.append([*label(i), *(_format_spread(s, d) for s in spreads.values())])
        records += [{**keys(i), "estimator": e, **_spread_record(s)} for e, s in spreads.items()]
    return rows, records


def table_one(result: Result) -> Table:
    """The seed's Table I: RMSE of q, dq and ddq averaged over the joints, one column per
    estimator, with the spread across runs."""
    rows, records = _spread_rows(
        result,
        lambda k: [f"{QUANTITIES[k][0]} [{QUANTITIES[k][1]}]"],
        result.joint_mean_rmse,
        lambda k: {"quantity": QUANTITIES[k][0], "unit": QUANTITIES[k][1]},
    )
    return Table(
        "table1",
        "Table I: RMSE averaged over the joints",
        ["", *result.estimators],
        rows,
        records,
        f"{result.describe()}. RMSE of each joint over each run, averaged over the "
        f"{len(result.joints)} joints. {_SPREAD_NOTE}",
    )


def per_joint_table(result: Result) -> Table:
    """RMSE of each joint's q, dq and ddq, one column per estimator."""
    n = len(result.joints)

    def column(i: int) -> tuple[str, str, str, str]:
        k, j = divmod(i, n)
        unit = QUANTITIES[k][1]
        return f"{'d' * k}{result.joints[j]}", result.joints[j], result.joint_labels[j], unit

    rows, records = _spread_rows(
        result,
        lambda i: [f"{column(i)[0]} [{column(i)[3]}]", column(i)[2]],
        result.rmse,
        lambda i: dict(zip(("column", "joint", "label", "unit"), column(i), strict=True)),
    )
    return Table(
        "per_joint",
        "RMSE per joint",
        ["", "joint", *result.estimators],
        rows,
        records,
        f"{result.describe()}. {_SPREAD_NOTE}",
    )


def nees_table(result: Result) -> Table:
    """Mean NEES of the whole state and of the joint angles alone, against the chi-square band;
    and the reported standard deviation of q against the actual error."""
    n = len(result.joints)
    runs = len(result.seeds)
    full_band, q_band = nees_band(3 * n, runs), nees_band(n, runs)
    rows, records = [], []
    for e in result.estimators:
        cells: list[str] = []
        record: dict[str, Any] = {"estimator": e, "runs": runs}
        for label, dof, band, q_only in (("state", 3 * n, full_band, False),
                                         ("q", n, q_band, True)):
            averaged = result.run_averaged_nees(e, q_only)
            mean = float(np.mean(averaged))
            inside = float(np.mean((averaged >= band[0]) & (averaged <= band[1])))
            if mean > band[1]:
                verdict = "above: overconfident"
            elif mean < band[0]:
                verdict = "below: too cautious"
            else:
                verdict = "inside"
            cells += [f"{mean:.2f} ({verdict})", f"{100 * inside:.0f} %"]
            record.update({
                f"nees_{label}": mean, f"dof_{label}": dof, f"band_low_{label}": band[0],
                f"band_high_{label}": band[1], f"fraction_in_band_{label}": inside,
            })
        actual = float(np.mean(result.joint_mean_rmse(e)[:, 0]))
        reported = float(np.mean([r.reported_std[:n].mean() for r in result.runs[e]]))
        cells += [f"{reported:.{_decimals(reported)}f}", f"{actual / reported:.2f}"]
        record.update({"reported_std_q": reported, "rmse_q": actual,
                       "rmse_over_reported_q": actual / reported})
        rows.append([e, *cells])
        records.append(record)
    return Table(
        "nees",
        "Consistency: normalized estimation error squared (NEES)",
        ["", f"NEES, state ({3 * n} dof)", "samples in band", f"NEES, q ({n} dof)",
         "samples in band", "reported std of q [rad]", "RMSE / reported std, q"],
        rows,
        records,
        f"{result.describe()}. NEES = e^T P^-1 e at each sample, e the error of the estimate "
        "(joint angle errors wrapped to [-pi, pi)) and P its reported covariance; averaged over "
        "the runs at each sample, then over time. For a consistent estimator the run average "
        "at one sample, times the number of runs, is chi-square with dof x runs degrees of "
        "freedom: its 95 % band, chi2.ppf([0.025, 0.975], dof x runs) / runs, is "
        f"[{full_band[0]:.2f}, {full_band[1]:.2f}] for the state and "
        f"[{q_band[0]:.2f}, {q_band[1]:.2f}] for q ({runs} runs). 'samples in band': how often "
        "the run average falls in it (95 % if consistent). The time average of that run "
        "average is compared with the same band; averaging over time narrows its spread "
        "further, so a time average outside the band is a clear sign of inconsistency. "
        "Reported std of q: root of the mean reported variance, averaged over the joints; "
        "RMSE / reported std is 1 when the reported uncertainty of q is right.",
    )


def _run_records(result: Result, extra: Mapping[str, Any]) -> list[dict[str, Any]]:
    columns = [f"{'d' * k}{j}" for k in range(3) for j in result.joints]
    return [
        {
            **extra, "estimator": e, "seed": r.seed,
            **{f"rmse_{c}": float(v) for c, v in zip(columns, r.rmse, strict=True)},
            "nees_state": float(np.mean(r.nees)), "nees_q": float(np.mean(r.nees_q)),
        }
        for e in result.estimators
        for r in result.runs[e]
    ]


def runs_table(result: Result) -> Table:
    """The raw per-run numbers: every RMSE and the mean NEES of each run (CSV only)."""
    records = _run_records(result, {})
    return Table("runs", "Per-run numbers", list(records[0]), [], records, result.describe())


def sweep_tables(result: SweepResult, reference: str = "ukf") -> list[Table]:
    """For q, dq and ddq: the joint-averaged RMSE at each value of the sweep, one column per
    estimator, with each estimator's difference from ``reference`` (paired over the same seeds);
    then the mean NEES of the whole state at each value; then the raw per-run numbers."""
    sweep, values, results = result.sweep, result.values, result.results
    first = results[0]
    estimators = first.estimators
    paired = reference in estimators
    held = f"{first.model}, {result.base.describe(sweep.field, first.defaults)}"
    seeds = f"{_runs(first.seeds)} at every value"
    tables = []
    for k, (name, unit) in enumerate(QUANTITIES):
        rows, records = [], []
        for value, res in zip(values, results, strict=True):
            per_run = {e: res.joint_mean_rmse(e)[:, k] for e in estimators}
            row = [f"{value:g}"]
            for e in estimators:
                s = spread(per_run[e])
                cell = f"{s.mean:.{_decimals(s.mean)}f}"
                versus = {"vs_reference_percent": math.nan, "vs_reference_ci95_low": math.nan,
                          "vs_reference_ci95_high": math.nan}
                if paired and e != reference:
                    d = spread(100 * (per_run[e] / per_run[reference] - 1))
                    versus = {"vs_reference_percent": d.mean, "vs_reference_ci95_low": d.low,
                              "vs_reference_ci95_high": d.high}
                    cell += f" ({_signed_percent(d)})"
                row.append(cell)
                records.append({"sweep": sweep.name, "value": value, "quantity": name,
                                "unit": unit, "estimator": e, **_spread_record(s), **versus})
            rows.append(row)
        note = (
            f" In parentheses: the difference from {reference}, mean of the per-run ratios over "
            "the same seeds, with * where its 95 % confidence interval excludes zero."
            if paired else ""
        )
        tables.append(Table(
            f"sweep_{sweep.name}_{name}",
            f"Sweep {sweep.name}: RMSE of {name} [{unit}], averaged over the joints",
            [sweep.label, *estimators],
            rows,
            records,
            f"{held}; {seeds}. Mean over runs.{note}",
        ))
    n = len(first.joints)
    band = nees_band(3 * n, len(first.seeds))
    rows, records = [], []
    for value, res in zip(values, results, strict=True):
        means = {e: float(np.mean(res.run_averaged_nees(e))) for e in estimators}
        rows.append([f"{value:g}", *(f"{means[e]:.1f}" for e in estimators)])
        records += [
            {"sweep": sweep.name, "value": value, "estimator": e, "nees_state": means[e],
             "dof": 3 * n, "band_low": band[0], "band_high": band[1]}
            for e in estimators
        ]
    tables.append(Table(
        f"sweep_{sweep.name}_nees",
        f"Sweep {sweep.name}: mean NEES of the state ({3 * n} dof)",
        [sweep.label, *estimators],
        rows,
        records,
        f"{held}; {seeds}. {3 * n} if consistent; the 95 % band of one sample's run average "
        f"is [{band[0]:.1f}, {band[1]:.1f}].",
    ))
    raw = [
        record
        for value, res in zip(values, results, strict=True)
        for record in _run_records(res, {"sweep": sweep.name, "value": value})
    ]
    tables.append(Table(f"sweep_{sweep.name}_runs", f"Sweep {sweep.name}: per-run numbers",
                        list(raw[0]), [], raw, held))
    return tables


def _signed_percent(d: Spread) -> str:
    significant = d.n > 1 and (d.low > 0 or d.high < 0)
    return f"{d.mean:+.1f} %{'*' if significant else ''}"


def report(result: Result, sweeps: Sequence[SweepResult] = ()) -> list[Table]:
    """Every table of an experiment and its sweeps, in reading order."""
    tables = [table_one(result), per_joint_table(result), nees_table(result), runs_table(result)]
    for s in sweeps:
        tables += sweep_tables(s)
    return tables


def to_markdown(tables: Sequence[Table]) -> str:
    """The tables that have rows, as Markdown, one after the other."""
    return "\n\n".join(t.to_markdown() for t in tables if t.rows) + "\n"


def write_outputs(
    directory: str | os.PathLike[str], tables: Sequence[Table], prefix: str = "synthetic"
) -> list[str]:
    """Write ``<prefix>.md`` (every table with rows) and one ``<prefix>_<table>.csv`` per
    table into ``directory`` (created if need be); returns the paths written."""
    os.makedirs(output_folder(directory), exist_ok=True)
    markdown = os.path.join(directory, f"{prefix}.md")
    with open_output(markdown) as f:
        f.write(to_markdown(tables))
    paths = [markdown]
    for table in tables:
        path = os.path.join(directory, f"{prefix}_{table.name}.csv")
        table.write_csv(path)
        paths.append(path)
    return paths
