"""Figures of the synthetic experiment (PNG, matplotlib; ``pip install 'limbtrack[plot]'``).

matplotlib is imported only when a figure is drawn, so the rest of the package works without it.
Figures are drawn on their own ``Figure`` objects, never through pyplot's global state.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

import numpy as np

from limbtrack.experiment.conditions import QUANTITIES, TWICE, Result, _runs
from limbtrack.experiment.runs import SweepResult
from limbtrack.experiment.statistics import nees_band, spread, wrap_angle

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

#: One dash pattern per estimator where the line style says nothing else: where their curves
#: coincide, the dashes of each let the others' colours through.
DASHES = {
    "s2s1": "-",
    "s2s1s2": (0, (6, 3)),
    "ukf": (0, (2, 2)),
    "s2s1s2-replace": (0, (8, 2, 2, 2)),
    TWICE: (0, (1, 3)),
}
#: One marker per estimator, for the same reason: a marker over another of another shape
#: leaves the other's corners showing.
MARKERS = {"s2s1": "o", "s2s1s2": "s", "ukf": "^", "s2s1s2-replace": "D", TWICE: "v"}

#: Window of the moving averages of errors over time, s: long enough to smooth sample noise,
#: short against the motion's period and the initial transient.
SMOOTHING = 0.25

#: Two estimators' curves nearer than this share of their panel's range at half of their
#: points or more look like one, the later drawn hiding the other: a line or a marker is about
#: that wide. The legend says so.
COINCIDE = 0.005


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


def _names(estimators: list[str],
           panels: Iterable[tuple[bool, Mapping[str, np.ndarray]]]) -> dict[str, str]:
    """Each estimator's name in the legend: ``"ukf (over s2s1)"`` where its curves, drawn
    after that estimator's, hide them (:data:`COINCIDE`) in every one of ``panels`` (whether
    its y axis is logarithmic, and each estimator's values there, its curves one after the
    other)."""
    panels = list(panels)
    names = dict(zip(estimators, estimators, strict=True))
    for k, e in enumerate(estimators):
        hidden = [b for b in estimators[:k] if names[b] == b and all(
            _coincide(log, curves, e, b) for log, curves in panels
            if e in curves and b in curves)]
        if hidden:
            names[e] = f"{e} (over {hidden[0]})"
    return names


def _coincide(log: bool, curves: Mapping[str, np.ndarray], a: str, b: str) -> bool:
    def values(v: np.ndarray) -> np.ndarray:
        v = np.asarray(v, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.log10(v) if log else v

    everything = np.concatenate([values(v) for v in curves.values()])
    everything = everything[np.isfinite(everything)]
    if not len(everything):
        return False
    span = float(everything.max() - everything.min()) or 1.0
    apart = np.abs(values(curves[a]) - values(curves[b]))
    apart = apart[np.isfinite(apart)]
    return bool(len(apart)) and float(np.median(apart)) <= COINCIDE * span


def _smooth(values: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Moving average over ``SMOOTHING`` seconds (fewer samples at the ends)."""
    step = float(np.median(np.diff(t))) if len(t) > 1 else 1.0
    width = max(1, int(round(SMOOTHING / step)))
    kernel = np.ones(width)
    counts = np.convolve(np.ones(len(values)), kernel, mode="same")
    return np.convolve(values, kernel, mode="same") / counts


def plot_tracking(result: Result, path: str | os.PathLike[str]) -> Figure:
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
    angles = [{"truth": np.degrees(example.truth[:, j]),
               **{e: np.degrees(example.mean[e][:, j]) for e in estimators}} for j in range(n)]
    names = _names(estimators, [(False, panel) for panel in angles])
    for j, (joint, label) in enumerate(zip(result.joints, result.joint_labels, strict=True)):
        ax = axes[j, 0]
        ax.plot(t, angles[j]["truth"], color="black", linewidth=2.2, label="truth")
        for e in estimators:
            ax.plot(t, angles[j][e], color=_color(e), linestyle=DASHES.get(e, "-"),
                    linewidth=0.9, label=names[e])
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
    return figure


def _two_lines(label: str) -> str:
    # Joint labels such as "shoulder flexion (+) / extension" break at the slash.
    return label.replace(" / ", "\n/ ", 1)


def plot_errors_over_time(result: Result, path: str | os.PathLike[str]) -> Figure:
    """For q, dq and ddq, the RMS error over runs and joints at each time against the reported
    standard deviation; then the run-averaged NEES against its chi-square band."""
    runs = {e: result.runs[e] for e in result.estimators}
    if any(r.squared_error is None for rs in runs.values() for r in rs):
        raise ValueError("the result has no per-sample errors: run with keep_example=True")
    t = result.t
    figure = _figure(11, 11)
    axes = figure.subplots(4, 1, sharex=True)
    # Per quantity and estimator: the RMS error and the reported std.
    errors = [{e: (np.sqrt(_smooth(np.mean([r.squared_error[:, k] for r in rs], axis=0), t)),
                   np.sqrt(np.mean([r.variance[:, k] for r in rs], axis=0)))
               for e, rs in runs.items()} for k in range(len(QUANTITIES))]
    nees = {e: _smooth(result.run_averaged_nees(e), t) for e in runs}
    # Per legend: the errors' panels share one, the NEES has its own.
    names = _names(list(runs), [(True, {e: np.concatenate(c) for e, c in panel.items()})
                                for panel in errors])
    nees_names = _names(list(runs), [(True, nees)])
    for k, (name, unit) in enumerate(QUANTITIES):
        ax = axes[k]
        for e, (rms, std) in errors[k].items():
            ax.plot(t, rms, color=_color(e), linewidth=1.2, label=f"{names[e]}: RMS error")
            ax.plot(t, std, color=_color(e), linewidth=1.2, linestyle="--",
                    label=f"{names[e]}: reported std")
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
        ax.plot(t, nees[e], color=_color(e), linewidth=1.2, label=nees_names[e])
    _log_y(ax)
    ax.set_ylabel(f"NEES of the state ({dof} dof)")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right", fontsize="small", ncols=3)
    ax.grid(True, which="both", alpha=0.3)
    ax.set_title(f"Consistency: NEES averaged over the runs, moving average over {SMOOTHING:g} s",
                 fontsize="medium")
    _suptitle(figure, result.describe())
    _save(figure, path)
    return figure


