"""Figures of the synthetic experiment (PNG, matplotlib; ``pip install 'limbtrack[plot]'``).

matplotlib is imported only when a figure is drawn, so the rest of the package works without it.
Figures are drawn on their own ``Figure`` objects, never through pyplot's global state.
"""

from __future__ import annotations

import os
import textwrap
from typing import TYPE_CHECKING, Any

import numpy as np

from limbtrack.experiment import (
    QUANTITIES,
    TWICE,
    Result,
    SweepResult,
    _runs,
    nees_band,
    spread,
    wrap_angle,
)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["plot_errors_over_time", "plot_sweep", "plot_tracking", "require_matplotlib"]

#: One colour per estimator in every figure; the truth is black.
COLORS = {
    "s2s1": "tab:blue",
    "s2s1s2": "tab:red",
    "ukf": "tab:orange",
    "s2s1s2-replace": "tab:green",
    TWICE: "tab:purple",
}

#: Window of the moving averages of errors over time, s: long enough to smooth sample noise,
#: short against the motion's period and the initial transient.
SMOOTHING = 0.25


def require_matplotlib() -> None:
    """Raise a ``ValueError`` saying how to install matplotlib when it is missing."""
    try:
        import matplotlib  # noqa: F401
    except ModuleNotFoundError:
        raise ValueError(
            "figures need matplotlib: pip install 'limbtrack[plot]'"
        ) from None


def _figure(width: float, height: float) -> Figure:
    require_matplotlib()
    from matplotlib.figure import Figure

    return Figure(figsize=(width, height), dpi=100, layout="constrained")


def _save(figure: Figure, path: str | os.PathLike[str]) -> None:
    figure.savefig(os.fspath(path), format="png")


def _suptitle(figure: Figure, text: str) -> None:
    width = int(figure.get_figwidth() * 14)
    figure.suptitle(textwrap.fill(text, width), fontsize="medium")


def _log_y(ax: Any) -> None:
    """A log y axis labelled with plain numbers, at 1, 2 and 5 times the powers of ten over a
    range of a few decades (so that less than a decade still has labels), at the powers alone
    over a wider one. Call it after plotting, when the range is known."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_yscale("log")
    low, high = ax.get_ylim()
    wide = high > 1000 * low
    ax.yaxis.set_major_locator(LogLocator(subs=(1.0,) if wide else (1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.yaxis.set_minor_formatter(NullFormatter())


def _color(estimator: str) -> str:
    return COLORS.get(estimator, "tab:gray")


def _smooth(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Moving average over ``SMOOTHING`` seconds (fewer samples at the ends)."""
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    width = max(1, int(round(SMOOTHING / step)))
    kernel = np.ones(width)
    counts = np.convolve(np.ones(len(values)), kernel, mode="same")
    return np.convolve(values, kernel, mode="same") / counts


