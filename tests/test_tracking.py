import numpy as np
import pytest

import limbtrack
from limbtrack import Recording, TrackerParams, evaluate, simulate, track


@pytest.fixture(scope="module")
def session(arm5):
    return simulate(arm5, "paper", duration=20.0, rate_hz=100.0, seed=2)


def test_one_row_per_sample_in_state_order(arm5, session):
    recording, _ = session
    estimate = track(arm5, recording)
    assert estimate.columns == list(arm5.state_columns())
    assert estimate.mean.shape == estimate.std.shape == (len(recording), 15)
    np.testing.assert_array_equal(estimate.t, recording.t)
    assert np.isfinite(estimate.mean).all()
    assert (estimate.std > 0).all()
    assert estimate.q.shape == estimate.dq.shape == estimate.ddq.shape == (len(recording), 5)
    assert np.shares_memory(estimate.q, estimate.mean)


@pytest.mark.parametrize("algorithm", ["ukf", "s2s1", "s2s1s2", "s2s1s2-replace"])
def test_chunked_runs_equal_one_run(arm5, session, algorithm):
    recording, _ = session
    whole = track(arm5, recording, algorithm, chunk_size=len(recording))
    chunked = track(arm5, recording, algorithm, chunk_size=37)
    np.testing.assert_array_equal(chunked.mean, whole.mean)
    np.testing.assert_array_equal(chunked.std, whole.std)


def test_chunks_shorter_than_the_init_window_change_nothing(arm5, session):
    recording, _ = session
    short = Recording(recording.t[:400], recording.z[:400], recording.columns)
    for params in (None, TrackerParams(init_window=0.25)):
        whole = track(arm5, short, "s2s1", params, chunk_size=len(short))
        # 3 samples span 0.03 s, less than the window the initial posture is fitted over.
        tiny = track(arm5, short, "s2s1", params, chunk_size=3)
        np.testing.assert_array_equal(tiny.mean, whole.mean)


def test_tracker_run_continues_like_track(arm5, session):
    recording, _ = session
    estimate = track(arm5, recording, "ukf")
    tracker = limbtrack.Tracker(arm5, "ukf")
    assert tracker.mean is None
    mean, std = tracker.run(recording.t, recording.z)
    np.testing.assert_array_equal(mean, estimate.mean)
    np.testing.assert_array_equal(std, estimate.std)
    np.testing.assert_array_equal(tracker.mean, estimate.mean[-1])
    np.testing.assert_allclose(np.sqrt(np.diag(tracker.covariance)), estimate.std[-1], rtol=1e-12)


def test_initial_state_options(arm5, session):
    recording, truth = session
    short = Recording(recording.t[:200], recording.z[:200], recording.columns)
    from_truth = track(arm5, short, "s2s1", TrackerParams(init="state", x0=truth.mean[0]))
    from_zero = track(arm5, short, "s2s1", TrackerParams(init="zero"))
    # Starting at the true state, the first estimate is far closer than starting from zero.
    first_error = np.abs(from_truth.q[0] - truth.q[0]).max()
    assert first_error < np.abs(from_zero.q[0] - truth.q[0]).max() / 5
    with pytest.raises(ValueError, match="x0"):
        track(arm5, short, "s2s1", TrackerParams(init="state", x0=np.zeros(14)))


def test_tracking_follows_the_simulated_arm(arm5, session):
    recording, truth = session
    result = evaluate(track(arm5, recording, "s2s1s2"), truth, skip=5.0)
    assert result.rmse_deg.max() < 0.5, str(result)
    # The paper motion holds q3 still, so it alone has no correlation.
    assert np.isnan(result.correlation[2])
    assert np.delete(result.correlation, 2).min() > 0.999, str(result)


def test_columns_are_matched_by_name(arm5, session):
    recording, _ = session
    reversed_columns = recording.columns[::-1]
    shuffled = Recording(recording.t, recording.z[:, ::-1], reversed_columns)
    np.testing.assert_array_equal(
        track(arm5, shuffled, "s2s1").mean, track(arm5, recording, "s2s1").mean
    )
    with pytest.raises(ValueError, match="lacks the columns forearm_mag_z"):
        track(arm5, Recording(recording.t, recording.z[:, :-1], recording.columns[:-1]))


def test_params_reach_the_tracker(arm5, session):
    recording, _ = session
    short = Recording(recording.t[:300], recording.z[:300], recording.columns)
    default = track(arm5, short, "s2s1")
    noisy = track(arm5, short, "s2s1", TrackerParams(acc_noise=5.0))
    as_dict = track(arm5, short, "s2s1", {"acc_noise": 5.0})
    assert not np.array_equal(default.mean, noisy.mean)
    np.testing.assert_array_equal(noisy.mean, as_dict.mean)
    with pytest.raises(ValueError, match="'acc_nois'"):
        track(arm5, short, "s2s1", {"acc_nois": 5.0})


def test_unknown_algorithm_is_a_value_error(arm5, session):
    recording, _ = session
    with pytest.raises(ValueError, match="kalman"):
        track(arm5, recording, "kalman")


def test_progress_bar_stays_off_without_a_terminal(arm5, session, capsys):
    recording, _ = session
    track(arm5, Recording(recording.t[:50], recording.z[:50], recording.columns), progress=True)
    captured = capsys.readouterr()
    assert captured.err == "" and captured.out == ""


def test_tracker_is_reexported():
    assert limbtrack.tracking.pipeline.Tracker is limbtrack.Tracker


def test_latency_reports_the_state_predicted_ahead():
    import limbtrack
    from limbtrack._core import Tracker

    model = limbtrack.load_model("arm5")
    rec, _ = limbtrack.simulate(model, duration=5.0, seed=1)
    dt = float(rec.t[1] - rec.t[0])
    now = Tracker(model, "ukf").run(rec.t, rec.z)[0]
    ahead = Tracker(model, "ukf", {"latency": dt}).run(rec.t, rec.z)[0]
    q = slice(0, model.n_joints)
    settled = slice(100, None)
    # Predicted one step ahead, the estimate lands on the next sample's filtered estimate,
    # much closer than the estimate of its own sample is.
    miss = np.abs(ahead[:-1, q] - now[1:, q])[settled].mean()
    step = np.abs(now[:-1, q] - now[1:, q])[settled].mean()
    assert miss < 0.1 * step
    assert np.array_equal(Tracker(model, "ukf", {"latency": 0.0}).run(rec.t, rec.z)[0], now)
    with pytest.raises(ValueError, match="latency"):
        Tracker(model, "ukf", {"latency": -1.0})
