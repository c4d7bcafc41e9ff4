"""The default gate on the magnetometers, on an arm whose sensors sit in fields of their own:
what it keeps off the elbow against reading every magnetometer as a vector, and that it costs
nothing on a clean recording. It does not yet make the magnetometers harmless on arm5: there
the elbow stays 0.5-7 degrees off where leaving the magnetometers out gives 0.1
(docs/results.md, "Magnetometers in fields of their own: the default gate")."""

import math
import warnings

import numpy as np
import pytest

import limbtrack
from limbtrack.body.spec import without_channel
from limbtrack.tracking.pipeline import _usual_refusals

ARM5 = limbtrack.load_model("arm5")
ESTIMATORS = ("ukf", "s2s1", "s2s1s2")


def field(heading_deg: float, dip_deg: float, strength: float = 1.0) -> list[float]:
    """A field in arm5's base frame (x down) of that heading and dip."""
    h, d = math.radians(heading_deg), math.radians(dip_deg)
    return [strength * math.sin(d), strength * math.cos(d) * math.cos(h),
            strength * math.cos(d) * math.sin(h)]


def rmse(model, recording, truth, estimator, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        estimate = limbtrack.track(model, recording, estimator, params)
    return limbtrack.evaluate(estimate, truth, skip=3.0).rmse_deg


@pytest.mark.parametrize("estimator", ESTIMATORS)
@pytest.mark.parametrize("fields", [
    # Each sensor in a field of its own, 30 degrees apart in heading, dips 5 degrees apart.
    [field(-15.0, 62.0), field(15.0, 67.0)],
    # Iron near the forearm: its field 45 degrees off, steeper and stronger.
    [field(0.0, 65.0), field(45.0, 55.0, 1.3)],
], ids=["own fields", "iron"])
def test_the_default_gate_keeps_fields_of_their_own_off_the_elbow(estimator, fields):
    recording, truth = limbtrack.simulate(ARM5, "random", duration=20.0, seed=5,
                                          sensor_fields=fields)
    default = rmse(ARM5, recording, truth, estimator)
    ungated = rmse(ARM5, recording, truth, estimator, gate_modalities=[])
    elbow = slice(3, 5)
    assert default[elbow].max() < 0.6 * ungated[elbow].max(), (default, ungated)


def test_the_default_gate_tests_the_magnetometers_alone():
    assert limbtrack.Tracker(ARM5, "ukf").gate_probability == 0.999
    assert limbtrack.Tracker(ARM5, "ukf", {"gate_modalities": []}).gate_probability is None
    assert limbtrack.Tracker(without_channel(ARM5, "mag"), "ukf").gate_probability is None
    assert limbtrack.Tracker(ARM5, "ukf", {"gate": 0.9999}).gate_probability == 0.9999
    # A start not fitted to the readings may be off for longer than the warm-up.
    assert limbtrack.Tracker(ARM5, "ukf", {"init": "zero"}).gate_probability is None
    assert limbtrack.Tracker(ARM5, "ukf", {"init": "zero", "gate_modalities": ["mag"]}
                             ).gate_probability == 0.999


def test_on_a_clean_recording_the_default_gate_costs_nothing():
    recording, truth = limbtrack.simulate(ARM5, "paper", duration=20.0, seed=3)
    for estimator in ESTIMATORS:
        default = rmse(ARM5, recording, truth, estimator)
        ungated = rmse(ARM5, recording, truth, estimator, gate_modalities=[])
        assert np.all(default <= 1.05 * ungated), (estimator, default, ungated)


@pytest.mark.parametrize("samples, rate", [(400, 1e-3), (800, 1e-3), (10, 0.1),
                                           (360_000, 1e-3), (8_640_000, 1e-3)])
def test_usual_refusals_are_the_binomial_tail(samples, rate):
    """The summary line names a channel past the refusals consistent readings reach with
    probability 1e-3: the binomial's tail, against scipy's, up to a day at 100 Hz."""
    binom = pytest.importorskip("scipy.stats").binom
    k = _usual_refusals(samples, rate)
    assert binom.sf(k, samples, rate) < 1e-3 <= binom.sf(k - 1, samples, rate)