def plot_tracking(result: Result, path: str | os.PathLike[str]) -> None:
    """The seed's Fig. 6 for every estimator, on the first recording: each joint's true and
    estimated angle over time, then each estimator's error with its +-2 sigma band."""
    example = result.example
    if example is None:
        raise ValueError("the result has no example recording: run with keep_example=True")
    n = len(result.joints)
    estimators = result.estimators
    figure = _figure(3.4 + 2.8 * len(estimators), 1.9 * n + 1.2)
    axes = figure.subplots(n, 1 + len(estimators), sharex=True, squeeze=False)
    t = example.t
    for j, (joint, label) in enumerate(zip(result.joints, result.joint_labels, strict=True)):
        truth = np.degrees(example.truth[:, j])
        ax = axes[j, 0]
        ax.plot(t, truth, color="black", linewidth=2.2, label="truth")
        for e in estimators:
            ax.plot(t, np.degrees(example.mean[e][:, j]), color=_color(e), linewidth=0.9,
                    label=e)
        ax.set_ylabel(f"{joint}: {_two_lines(label)} [deg]", fontsize="small")
        error_axes = axes[j, 1:]
        for ax, e in zip(error_axes, estimators, strict=True):
            error = np.degrees(wrap_angle(example.mean[e][:, j] - example.truth[:, j]))
            band = 2 * np.degrees(example.std[e][:, j])
            ax.fill_between(t, -band, band, color=_color(e), alpha=0.25, linewidth=0,
                            label="±2σ reported")
            ax.plot(t, error, color=_color(e), linewidth=0.6, label="error")
            ax.axhline(0, color="black", linewidth=0.5)
        # One scale per joint for all estimators, set by the band (the early transient would
        # otherwise flatten the rest).
        limit = 1.5 * max(
            float(np.percentile(2 * np.degrees(example.std[e][:, j]), 95)) for e in estimators
        )
        for ax in error_axes:
            ax.set_ylim(-limit, limit)
        error_axes[0].set_ylabel("error [deg]")
    axes[0, 0].set_title("joint angle\ntruth and estimates", fontsize="medium")
    for ax, e in zip(axes[0, 1:], estimators, strict=True):
        ax.set_title(f"{e}\nerror = estimate − truth,\nreported ±2σ shaded", fontsize="medium")
    handles, labels = axes[0, 0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="outside lower center", ncols=len(labels))
    for ax in axes[-1]:
        ax.set_xlabel("time [s]")
    _suptitle(figure, f"Tracking one recording (seed {result.seeds[0]}) with every "
              f"estimator: {result.model}, {result.condition.describe(defaults=result.defaults)}")
    _save(figure, path)


def _two_lines(label: str) -> str:
    # Joint labels such as "shoulder flexion (+) / extension" break at the slash.
    return label.replace(" / ", "\n/ ", 1)


def plot_errors_over_time(result: Result, path: str | os.PathLike[str]) -> None:
    """For q, dq and ddq, the RMS error over runs and joints at each time against the reported
    standard deviation; then the run-averaged NEES against its chi-square band."""
    runs = {e: result.runs[e] for e in result.estimators}
    if any(r.squared_error is None for rs in runs.values() for r in rs):
        raise ValueError("the result has no per-sample errors: run with keep_example=True")
    t = result.t
    figure = _figure(11, 11)
    axes = figure.subplots(4, 1, sharex=True)
    for k, (name, unit) in enumerate(QUANTITIES):
        ax = axes[k]
        for e, rs in runs.items():
            squared = np.mean([r.squared_error[:, k] for r in rs], axis=0)  # type: ignore[index]
            variance = np.mean([r.variance[:, k] for r in rs], axis=0)  # type: ignore[index]
            ax.plot(t, np.sqrt(_smooth(squared, t)), color=_color(e), linewidth=1.2,
                    label=f"{e}: RMS error")
            ax.plot(t, np.sqrt(variance), color=_color(e), linewidth=1.2,
                    linestyle="--", label=f"{e}: reported std")
        _log_y(ax)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(loc="upper right", fontsize="small", ncols=len(runs))
    axes[0].set_title(
        f"Error over time, RMS over {len(result.seeds)} runs and the {len(result.joints)} "
        f"joints: solid the actual error (moving average over {SMOOTHING:g} s), dashed the "
        "reported std",
        fontsize="medium",
    )
    ax = axes[3]
    dof = 3 * len(result.joints)
    low, high = nees_band(dof, len(result.seeds))
    ax.axhspan(low, high, color="gray", alpha=0.2,
               label=f"95 % band of one sample's run average [{low:.1f}, {high:.1f}]")
    ax.axhline(dof, color="black", linewidth=0.8, label=f"consistent: {dof}")
    for e in runs:
        ax.plot(t, _smooth(result.run_averaged_nees(e), t), color=_color(e), linewidth=1.2,
                label=e)
    _log_y(ax)
    ax.set_ylabel(f"NEES of the state ({dof} dof)")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right", fontsize="small", ncols=3)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(f"Consistency: NEES averaged over the runs, moving average over {SMOOTHING:g} s",
                 fontsize="medium")
    _suptitle(figure, result.describe())
    _save(figure, path)


