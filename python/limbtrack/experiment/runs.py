"""Running an experiment: each estimator on each simulated recording of a condition
(:func:`run_synthetic`), and on each point of a sweep of one setting (:func:`run_sweep`).

Run ``i`` of an experiment simulates with seed ``seed + i``; every point of a sweep uses the
same seeds, so that differences between points and between estimators are paired.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any

import numpy as np

from limbtrack._core import Model, Tracker
from limbtrack.body.model import load_model
from limbtrack.experiment.conditions import (
    EM_ROUNDS,
    ESTIMATORS,
    SMOOTHED,
    SMOOTHED_EM,
    TWICE,
    Condition,
    Example,
    Result,
    Run,
    model_defaults,
)
from limbtrack.experiment.simulation import simulate
from limbtrack.experiment.statistics import nees, wrap_angle
from limbtrack.tracking.params import TrackerParams
from limbtrack.tracking.pipeline import _progress_bar, estimate_process_noise

__all__ = [
    "SWEEPS",
    "Sweep",
    "SweepResult",
    "run_sweep",
    "run_synthetic",
]


def _filter_of(estimator: str) -> tuple[str, bool, int]:
    """The filter an estimator runs, whether its estimates are smoothed, and the rounds of
    expectation maximization of the jerk densities before."""
    if estimator.endswith(SMOOTHED_EM):
        return estimator[: -len(SMOOTHED_EM)], True, EM_ROUNDS
    if estimator.endswith(SMOOTHED):
        return estimator[: -len(SMOOTHED)], True, 0
    return estimator, False, 0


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
