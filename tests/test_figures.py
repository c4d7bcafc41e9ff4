"""The figures, checked without eyes: each panel has something to draw, no two tick labels
meet, estimators whose curves coincide are told apart, and the chain's base is marked."""

import itertools

import numpy as np
import pytest

pytest.importorskip("matplotlib", reason="figures need matplotlib (the 'plot' extra)")

from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402

from limbtrack import load_model, simulate, track  # noqa: E402
from limbtrack.experiment import plots  # noqa: E402
from limbtrack.experiment.conditions import Condition  # noqa: E402
from limbtrack.experiment.runs import run_sweep, run_synthetic  # noqa: E402
from limbtrack.live.view import plot_chain  # noqa: E402

SHORT = Condition(duration=2.0)


@pytest.fixture(scope="module")
def result():
    return run_synthetic(SHORT, runs=2, keep_example=True, jobs=1)


def tick_labels(figure):
    """Every tick label drawn, with its box on the canvas."""
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    renderer = canvas.get_renderer()
    drawn = []
    for ax in figure.axes:
        for axis in (ax.xaxis, ax.yaxis, *([ax.zaxis] if hasattr(ax, "zaxis") else [])):
            low, high = sorted(axis.get_view_interval())
            slack = 1e-9 * max(abs(low), abs(high), 1.0)
            for tick in (*axis.get_major_ticks(), *axis.get_minor_ticks()):
                if low - slack <= tick.get_loc() <= high + slack:
                    drawn += [(label.get_text(), label.get_window_extent(renderer))
                              for label in (tick.label1, tick.label2)
                              if label.get_visible() and label.get_text()]
    return drawn


def assert_no_tick_labels_meet(figure):
    labels = tick_labels(figure)
    assert labels
    for (a, box_a), (b, box_b) in itertools.combinations(labels, 2):
        width = min(box_a.x1, box_b.x1) - max(box_a.x0, box_b.x0)
        height = min(box_a.y1, box_b.y1) - max(box_a.y0, box_b.y0)
        assert width <= 0.5 or height <= 0.5, (a, b, box_a, box_b)


def assert_every_panel_draws_something(figure):
    for ax in figure.axes:
        assert ax.has_data(), ax.get_title()


def test_the_tracking_figure_tells_coinciding_estimators_apart(result, tmp_path):
    figure = plots.plot_tracking(result, tmp_path / "tracking.png")
    estimators = result.estimators
    assert len(figure.axes) == len(result.joints) * (1 + len(estimators))
    assert_every_panel_draws_something(figure)
    assert_no_tick_labels_meet(figure)
    angles = figure.axes[0]
    # Each estimate dashed in its own pattern (what get_linestyle calls "--" for all).
    styles = {line.get_label(): str(line._unscaled_dash_pattern) for line in angles.get_lines()}
    assert len({styles[k] for k in styles if k != "truth"}) == len(estimators), styles
    # At this scale every estimate lies on the first one: the legend says which.
    assert "ukf (over s2s1)" in styles


def test_the_errors_figure_says_which_curves_hide_others(result, tmp_path):
    figure = plots.plot_errors_over_time(result, tmp_path / "errors.png")
    assert len(figure.axes) == 4
    assert_every_panel_draws_something(figure)
    assert_no_tick_labels_meet(figure)
    labels = [text.get_text() for text in figure.axes[0].get_legend().get_texts()]
    assert "ukf (over s2s1): RMS error" in labels, labels
    assert "s2s1: RMS error" in labels


@pytest.mark.parametrize("estimators, panels", [(["ukf", "s2s1"], 8), (["ukf"], 5)])
def test_a_sweep_figure_leaves_out_what_has_nothing_to_draw(tmp_path, estimators, panels):
    sweep = run_sweep("noise", [0.5, 1.0, 2.0], SHORT, runs=2, estimators=estimators, jobs=1)
    figure = plots.plot_sweep(sweep, tmp_path / "sweep.png")
    # With the UKF alone there is no difference from it to draw.
    assert len(figure.axes) == panels
    assert_every_panel_draws_something(figure)
    assert_no_tick_labels_meet(figure)
    markers = {line.get_label(): line.get_marker() for line in figure.axes[-1].get_lines()
               if line.get_label() in estimators}
    assert len(set(markers.values())) == len(estimators), markers
    for ax in figure.axes:
        if ax.get_subplotspec().is_last_row():
            assert ax.get_xlabel() == sweep.sweep.label


def test_the_chain_figure_marks_its_base_and_its_tick_labels_do_not_meet(tmp_path):
    model = load_model("arm5")
    recording, truth = simulate(model, "paper", duration=4.0, seed=1)
    estimate = track(model, recording)
    figure = plot_chain(model, estimate, tmp_path / "chain.png", truth=truth, instants=4)
    assert len(figure.axes) == 4
    assert_every_panel_draws_something(figure)
    assert_no_tick_labels_meet(figure)
    for ax, at in zip(figure.axes, np.linspace(0, len(estimate) - 1, 4), strict=True):
        base = [line for line in ax.get_lines() if line.get_label() == "base"]
        assert len(base) == 1 and base[0].get_marker() == "s"
        # At the base frame's origin: the chain hangs from it.
        x, y, z = base[0].get_data_3d()
        assert np.allclose([x[0], y[0], z[0]], 0.0), at
