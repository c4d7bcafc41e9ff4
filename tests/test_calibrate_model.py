"""Sensor rotations calibrated from a recording's own motion, through the hinges between
sensors (limbtrack.calibration.model), against simulated recordings of known mountings."""

import math
from pathlib import Path

import numpy as np
import pytest

import limbtrack
from limbtrack.body.orientation import joint_axis, quat_to_matrix
from limbtrack.calibration.model import calibrate_model
from limbtrack.calibration.mounting import _frame_up
from limbtrack.cli import main

CHAIN9 = Path(__file__).parents[1] / "benchmarks" / "models" / "chain9.toml"


@pytest.fixture(scope="module")
def chain9():
    return limbtrack.load_model(CHAIN9)


@pytest.fixture(scope="module")
def off_by_10(chain9):
    return limbtrack.simulate(chain9, "random", duration=60.0, rate_hz=40.0, seed=1,
                              mounting_error=[math.radians(10), 0.0])


def test_each_hinge_axis_is_within_3_std_of_the_truth(chain9, off_by_10):
    rec, truth = off_by_10
    calibration = calibrate_model(chain9, rec)
    zero = np.zeros(chain9.n_joints)
    assert [f.joint for f in calibration.axes] == ["h1", "h2", "h3"]
    for fit in calibration.axes:
        assert fit.used
        for sensor, seen in ((fit.proximal, fit.axis_proximal), (fit.distal, fit.axis_distal)):
            turned = quat_to_matrix(truth.mountings[sensor][1])
            true = turned.T @ joint_axis(chain9, fit.joint, sensor, zero)
            error = math.degrees(math.acos(min(1.0, abs(float(true @ seen)))))
            assert error <= 3 * fit.std_deg, (fit.joint, sensor, error, fit.std_deg)


def test_a_sensor_between_two_hinges_is_turned_back_whole(chain9, off_by_10):
    rec, truth = off_by_10
    calibration = calibrate_model(chain9, rec)
    changes = {c.sensor: c for c in calibration.changes}
    for sensor in ("fore", "wrist"):
        assert changes[sensor].open == ""
        got = quat_to_matrix(calibration.model.mountings[sensor][1])
        true = quat_to_matrix(truth.mountings[sensor][1])
        error = math.degrees(math.acos(min(1.0, (np.trace(got @ true.T) - 1) / 2)))
        assert error <= 3 * changes[sensor].std_deg, (sensor, error, changes[sensor].std_deg)
    # One hinge leaves the turn about its axis open; the root has no hinge to a sensor.
    assert changes["upper"].open == "the turn about the axis of h1"
    assert changes["root"].std_deg is None and changes["root"].open.startswith("kept")
    assert calibration.model.mountings["root"] == chain9.mountings["root"]


def test_the_twist_between_two_calibrated_sensors_is_tracked_well(chain9, off_by_10):
    rec, truth = off_by_10
    calibrated = calibrate_model(chain9, rec).model
    h2 = list(chain9.joint_names).index("h2")
    rmse = [limbtrack.evaluate(limbtrack.track(m, rec, "ukf", {}), truth, skip=5.0).rmse_deg[h2]
            for m in (chain9, calibrated)]
    assert rmse[1] < 1.0 < rmse[0]


def test_a_still_recording_changes_nothing_and_says_so(chain9):
    rec, _ = limbtrack.simulate(chain9, "static", duration=10.0, rate_hz=40.0, seed=2)
    calibration = calibrate_model(chain9, rec)
    assert not any(f.used for f in calibration.axes)
    for change in calibration.changes:
        assert change.open.startswith("kept"), change
    assert calibration.model.mountings == chain9.mountings


def test_the_command_writes_a_model_that_loads_and_tracks(tmp_path, chain9, off_by_10, capsys):
    rec, _ = off_by_10
    path = tmp_path / "rec.csv"
    limbtrack.save_recording(path, rec)
    out = tmp_path / "calibrated.toml"
    assert main(["calibrate", "model", str(path), "--model", str(CHAIN9), "-o", str(out)]) == 0
    table = capsys.readouterr().err
    assert "wrist" in table and "the turn about the axis of h3" in table
    calibrated = limbtrack.load_model(out)
    assert calibrated.joint_names == chain9.joint_names
    assert calibrated.mountings["wrist"] != chain9.mountings["wrist"]
    assert main(["track", str(path), "--model", str(out), "-o", str(tmp_path / "est.csv")]) == 0


