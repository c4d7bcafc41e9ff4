"""The BROAD pipeline on the shipped excerpt: rejections per sample and in the CSV."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from limbtrack.evaluation.broad import (
    BENCHMARK_COLUMNS,
    BroadSettings,
    format_table,
    run_benchmark,
    track_trial,
)
from limbtrack.io.formats.broad import load_broad

BROAD = Path(__file__).parent / "data" / "broad_10_excerpt.hdf5"


def test_track_trial_reports_rejections_per_sample():
    trial = load_broad(BROAD)
    run = track_trial(trial)
    n = len(trial.recording.t)
    for flags in (run.mag_rejected, run.acc_rejected, run.gyr_rejected):
        assert flags.shape == (n,) and flags.dtype == bool
    # Without the tracker's gate only the field check leaves readings out.
    assert not run.acc_rejected.any() and not run.gyr_rejected.any()
    assert np.isfinite(run.quat).all()


def test_the_gate_and_bias_states_reach_the_tracker():
    trial = load_broad(BROAD)
    settings = BroadSettings()
    gated = replace(settings, params=replace(settings.params, gate=0.1, gate_warmup=0.0))
    run = track_trial(trial, gated)
    # The settings' noise levels are loose for a still sensor, so only a gate passing a
    # consistent reading with a small probability rejects much.
    assert run.acc_rejected.mean() > 0.1
    assert run.mag_rejected.mean() > track_trial(trial).mag_rejected.mean()
    biased = replace(settings, params=replace(settings.params, gyr_bias_walk=1e-4))
    assert np.isfinite(track_trial(trial, biased).quat).all()


def test_benchmark_columns_include_the_rejections():
    for column in ("mag_rejected", "acc_rejected", "gyr_rejected"):
        assert column in BENCHMARK_COLUMNS


def test_a_smoothed_trial_against_offline_vqf():
    trial = load_broad(BROAD)
    settings = BroadSettings()
    smoothed = replace(settings, params=replace(settings.params, smooth=True))
    run, causal = track_trial(trial, smoothed), track_trial(trial)
    assert run.quat.shape == causal.quat.shape and np.isfinite(run.quat).all()
    np.testing.assert_array_equal(run.mag_rejected, causal.mag_rejected)
    assert not np.allclose(run.quat, causal.quat)
    pytest.importorskip("vqf")
    (result,) = run_benchmark([BROAD], smoothed)
    assert result.smoothed and result.names == ("limbtrack smoothed", "offline VQF")
    assert result.row()["smoothed"] == 1 and "offline VQF total" in format_table([result])


def test_a_trial_smoothed_with_its_jerk_estimated():
    # The rounds see the readings the tracker sees (after the field check and the low-pass),
    # and the field check is untouched: only the density, and so the estimate, changes.
    trial = load_broad(BROAD)
    settings = BroadSettings()
    smoothed = replace(settings, params=replace(settings.params, smooth=True))
    estimated = replace(settings, params=replace(smoothed.params, em_iterations=2))
    run, fixed = track_trial(trial, estimated), track_trial(trial, smoothed)
    assert np.isfinite(run.quat).all() and not np.allclose(run.quat, fixed.quat)
    np.testing.assert_array_equal(run.mag_rejected, fixed.mag_rejected)
