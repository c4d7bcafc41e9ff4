"""Smoothing from Python and the command line: `smooth` (the whole recording for every
estimate) and `lag` (the readings up to a fixed time after each sample), with the same columns
as the filter, more accurate, and bad settings refused with an error naming them; the jerk
densities estimated from the smoothed recording (`em_iterations`) with every estimator."""

import io
import sys

import numpy as np
import pytest

import limbtrack.tracking.pipeline
from limbtrack import (
    Recording,
    TrackerParams,
    load_estimate,
    load_model,
    save_recording,
    simulate,
    track,
)
from limbtrack._core import Tracker
from limbtrack.cli import main

ARM5 = load_model("arm5")


@pytest.fixture(scope="module")
def paper():
    return simulate(ARM5, "paper", duration=12.0, seed=11)


def q_rmse(estimate, truth, skip=5.0):
    keep = estimate.t >= estimate.t[0] + skip
    return float(np.sqrt(np.mean((estimate.mean[keep, :5] - truth.mean[keep, :5]) ** 2)))


def test_smoothed_estimates_have_the_filters_columns_and_are_more_accurate(paper):
    recording, truth = paper
    filtered = track(ARM5, recording, "ukf")
    smoothed = track(ARM5, recording, "ukf", {"smooth": True})
    assert smoothed.columns == filtered.columns
    assert smoothed.mean.shape == filtered.mean.shape and np.isfinite(smoothed.std).all()
    assert q_rmse(smoothed, truth) < 0.8 * q_rmse(filtered, truth)
    # The last sample has no readings after it: smoothed and filtered agree there.
    np.testing.assert_allclose(smoothed.mean[-1], filtered.mean[-1], rtol=1e-12, atol=1e-12)
    assert (smoothed.std[:-1, :5] <= filtered.std[:-1, :5] * (1 + 1e-9)).all()


def test_little_memory_gives_the_same_estimates(paper):
    recording, _ = paper
    kept = track(ARM5, recording, "s2s1", TrackerParams(smooth=True))
    segmented = track(ARM5, recording, "s2s1", TrackerParams(smooth=True, smooth_memory=0.05))
    np.testing.assert_array_equal(segmented.mean, kept.mean)
    np.testing.assert_array_equal(segmented.std, kept.std)


def test_a_lag_lies_between_the_filter_and_the_smoother(paper):
    recording, truth = paper
    errors = [q_rmse(track(ARM5, recording, "ukf", p), truth)
              for p in (None, {"lag": 0.1}, {"lag": 0.5}, {"smooth": True})]
    assert errors[0] > errors[1] > errors[2] > 0.9 * errors[3], errors
    long = track(ARM5, recording, "ukf", {"lag": 100.0})
    whole = track(ARM5, recording, "ukf", {"smooth": True})
    np.testing.assert_array_equal(long.mean, whole.mean)


def test_the_tracker_returns_rows_as_they_become_final(paper):
    recording, _ = paper
    t, z = recording.t, recording.z
    tracker = Tracker(ARM5, "s2s1", {"lag": 0.25})
    rows = [tracker.run(t[i : i + 100], z[i : i + 100], bias=True) for i in range(0, len(t), 100)]
    counts = [len(r[0]) for r in rows]
    # Each call returns the samples at least 0.25 s before its last one.
    assert counts[0] == 75 and all(c == 100 for c in counts[1:])
    rest = tracker.finish(bias=True)
    assert len(rest[0]) == 25 and rest[2].shape == (25, 6)
    mean = np.concatenate([r[0] for r in rows] + [rest[0]])
    np.testing.assert_array_equal(mean, track(ARM5, recording, "s2s1", {"lag": 0.25},
                                              check=False).mean)
    with pytest.raises(ValueError, match="step"):
        tracker.step(t[0], z[0])
    smoother = Tracker(ARM5, "ukf", {"smooth": True})
    assert len(smoother.run(t, z)[0]) == 0
    mean, std, cov, rejected = smoother.finish(covariance=True, rejected=True)
    assert cov.shape == (len(t), 15, 15) and rejected.shape == (len(t), 6)
    np.testing.assert_allclose(np.sqrt(np.diagonal(cov, axis1=1, axis2=2)), std, rtol=1e-12)
    with pytest.raises(ValueError, match="does not smooth"):
        Tracker(ARM5, "ukf").finish()


