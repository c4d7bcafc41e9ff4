"""Physically implausible channels are found before tracking, named, and left out (or,
strictly, refused), instead of giving tens of degrees of error without a word."""

import re
import warnings

import numpy as np
import pytest

import limbtrack
from limbtrack import Recording, RecordingError, load_model, save_recording
from limbtrack.cli import main
from limbtrack.tracking.checks import InputWarning, check_readings


@pytest.fixture(scope="module")
def model():
    return load_model("arm5")


@pytest.fixture(scope="module")
def simulated(model):
    return limbtrack.simulate(model, "paper", duration=20.0, seed=1)


def broken(recording, channel, change):
    z = recording.z.copy()
    first = recording.columns.index(f"{channel}_x")
    z[:, first : first + 3] = change(z[:, first : first + 3])
    return Recording(recording.t, z, recording.columns, "rec.csv", np.arange(len(z)) + 2)


def error_deg(estimate, truth):
    d = np.angle(np.exp(1j * (estimate.q - truth.q)))[estimate.t > 5]
    return float(np.degrees(np.sqrt((d**2).mean(axis=0))).mean())


CASES = {
    "zero accelerometer": ("forearm_acc", lambda b: 0 * b, "reads zero on every sample"),
    "zero magnetometer": ("upperarm_mag", lambda b: 0 * b, "reads zero on every sample"),
    "accelerometer in g": ("upperarm_acc", lambda b: b / 9.81, "has a norm of 1 (median)"),
    "stuck gyroscope": ("forearm_gyr", lambda b: 0 * b + 0.3, "reads the same value"),
}


@pytest.mark.parametrize("case", CASES)
def test_an_implausible_channel_is_named_and_left_out(model, simulated, case):
    channel, change, problem = CASES[case]
    recording, truth = simulated
    bad = broken(recording, channel, change)
    with pytest.warns(InputWarning) as caught:
        estimate = limbtrack.track(model, bad)
    messages = [str(w.message) for w in caught if w.category is InputWarning]
    assert len(messages) == 1
    assert messages[0].startswith(f"rec.csv: {channel} {problem}")
    assert "the channel is left out of the tracking" in messages[0]
    assert error_deg(estimate, truth) < 2.0
    with pytest.raises(RecordingError, match=re.escape(f"{channel} {problem}")):
        limbtrack.track(model, bad, strict=True)


@pytest.mark.parametrize("factor, said", [
    (1 / 9.80665, "(readings in g? gravity reads 1 in it)"),
    (100.0, "(readings in cm/s^2? gravity reads 981 in it)"),
    (1000.0, "(readings in mm/s^2? gravity reads 9.81e+03 in it)"),
    (9.80665, "(readings in m/s^2 read as g? gravity reads 96.2 in it)"),
    (38.8, "has a norm of 382 (median), not near the model's gravity 9.81, on 100% of the "
     "samples (no unit explains the norm: gravity reads 1 in g, 981 in cm/s^2, 9.81e+03 in "
     "mm/s^2, 96.2 in m/s^2 read as g; a miscalibrated or broken sensor?)"),
    (0.05, "(no unit explains the norm: "),
])
def test_an_accelerometer_s_unit_is_named_only_where_gravity_reads_its_norm_in_it(
    model, simulated, factor, said
):
    recording, _ = simulated
    findings = check_readings(model, broken(recording, "upperarm_acc", lambda b: factor * b))
    assert [f.channel for f in findings] == ["upperarm_acc"]
    assert said in findings[0].problem, findings[0].problem


def test_a_clipped_gyroscope_is_found_and_its_clipped_samples_left_out(model):
    recording, truth = limbtrack.simulate(model, "paper", duration=20.0, seed=1, gamma=3.0)
    limit = 0.8 * np.abs(recording.column("forearm_gyr_z")).max()
    bad = broken(recording, "forearm_gyr", lambda b: np.clip(b, -limit, limit))
    findings = check_readings(model, bad)
    assert [f.channel for f in findings] == ["forearm_gyr"]
    assert f"z at +-{limit:g}" in findings[0].problem and "clipped" in findings[0].problem
    assert "from line" in findings[0].problem
    first = bad.columns.index("forearm_gyr_x")
    clipped = (np.abs(bad.z[:, first : first + 3]) == limit).any(axis=1)
    assert (findings[0].rows(bad.z[:, first : first + 3]) == clipped).all()
    assert findings[0].samples == clipped.sum()
    with pytest.warns(InputWarning, match=f"those {clipped.sum()} samples are left out"):
        estimate = limbtrack.track(model, bad)
    assert error_deg(estimate, truth) < 1.0


@pytest.mark.parametrize("scenario, options", [
    ("paper", {}), ("functional", {}), ("random", {"bandwidth": 1.0}),
    ("static", {"gyr_noise": 0.0, "acc_noise": 0.0, "mag_noise": 0.0}),
    ("paper", {"gyr_noise": 0.0, "acc_noise": 0.0, "mag_noise": 0.0, "gamma": 2.0}),
])
def test_plausible_recordings_pass_without_a_word(model, scenario, options):
    recording, _ = limbtrack.simulate(model, scenario, duration=20.0, seed=2, **options)
    assert check_readings(model, recording) == []


def test_the_command_line_warns_or_with_strict_fails(model, simulated, tmp_path, capsys):
    path = tmp_path / "rec.csv"
    save_recording(path, broken(simulated[0], "forearm_acc", lambda b: 0 * b))
    out = tmp_path / "est.csv"
    assert main(["track", str(path), "-o", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"limbtrack: warning: {path}: forearm_acc reads zero on every sample" in err
    assert main(["track", str(path), "--strict", "-o", str(tmp_path / "strict.csv")]) == 2
    assert "limbtrack: error: " in capsys.readouterr().err
    assert not (tmp_path / "strict.csv").exists()


def test_checks_can_be_turned_off(model, simulated):
    bad = broken(simulated[0], "forearm_acc", lambda b: 0 * b)
    with warnings.catch_warnings():
        warnings.simplefilter("error", InputWarning)
        limbtrack.track(model, bad, check=False)