def plot_sweep(result: SweepResult, path: str | os.PathLike[str],
               reference: str = "ukf") -> Figure:
    """RMSE of q, dq and ddq and the mean NEES against the swept value; below, each estimator's
    difference from ``reference`` in % (paired over the seeds), where there is another
    estimator to compare, and the NEES of q alone."""
    sweep, values, results = result.sweep, np.asarray(result.values), result.results
    estimators = results[0].estimators
    n = len(results[0].joints)
    runs = len(results[0].seeds)
    compared = [e for e in estimators if e != reference] if reference in estimators else []
    # Per quantity and estimator, each value's spread over the runs: the RMSE, and its
    # difference from the reference's in %.
    rmse = [{e: [spread(res.joint_mean_rmse(e)[:, k]) for res in results] for e in estimators}
            for k in range(len(QUANTITIES))]
    ratios = [{e: [spread(100 * (res.joint_mean_rmse(e)[:, k]
                                 / res.joint_mean_rmse(reference)[:, k] - 1))
                   for res in results] for e in compared} for k in range(len(QUANTITIES))]
    nees = {q_only: {e: [float(np.mean(res.run_averaged_nees(e, q_only))) for res in results]
                     for e in estimators} for q_only in (False, True)}
    # Per legend: one for each row of RMSE and of differences, one for the NEES.
    names = _names(estimators, [(True, {e: [s.mean for s in v] for e, v in panel.items()})
                                for panel in rmse])
    ratio_names = _names(compared, [(False, {e: [s.mean for s in v] for e, v in panel.items()})
                                    for panel in ratios])
    nees_names = _names(estimators, [(True, panel) for panel in nees.values()])
    if compared:
        figure = _figure(17, 8)
        axes = figure.subplots(2, 4, sharex=True)
        tops, bottoms, consistency = axes[0, :3], axes[1, :3], (axes[0, 3], axes[1, 3])
        lowest = [*bottoms, axes[1, 3]]
    else:
        # Nothing to tell the reference from: no panels of differences, one row.
        figure = _figure(20, 4.4)
        axes = figure.subplots(1, 5, sharex=True)
        tops, bottoms, consistency, lowest = axes[:3], [], (axes[3], axes[4]), list(axes)
    for k, (name, unit) in enumerate(QUANTITIES):
        top = tops[k]
        for e, spreads in rmse[k].items():
            _errorbars(top, values, spreads, e, names[e])
        _log_y(top)
        top.set_title(f"RMSE of {name}, mean over joints and runs", fontsize="medium")
        top.set_ylabel(f"{name} RMSE [{unit}]")
    for bottom, (name, _), panel in zip(bottoms, QUANTITIES, ratios, strict=False):
        for e, spreads in panel.items():
            _errorbars(bottom, values, spreads, e, ratio_names[e])
        bottom.axhline(0, color=_color(reference), linewidth=1.5, label=reference)
        bottom.set_ylabel(f"{name} RMSE vs {reference} [%]")
        bottom.set_title(f"difference from {reference} (< 0: better)", fontsize="medium")
    for ax, dof, q_only, what in ((consistency[0], 3 * n, False, "state"),
                                  (consistency[1], n, True, "q alone")):
        low, high = nees_band(dof, runs)
        ax.axhspan(low, high, color="gray", alpha=0.2, label="95 % band")
        ax.axhline(dof, color="black", linewidth=0.8)
        for e, means in nees[q_only].items():
            ax.plot(values, means, marker=MARKERS.get(e, "o"), color=_color(e),
                    label=nees_names[e])
        _log_y(ax)
        ax.set_ylabel(f"mean NEES, {what} ({dof} dof)")
        ax.set_title(f"consistency, {what}: {dof} if consistent", fontsize="medium")
    for ax in figure.axes:
        _x_scale(ax, values)
        ax.grid(True, which="both", alpha=0.3)
    for ax in lowest:
        ax.set_xlabel(sweep.label)
    for ax in (tops[0], *bottoms[:1], consistency[0]):
        ax.legend(fontsize="small")
    first = results[0]
    _suptitle(
        figure,
        f"Sweep of the {sweep.label}: {first.model}, "
        f"{result.base.describe(sweep.field, first.defaults)}; {_runs(first.seeds)} at every "
        "value; bars: 95 % confidence interval of the mean over the runs",
    )
    _save(figure, path)
    return figure


def _errorbars(ax: Any, x: np.ndarray, spreads: list[Any], estimator: str, label: str) -> None:
    mean = np.array([s.mean for s in spreads])
    low = np.array([s.low for s in spreads])
    high = np.array([s.high for s in spreads])
    bars = None if np.isnan(low).any() else np.vstack([mean - low, high - mean])
    ax.errorbar(x, mean, yerr=bars, marker=MARKERS.get(estimator, "o"), capsize=3,
                color=_color(estimator), label=label)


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