def test_a_refused_sample_keeps_the_rows_made_final_before_it(paper):
    recording, _ = paper
    t, z = recording.t[:200].copy(), recording.z[:200].copy()
    z[150, 0] = np.nan
    tracker = Tracker(ARM5, "ukf", {"lag": 0.1})
    from limbtrack._core import TrackingError

    with pytest.raises(TrackingError) as refused:
        tracker.run(t, z)
    assert refused.value.sample == 150
    # The rows that became final before sample 150 was refused come with the next call.
    mean, _ = tracker.run(t[151:152], recording.z[151:152])
    assert len(mean) == np.sum(t[:150] + 0.1 <= t[151]) > 100


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"smooth": True, "lag": 0.1}, "give one of them"),
        ({"lag": -0.5}, "lag must be >= 0 s"),
        ({"lag": float("nan")}, "lag must be >= 0 s"),
        ({"smooth_memory": 10}, "set smooth=True or lag with it"),
        ({"smooth": True, "smooth_memory": 0}, "smooth_memory must be a positive size"),
        ({"em_iterations": 3}, "set smooth=True with it"),
        ({"smooth": True, "em_iterations": -1}, "em_iterations must be >= 0"),
    ],
)
def test_bad_smoothing_settings_are_refused(paper, params, message):
    recording, _ = paper
    with pytest.raises(ValueError, match=message):
        track(ARM5, recording, "ukf", params)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"smooth": True, "lag": 0.1}, "'smooth' and 'lag'"),
        ({"lag": -0.5}, "parameter 'lag'"),
        ({"smooth_memory": 10}, "parameter 'smooth_memory'"),
        ({"smooth": "yes"}, "parameter 'smooth'"),
        ({"smooth": True, "smooth_memory": float("inf")}, "parameter 'smooth_memory'"),
    ],
)
def test_the_core_refuses_bad_smoothing_settings(params, message):
    with pytest.raises(ValueError, match=message):
        Tracker(ARM5, "ukf", params)


def test_command_line_smooth_and_lag(tmp_path, paper, capsys):
    recording, truth = paper
    save_recording(tmp_path / "rec.csv", recording)
    errors = {}
    for name, flags in [("filter", []), ("smooth", ["--smooth"]), ("lag", ["--lag", "0.25"]),
                        ("segments", ["--smooth", "--smooth-memory", "0.05"])]:
        out = tmp_path / f"{name}.csv"
        assert main(["track", str(tmp_path / "rec.csv"), "--algorithm", "ukf", *flags,
                     "-o", str(out)]) == 0
        estimate = load_estimate(out)
        assert estimate.columns == list(ARM5.state_columns())
        errors[name] = q_rmse(estimate, truth)
    assert errors["smooth"] < errors["lag"] < errors["filter"]
    assert errors["segments"] == errors["smooth"]
    for flags, message in [(["--smooth", "--lag", "1"], "not allowed with"),
                           (["--lag", "-1"], "negative"),
                           (["--lag", "soon"], "not a number"),
                           (["--smooth-memory", "10"], "--smooth or --lag keeps; give one with it"),
                           (["--smooth", "--smooth-memory", "0"], "not positive")]:
        capsys.readouterr()
        assert main(["track", str(tmp_path / "rec.csv"), *flags]) == 2
        assert message in capsys.readouterr().err


@pytest.fixture(scope="module")
def random_motion():
    return simulate(ARM5, "random", duration=30.0, seed=2)


