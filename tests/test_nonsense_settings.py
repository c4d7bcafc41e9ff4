"""Settings and inputs that would track into nonsense are refused or said: a latency beyond
any sensor's, a time stamp too far for the process model, a lag longer than its memory, a
model whose joints no sensor turns, and a start window of a very fast recording."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from limbtrack import Model, Recording, TrackerParams, load_model, save_recording, simulate, track
from limbtrack._core import MAX_START_SAMPLES
from limbtrack.body.model import ModelWarning
from limbtrack.cli import main

ARM5 = load_model("arm5")


@pytest.fixture(scope="module")
def paper():
    return simulate(ARM5, "paper", duration=3.0, seed=4)


def test_a_latency_past_half_a_second_is_refused(paper):
    recording, _ = paper
    with pytest.raises(ValueError, match=r"latency must be within \[0, 0.5\] s, got 1000000000"):
        track(ARM5, recording, "ukf", TrackerParams(latency=1e9))
    track(ARM5, recording, "ukf", TrackerParams(latency=0.5))


def test_a_time_stamp_too_far_ahead_names_the_jump_and_its_line(paper, tmp_path, capsys):
    recording, _ = paper
    t = recording.t.copy()
    t[100:] = 1e300 * (1 + np.arange(len(t) - 100))
    save_recording(tmp_path / "jump.csv", Recording(t, recording.z, recording.columns, ""))
    status = main(["track", str(tmp_path / "jump.csv"), "-o", str(tmp_path / "est.csv")])
    err = capsys.readouterr().err
    assert status == 2, err
    assert "line 102" in err and "time jumps from 0.99 s to 1e300 s" in err, err
    assert "diverged" not in err, err
    assert not (tmp_path / "est.csv").exists()


def test_a_lag_holds_no_more_than_its_memory(paper):
    recording, _ = paper
    # arm5 with bias states: some 11 kB a sample, 90 samples in 1 MB.
    with pytest.raises(ValueError, match=r"a smoothing lag of 1000000000 s holds 9\d samples at t = "
                                         r"0.9\d s, the 1 MB .* a lag of at most 0.9\d+ s"):
        track(ARM5, recording, "s2s1", TrackerParams(lag=1e9, smooth_memory=1))
    track(ARM5, recording, "s2s1", TrackerParams(lag=0.5, smooth_memory=1))
    # A lag longer than the recording within the default memory is the whole recording's
    # smoother (tests/test_smoothing.py).
    track(ARM5, recording, "s2s1", TrackerParams(lag=1e9))


def _arm_of(joints: int) -> Model:
    """arm5 with ``joints - 5`` hinges more past the forearm, and no sensor beyond it."""
    text = ARM5.to_toml()
    cut = text.index("[[sensor]]")
    extra = "".join(
        f'[[joint]]\nname = "x{k}"\nalpha_deg = 90.0\nd = 0.05\n\n' for k in range(joints - 5)
    )
    return Model.from_toml(text[:cut] + extra + text[cut:])


def test_joints_no_sensor_turns_are_warned_of(paper):
    recording, _ = paper
    with warnings.catch_warnings():
        warnings.simplefilter("error", ModelWarning)
        track(ARM5, recording, "s2s1")
    model = _arm_of(40)
    assert model.unobserved_joints == [f"x{k}" for k in range(35)]
    with pytest.warns(ModelWarning, match=r"35 of 40 joints turn no sensor \(x0, x1, .*, \.\.\.\)"):
        track(model, recording, "s2s1")


def test_the_start_is_fitted_to_a_bounded_number_of_samples():
    # 0.4 s at 10 kHz with a 0.3 s start window: 3000 samples in it, of which the fit takes
    # MAX_START_SAMPLES; the first call then needs no more, whatever the chunk size.
    recording, _ = simulate(ARM5, "paper", duration=0.4, seed=1, rate_hz=10_000.0)
    params = TrackerParams(init_window=0.3)
    whole = track(ARM5, recording, "ukf", params, chunk_size=100_000)
    small = track(ARM5, recording, "ukf", params, chunk_size=64)
    assert np.array_equal(whole.mean, small.mean)
    from limbtrack.tracking.pipeline import _start_rows

    assert _start_rows(recording.t, 0.3) == MAX_START_SAMPLES + 1
    first = Recording(recording.t[: MAX_START_SAMPLES + 1],
                      recording.z[: MAX_START_SAMPLES + 1], recording.columns, "")
    head = track(ARM5, first, "ukf", params)
    assert np.array_equal(head.mean[0], whole.mean[0])


def test_a_tracker_shared_between_threads_says_so():
    """A Tracker takes one call at a time: a second thread's call while a run goes on (the
    GIL released) is refused in a sentence, and the first run is unharmed."""
    import threading

    from limbtrack import Tracker

    recording, _ = simulate(ARM5, "paper", duration=60.0, seed=2)
    tracker = Tracker(ARM5, "ukf")
    alone = Tracker(ARM5, "ukf").run(recording.t, recording.z)[0]
    started, results = threading.Event(), {}

    def first() -> None:
        started.set()
        results["first"] = tracker.run(recording.t, recording.z)[0]

    thread = threading.Thread(target=first)
    thread.start()
    started.wait()
    refused = None
    while thread.is_alive() and refused is None:
        try:
            tracker.samples_seen  # noqa: B018
        except RuntimeError as e:
            refused = str(e)
    thread.join()
    assert refused is not None, "the run ended before a second call came"
    assert "in use by another thread" in refused and "a Tracker of its own" in refused, refused
    np.testing.assert_array_equal(results["first"], alone)