def test_track_calibrates_first_and_keeps_the_model(tmp_path, chain9, off_by_10, capsys):
    rec, truth = off_by_10
    path = tmp_path / "rec.csv"
    limbtrack.save_recording(path, rec)
    est, out = tmp_path / "est.csv", tmp_path / "calibrated.toml"
    assert main(["track", str(path), "--model", str(CHAIN9), "--calibrate",
                 "--write-model", str(out), "-o", str(est)]) == 0
    assert "left open" in capsys.readouterr().err
    calibrated = limbtrack.load_model(out)
    assert calibrated.mountings["fore"] != chain9.mountings["fore"]
    h2 = list(chain9.joint_names).index("h2")
    estimate = limbtrack.load_estimate(est, chain9)
    assert limbtrack.evaluate(estimate, truth, skip=5.0).rmse_deg[h2] < 1.0


def test_write_model_without_calibrate_is_a_usage_error(tmp_path, capsys):
    assert main(["track", "rec.csv", "--write-model", str(tmp_path / "m.toml")]) == 2
    assert "--calibrate" in capsys.readouterr().err


@pytest.fixture(scope="module")
def arm5_off_by_10():
    arm5 = limbtrack.load_model("arm5")
    return (arm5, *limbtrack.simulate(arm5, "random", duration=40.0, seed=1,
                                      mounting_error=[math.radians(10), 0.0]))


def _open_axis(change):
    (text,) = [p for p in change.open.split("the turn about ")[1:]]
    return np.array([float(v) for v in text.strip(" [],").split(",")])


@pytest.mark.parametrize("algorithm", ["ukf", "s2s1", "s2s1s2"])
def test_em_finds_what_the_motion_shows_within_3_std(arm5_off_by_10, algorithm):
    # arm5 has no hinge between two sensors' segments: EM over the smoothed motion. What
    # the gyroscopes show of each sensor is where the next or last joint's axis lies in its
    # frame; the turn about it (the upper arm's about the elbow, the forearm's about the
    # pronation axis) is open, kept from the model and named.
    arm5, rec, truth = arm5_off_by_10
    calibration = calibrate_model(arm5, rec, algorithm)
    for change in calibration.changes:
        assert change.std_deg is not None and change.std_deg < 5.0, change
        axis = _open_axis(change)
        axis /= np.linalg.norm(axis)
        got = quat_to_matrix(calibration.model.mountings[change.sensor][1])
        true = quat_to_matrix(truth.mountings[change.sensor][1])
        seen = true.T @ (got @ axis)
        error = math.degrees(math.acos(min(1.0, abs(float(seen @ axis)))))
        assert error <= 3 * change.std_deg, (algorithm, change.sensor, error, change.std_deg)
    q = limbtrack.evaluate(limbtrack.track(calibration.model, rec, algorithm), truth, skip=5.0)
    nominal = limbtrack.evaluate(limbtrack.track(arm5, rec, algorithm), truth, skip=5.0)
    # The shoulder's elevation and rotation come back; the open turns stay as joint zeros.
    assert q.rmse_deg[1] < 0.5 < nominal.rmse_deg[1]
    assert q.rmse_deg[2] < 0.5 < nominal.rmse_deg[2]


def test_single_joint_movements_show_nothing_and_a_held_pose_sets_the_tilt():
    arm5 = limbtrack.load_model("arm5")
    rec, truth = limbtrack.simulate(arm5, "functional", duration=30.0, seed=1,
                                    mounting_error=[math.radians(10), 0.0])
    alone = calibrate_model(arm5, rec, "ukf")
    assert all(c.open.startswith("kept") for c in alone.changes)
    assert alone.model.mountings == arm5.mountings
    # Still for the first second at the relaxed posture: gravity sets each sensor's tilt,
    # the turn about the vertical stays open.
    posed = calibrate_model(arm5, rec, "ukf", pose=(truth.q[0], rec.t < 0.9))
    for change in posed.changes:
        assert change.open.startswith("the turn about")
        got = quat_to_matrix(posed.model.mountings[change.sensor][1])
        true = quat_to_matrix(truth.mountings[change.sensor][1])
        up = _frame_up(arm5, change.sensor, truth.q[0])
        tilt = math.degrees(math.acos(min(1.0, float((got.T @ up) @ (true.T @ up)))))
        assert tilt < 0.5, (change.sensor, tilt)