@pytest.mark.parametrize("algorithm", ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"])
def test_jerk_densities_estimated_from_the_smoothed_recording(random_motion, algorithm):
    # The random motion is far smoother than the model's default jerk density assumes: the
    # densities found are lower, the estimate smoothed with them more accurate, and it is the
    # estimate smoothed with those densities given.
    recording, truth = random_motion
    notes = []
    params = TrackerParams(gyr_bias_walk=0.0, smooth=True)
    plain = track(ARM5, recording, algorithm, params)
    tuned = track(ARM5, recording, algorithm, TrackerParams(gyr_bias_walk=0.0, smooth=True,
                                                             em_iterations=3),
                  notes=notes.append)
    default = Tracker(ARM5, algorithm, {"gyr_bias_walk": 0.0}).jerk_density
    found = limbtrack.tracking.pipeline.estimate_process_noise(
        ARM5, recording, algorithm,
        TrackerParams(gyr_bias_walk=0.0, smooth=True, em_iterations=3))
    assert len(found) == 5 and all(0 < f < d for f, d in zip(found, default, strict=True))
    assert notes == ["jerk densities estimated from the smoothed recording (rad^2/s^5): "
                     + ", ".join(f"q{j + 1} {f:.3g}" for j, f in enumerate(found))]
    given = track(ARM5, recording, algorithm,
                  TrackerParams(gyr_bias_walk=0.0, smooth=True, process_noise=found))
    np.testing.assert_array_equal(tuned.mean, given.mean)
    assert q_rmse(tuned, truth) < q_rmse(plain, truth)
    with pytest.raises(TypeError, match="'em_iterations' must be a whole number"):
        TrackerParams(smooth=True, em_iterations=2.5)


def test_command_line_estimates_the_jerk(tmp_path, random_motion, capsys):
    recording, truth = random_motion
    save_recording(tmp_path / "rec.csv", recording)
    capsys.readouterr()
    assert main(["track", str(tmp_path / "rec.csv"), "--smooth", "--em-iterations", "2",
                 "-o", str(tmp_path / "est.csv")]) == 0
    assert "jerk densities estimated from the smoothed recording" in capsys.readouterr().err
    estimate = load_estimate(tmp_path / "est.csv")
    assert estimate.columns == list(ARM5.state_columns())
    for flags, message in [(["--em-iterations", "2"], "give --smooth with it"),
                           (["--smooth", "--em-iterations", "0"], "not at least 1")]:
        assert main(["track", str(tmp_path / "rec.csv"), *flags]) == 2
        assert message in capsys.readouterr().err


def test_an_empty_recording_is_estimated_empty_with_the_jerk_rounds_as_without(paper):
    recording, _ = paper
    empty = Recording(recording.t[:0], recording.z[:0], recording.columns, "empty")
    without = track(ARM5, empty, params={"smooth": True})
    notes = []
    rounds = track(ARM5, empty, params={"smooth": True, "em_iterations": 2}, notes=notes.append)
    assert len(rounds) == len(without) == 0 and rounds.columns == without.columns
    assert notes == []
    given = TrackerParams(smooth=True, em_iterations=2, process_noise=7.0)
    assert limbtrack.tracking.pipeline.estimate_process_noise(ARM5, empty, None, given) == [7.0] * 5


def test_the_jerk_rounds_are_counted_on_a_terminal_and_too_many_warned_of(paper, monkeypatch):
    class Terminal(io.StringIO):
        def isatty(self):
            return True

    recording, _ = paper
    short = Recording(recording.t[:30], recording.z[:30], recording.columns, "short")
    monkeypatch.setattr(sys, "stderr", Terminal())
    limbtrack.tracking.pipeline.estimate_process_noise(
        ARM5, short, None, TrackerParams(smooth=True, em_iterations=2), progress=True)
    assert "estimating the jerk, round 2 of 2: " in sys.stderr.getvalue()
    many = limbtrack.tracking.pipeline.MANY_ROUNDS + 1
    with pytest.warns(UserWarning, match=rf"^em_iterations={many} \(--em-iterations\): each "
                      rf"round smooths the whole recording once, {many + 1} smoothings in all"):
        limbtrack.tracking.pipeline.estimate_process_noise(
            ARM5, short, None, TrackerParams(smooth=True, em_iterations=many))


def test_live_tracking_refuses_smoothing():
    from limbtrack.live.lsl import track_live

    for params in (TrackerParams(smooth=True), TrackerParams(lag=0.1)):
        with pytest.raises(ValueError, match="'smooth' and 'lag' are for a recording"):
            track_live(ARM5, "in", "out", params=params)