def plot_sweep(result: SweepResult, path: str | os.PathLike[str], reference: str = "ukf") -> None:
    """RMSE of q, dq and ddq and the mean NEES against the swept value; below, each estimator's
    difference from ``reference`` in % (paired over the seeds) and the NEES of q alone."""
    sweep, values, results = result.sweep, np.asarray(result.values), result.results
    estimators = results[0].estimators
    n = len(results[0].joints)
    runs = len(results[0].seeds)
    figure = _figure(17, 8)
    axes = figure.subplots(2, 4, sharex=True)
    for k, (name, unit) in enumerate(QUANTITIES):
        top, bottom = axes[0, k], axes[1, k]
        for e in estimators:
            per_run = [res.joint_mean_rmse(e)[:, k] for res in results]
            s = [spread(x) for x in per_run]
            _errorbars(top, values, s, e)
            if e != reference and reference in estimators:
                ratio = [
                    spread(100 * (x / res.joint_mean_rmse(reference)[:, k] - 1))
                    for x, res in zip(per_run, results, strict=True)
                ]
                _errorbars(bottom, values, ratio, e)
        _log_y(top)
        top.set_title(f"RMSE of {name}, mean over joints and runs", fontsize="medium")
        top.set_ylabel(f"{name} RMSE [{unit}]")
        bottom.axhline(0, color=_color(reference), linewidth=1.5, label=reference)
        bottom.set_ylabel(f"{name} RMSE vs {reference} [%]")
        bottom.set_title(f"difference from {reference} (< 0: better)", fontsize="medium")
    for ax, dof, q_only, what in ((axes[0, 3], 3 * n, False, "state"),
                                  (axes[1, 3], n, True, "q alone")):
        low, high = nees_band(dof, runs)
        ax.axhspan(low, high, color="gray", alpha=0.2, label="95 % band")
        ax.axhline(dof, color="black", linewidth=0.8)
        for e in estimators:
            means = [float(np.mean(res.run_averaged_nees(e, q_only))) for res in results]
            ax.plot(values, means, marker="o", color=_color(e), label=e)
        _log_y(ax)
        ax.set_ylabel(f"mean NEES, {what} ({dof} dof)")
        ax.set_title(f"consistency, {what}: {dof} if consistent", fontsize="medium")
    for ax in axes.ravel():
        _x_scale(ax, values)
        ax.grid(True, which="both", alpha=0.3)
    for ax in axes[1]:
        ax.set_xlabel(sweep.label)
    axes[0, 0].legend(fontsize="small")
    axes[1, 0].legend(fontsize="small")
    axes[0, 3].legend(fontsize="small")
    first = results[0]
    _suptitle(
        figure,
        f"Sweep of the {sweep.label}: {first.model}, "
        f"{result.base.describe(sweep.field, first.defaults)}; {_runs(first.seeds)} at every "
        "value; bars: 95 % confidence interval of the mean over the runs",
    )
    _save(figure, path)


def _errorbars(ax: Any, x: np.ndarray, spreads: list[Any], estimator: str) -> None:
    mean = np.array([s.mean for s in spreads])
    low = np.array([s.low for s in spreads])
    high = np.array([s.high for s in spreads])
    bars = None if np.isnan(low).any() else np.vstack([mean - low, high - mean])
    ax.errorbar(x, mean, yerr=bars, marker="o", capsize=3, color=_color(estimator),
                label=estimator)


def _x_scale(ax: Any, values: np.ndarray) -> None:
    if (values > 0).all():
        ax.set_xscale("log")
    else:
        # Zero (the no-bias or no-error baseline) cannot sit on a log axis.
        ax.set_xscale("symlog", linthresh=float(np.min(values[values > 0])))
    ax.set_xticks(values)
    ax.set_xticklabels([f"{v:g}" for v in values])
    ax.minorticks_off()
    if len(values) > 7:
        # Many values on a log axis: upright labels would run into each other.
        ax.tick_params(axis="x", labelrotation=60)
