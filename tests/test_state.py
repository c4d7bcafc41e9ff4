"""A tracker's state exported and imported: a recording tracked in two runs, with the state
carried between them, equals one run bit for bit."""

import pickle

import numpy as np
import pytest

import limbtrack
from limbtrack import Tracker, load_model
from limbtrack.body.spec import without_channels


@pytest.fixture(scope="module")
def model():
    return load_model("arm5")


@pytest.fixture(scope="module")
def recording(model):
    return limbtrack.simulate(model, "paper", duration=6.0, seed=5)[0]


def by_state(tracker):
    made = Tracker(*tracker.__reduce__()[1])
    made.set_state(tracker.get_state())
    return made


CASES = {
    "s2s1s2": ("s2s1s2", None),
    "ukf, gate still warming up": ("ukf", {"gate": 0.999}),
    "replace, no bias, latency": ("s2s1s2-replace", {"gyr_bias_walk": 0.0, "latency": 0.02}),
    "zero start": ("s2s1", {"init": "zero"}),
    "magnetometer headings": ("s2s1s2", {"magnetometer": "heading", "field_time_constant": 2.0}),
}


@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("carry", [by_state, lambda t: pickle.loads(pickle.dumps(t))],
                         ids=["get/set_state", "pickle"])
# From 20 on: the start is fitted to the first call's first 0.1 s, whatever is carried.
@pytest.mark.parametrize("split", [20, 37, 400])
def test_two_runs_with_the_state_carried_equal_one(model, recording, case, carry, split):
    algorithm, params = CASES[case]
    outputs = dict(covariance=True, rejected=True)
    whole = Tracker(model, algorithm, params).run(recording.t, recording.z, **outputs)
    first = Tracker(model, algorithm, params)
    head = first.run(recording.t[:split], recording.z[:split], **outputs)
    tail = carry(first).run(recording.t[split:], recording.z[split:], **outputs)
    for one, part, rest in zip(whole, head, tail, strict=True):
        assert np.array_equal(one, np.concatenate([part, rest]))


def test_a_dropout_and_its_reacquisitions_carry_over(model, recording):
    # Without magnetometers the heading is lost in a dropout and cannot be re-fitted: the
    # record of that fruitless fit is part of the state.
    no_mag = without_channels(model, ["upperarm_mag", "forearm_mag"])
    rec = recording.select(list(no_mag.measurement_columns()))
    z = rec.z.copy()
    z[200:400] = np.nan
    params = {"missing": "skip"}
    whole = Tracker(no_mag, "s2s1s2", params)
    expected = whole.run(rec.t, z)
    first = Tracker(no_mag, "s2s1s2", params)
    head = first.run(rec.t[:300], z[:300])
    state = first.get_state()
    assert state["fruitless"] is not None
    tail = by_state(first).run(rec.t[300:], z[300:])
    for one, part, rest in zip(expected, head, tail, strict=True):
        assert np.array_equal(one, np.concatenate([part, rest]))


def test_a_state_before_the_first_sample_starts_afresh(model, recording):
    fresh = Tracker(model)
    state = fresh.get_state()
    assert state == {"samples_seen": 0, "filter": None, "fruitless": None,
                     "field_references": None, "field_reference_variances": None,
                     "field_candidates": None}
    resumed = Tracker(model)
    # A state saved before field references were carried has no such keys.
    resumed.set_state({k: v for k, v in state.items() if not k.startswith("field_")})
    expected = Tracker(model).run(recording.t, recording.z)
    for a, b in zip(expected, resumed.run(recording.t, recording.z), strict=True):
        assert np.array_equal(a, b)


def test_a_state_of_another_layout_is_refused(model, recording):
    tracker = Tracker(model)
    tracker.run(recording.t[:10], recording.z[:10])
    state = tracker.get_state()
    without_bias = Tracker(model, "s2s1s2", {"gyr_bias_walk": 0.0})
    with pytest.raises(ValueError, match="tracker state: dimension 21 for a tracker of "
                       "dimension 15"):
        without_bias.set_state(state)
    with pytest.raises(ValueError, match="no 'filter'"):
        without_bias.set_state({"samples_seen": 3})
    assert tracker.samples_seen == 10


def test_a_state_with_headings_needs_a_tracker_with_headings(model, recording):
    tracker = Tracker(model, "ukf", {"magnetometer": "heading"})
    tracker.run(recording.t[:50], recording.z[:50])
    state = tracker.get_state()
    assert len(state["field_references"]) == 2
    with pytest.raises(ValueError, match="reads them as vectors"):
        Tracker(model, "ukf").set_state(state)
    with pytest.raises(ValueError, match="no field references"):
        Tracker(model, "ukf", {"magnetometer": "heading"}).set_state(
            {**state, "field_references": None})


def test_a_heading_state_resumes_with_the_references_spread(model, recording):
    """Split and resumed, a heading tracker reports what one run does, its spread with the
    references' own; a state saved before their variances were kept counts each reference as
    measured by one reading, a wider spread of the same estimate."""
    settings = {"magnetometer": "heading"}
    whole = Tracker(model, "ukf", settings).run(recording.t, recording.z)
    first = Tracker(model, "ukf", settings)
    first.run(recording.t[:50], recording.z[:50])
    state = first.get_state()
    assert len(state["field_reference_variances"]) == 2
    assert all(v > 0 for v in state["field_reference_variances"])
    assert len(state["field_candidates"]) == 2
    resumed, older = Tracker(model, "ukf", settings), Tracker(model, "ukf", settings)
    resumed.set_state(state)
    older.set_state({k: v for k, v in state.items()
                     if k not in ("field_reference_variances", "field_candidates")})
    mean, std = resumed.run(recording.t[50:], recording.z[50:])[:2]
    assert np.array_equal(mean, whole[0][50:]) and np.array_equal(std, whole[1][50:])
    old_mean, old_std = older.run(recording.t[50:], recording.z[50:])[:2]
    assert np.array_equal(old_mean, mean)
    assert (old_std[:, :3] >= std[:, :3]).all() and (old_std[:, :3] > std[:, :3]).any()


def test_a_field_candidate_carries_over(model):
    """A field the forearm's refused readings gather on, 13 s of the 20 it takes to become the
    reference, is part of the state: split there, two runs equal one, the new field taken at
    the same sample."""
    rec, _ = limbtrack.simulate(model, "paper", duration=26.0, seed=5,
                                mag_disturbances=[("forearm", 2.0, 1e9, [0.5, -0.3, 0.4])])
    settings = {"magnetometer": "heading"}
    outputs = dict(rejected=True)
    whole = Tracker(model, "ukf", settings).run(rec.t, rec.z, **outputs)
    first = Tracker(model, "ukf", settings)
    head = first.run(rec.t[:1500], rec.z[:1500], **outputs)
    candidates = first.get_state()["field_candidates"]
    assert candidates[0] is None and candidates[1][2] > 10.0
    tail = by_state(first).run(rec.t[1500:], rec.z[1500:], **outputs)
    for one, part, rest in zip(whole, head, tail, strict=True):
        assert np.array_equal(one, np.concatenate([part, rest]))
    refused = whole[-1][:, 5]
    assert refused[300:2150].mean() > 0.95 and refused[2300:].mean() < 0.05
