"""Sensors simulated off their model mounting, and the true model written beside them."""

import math
import tomllib

import numpy as np
import pytest

from limbtrack import Model, evaluate, load_model, load_recording, load_truth, simulate, track
from limbtrack.cli import main


def turn_angle(a, b):
    """Angle [rad] between two unit quaternions [w, x, y, z]."""
    return 2 * math.acos(min(1.0, abs(float(np.dot(a, b)))))


@pytest.fixture(scope="module")
def arm5():
    return Model.builtin("arm5")


def test_each_sensor_is_turned_and_moved_by_the_asked_error(arm5):
    angle, offset = math.radians(10), 0.02
    _, truth = simulate(arm5, "functional", duration=2.0, seed=4,
                        mounting_error=[angle, offset])
    assert list(truth.mountings) == list(arm5.sensor_names)
    for sensor, (position, rotation) in truth.mountings.items():
        nominal_position, nominal_rotation = arm5.mountings[sensor]
        assert turn_angle(rotation, nominal_rotation) == pytest.approx(angle, abs=1e-9)
        moved = np.subtract(position, nominal_position)
        assert np.linalg.norm(moved) == pytest.approx(offset, abs=1e-12)


def test_the_readings_are_those_of_the_true_model(arm5):
    rec, truth = simulate(arm5, "random", duration=3.0, seed=2,
                          mounting_error=[math.radians(20), 0.02])
    exact = arm5.with_mountings(truth.mountings)
    same, exact_truth = simulate(exact, "random", duration=3.0, seed=2)
    np.testing.assert_array_equal(rec.z, same.z)
    np.testing.assert_array_equal(truth.mean, exact_truth.mean)
    nominal, nominal_truth = simulate(arm5, "random", duration=3.0, seed=2)
    assert not np.array_equal(rec.z, nominal.z)
    assert nominal_truth.mountings is None
    # Written against the nominal model: the same columns, the same motion.
    assert rec.columns == nominal.columns
    np.testing.assert_array_equal(truth.mean, nominal_truth.mean)


def test_the_true_model_changes_only_the_mountings(arm5):
    _, truth = simulate(arm5, "static", duration=0.1, mounting_error=[0.3, 0.01])
    text = arm5.with_mountings(truth.mountings).to_toml()
    back = Model.from_toml(text)
    assert back.mountings == truth.mountings
    ours, theirs = tomllib.loads(text), tomllib.loads(arm5.to_toml())
    for sensor in (*ours["sensor"], *theirs["sensor"]):
        del sensor["position"]
        sensor.pop("rotation", None)
    assert ours == theirs


def test_with_mountings_refuses_what_names_no_sensor_or_no_mounting(arm5):
    with pytest.raises(ValueError, match="no sensor 'wrist'"):
        arm5.with_mountings({"wrist": ([0, 0, 0], [1, 0, 0, 0])})
    with pytest.raises(ValueError, match="mounting of sensor 'forearm'"):
        arm5.with_mountings({"forearm": ([0, 0, 0], [1, 0, 0])})
    with pytest.raises(ValueError, match="rotation quaternion is zero"):
        arm5.with_mountings({"forearm": ([0, 0, 0], [0, 0, 0, 0])})


@pytest.mark.parametrize("value, fragment", [
    ([-0.1, 0.02], "angle"), ([math.pi + 0.01, 0.02], "angle"), ([0.1, -0.02], "offset"),
    ([0.1], "two numbers"), ([0.1, 0.02, 0.0], "two numbers"), ("big", "two numbers"),
])
def test_a_bad_mounting_error_is_refused_by_name(arm5, value, fragment):
    with pytest.raises(ValueError, match="mounting_error") as error:
        simulate(arm5, "static", duration=0.1, mounting_error=value)
    assert fragment in str(error.value)


def test_the_command_line_writes_the_true_model_that_tracks_the_recording(tmp_path):
    rec, truth, exact = tmp_path / "rec.csv", tmp_path / "truth.csv", tmp_path / "true.toml"
    assert main(["simulate", "--scenario", "random", "--duration", "20", "--seed", "3",
                 "--mounting-error", "20,0.02", "-o", str(rec), "--truth", str(truth),
                 "--true-model", str(exact)]) == 0
    nominal, true_model = Model.builtin("arm5"), load_model(exact)
    assert true_model.mountings != nominal.mountings
    recording, reference = load_recording(rec, nominal), load_truth(truth)
    rmse = {name: evaluate(track(model, recording, "ukf"), reference, skip=2.0).rmse_deg.mean()
            for name, model in (("nominal", nominal), ("true", true_model))}
    assert rmse["true"] < 1.0 < rmse["nominal"] and rmse["true"] < 0.25 * rmse["nominal"], rmse


@pytest.mark.parametrize("value", ["-5,0.02", "181,0.02", "5", "5,0.02,1", "5,-0.1"])
def test_the_command_line_refuses_a_bad_mounting_error(tmp_path, capsys, value):
    assert main(["simulate", "--duration", "1", f"--mounting-error={value}",
                 "-o", str(tmp_path / "rec.csv")]) == 2
    assert "--mounting-error" in capsys.readouterr().err
    assert not (tmp_path / "rec.csv").exists()


def test_a_true_model_needs_a_mounting_error(tmp_path, capsys):
    assert main(["simulate", "--duration", "1", "--true-model", str(tmp_path / "m.toml"),
                 "-o", str(tmp_path / "rec.csv")]) == 2
    assert "--true-model needs --mounting-error" in capsys.readouterr().err
    assert not (tmp_path / "m.toml").exists()