def test_the_written_model_keeps_its_keys_and_says_each_std(tmp_path, chain9, off_by_10):
    import tomllib

    rec, _ = off_by_10
    out = tmp_path / "calibrated.toml"
    from limbtrack.calibration.model import calibrate_recording

    calibrated = calibrate_recording(chain9, chain9, rec, str(out))
    written = tomllib.loads(out.read_text())
    nominal = tomllib.loads(chain9.to_toml())
    assert {k for k in written if k != "sensor"} == {k for k in nominal if k != "sensor"}
    stds = {s["name"]: s.get("rotation_std_deg") for s in written["sensor"]}
    assert stds["root"] is None  # kept: the motion does not show it
    assert 0 < stds["fore"] < 1.0
    # A model with the key loads, and putting another rotation in drops the std.
    assert limbtrack.load_model(out).mountings == calibrated.mountings
    moved = calibrated.with_mountings(chain9.mountings)
    assert all("rotation_std_deg" not in s for s in tomllib.loads(moved.to_toml())["sensor"])


def test_sensors_turned_in_one_smoothing_share_no_neighbour():
    from limbtrack.calibration.model import _colours, _neighbours

    full = limbtrack.load_model("full-body")
    sensors = list(full.sensor_names)
    neighbours = _neighbours(full, sensors)
    assert sorted(sensors[i] for i in neighbours[sensors.index("lshank")]) == ["lfoot", "lthigh"]
    colours = _colours(neighbours)
    for k, near in enumerate(neighbours):
        seen = [colours[k], *(colours[m] for m in near)]
        assert len(seen) == len(set(seen)), sensors[k]
    assert max(colours) + 1 == 5


def test_a_rotation_put_in_by_hand_drops_the_calibrated_std(tmp_path, chain9, off_by_10):
    from limbtrack.body.spec import model_spec, with_sensor_rotation
    from limbtrack.calibration.model import calibrate_recording

    calibrated = calibrate_recording(chain9, chain9, off_by_10[0])
    assert model_spec(calibrated)["sensor"][2].get("rotation_std_deg") is not None
    turned = with_sensor_rotation(calibrated, "fore", [1.0, 0.0, 0.0, 0.0])
    assert "rotation_std_deg" not in model_spec(turned)["sensor"][2]


def test_a_held_pose_signs_a_hinge_by_the_side_of_its_range_it_bends_into(chain9):
    from limbtrack.body.spec import model_spec
    from limbtrack.calibration.model import _flexes_into_range

    # functional motion starts still at q = 0 and bends each joint one way: h1 (range -10 to
    # 150 deg) into its range, h2 (-90 to 90) as far into it either way.
    rec, _ = limbtrack.simulate(chain9, "functional", duration=60.0, rate_hz=40.0, seed=1)
    pose = (np.zeros(chain9.n_joints), rec.t < 0.9)
    joints = {j["name"]: j for j in model_spec(chain9)["joint"]}
    zero = np.zeros(chain9.n_joints)
    for joint, proximal, distal, tells in (("h1", "upper", "fore", True),
                                           ("h2", "fore", "wrist", False)):
        ja, jb = (quat_to_matrix(chain9.mountings[s][1]).T @ joint_axis(chain9, joint, s, zero)
                  for s in (proximal, distal))
        assert _flexes_into_range(rec, joints[joint], proximal, distal, ja, jb, pose, 0.0)
        flipped = _flexes_into_range(rec, joints[joint], proximal, distal, -ja, -jb, pose, 0.0)
        assert flipped is not tells, joint


def test_em_goes_on_with_plain_steps_where_an_extrapolation_diverges():
    from limbtrack._core import TrackingError
    from limbtrack.calibration.model import _squarem

    # A contraction towards 1 whose smoothing "diverges" at every point EM itself did not
    # reach: each round's extrapolated step fails, and the plain steps carry on.
    reached = {np.zeros(1).tobytes()}

    def step(theta: np.ndarray) -> np.ndarray:
        if theta.tobytes() not in reached:
            raise TrackingError("the estimate diverged")
        out = 1.0 + 0.5 * (theta - 1.0)
        reached.add(out.tobytes())
        return out

    theta = _squarem(step, np.zeros(1))
    assert abs(float(theta[0]) - 1.0) < 1e-3
