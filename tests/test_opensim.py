"""OpenSim's files, read by OpenSim itself: the joint angles of a .mot in degrees under the
model's coordinate names, the sensors' orientations of a .sto against forward kinematics
computed here with scipy, and a .sto tracked by OpenSense's IMU inverse kinematics."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from limbtrack import Estimate, Model, simulate
from limbtrack.body.spec import model_from_spec, model_spec
from limbtrack.cli import main
from limbtrack.io.recording import save_estimate

#: Why the tests that need OpenSim are skipped without it.
opensim = pytest.importorskip(
    "opensim", reason="opensim (pip install 'limbtrack[opensim]') reads the files under test"
)

# OpenSim would log every step into opensim.log in the working directory.
opensim.Logger.removeFileSink()
opensim.Logger.setLevelString("warn")

#: arm5's base (x down, y forward, z right) in OpenSim's ground (x forward, y up, z right):
#: ``sensor_to_opensim_rotations``, space-fixed X, Y, Z angles, as docs/opensim.md gives them.
BASE_TO_OPENSIM = (0.0, 0.0, -math.pi / 2)


@pytest.fixture(scope="module")
def model():
    """arm5 with OpenSim coordinate names on two joints and a forearm sensor mounted turned."""
    spec = model_spec(Model.builtin("arm5"))
    spec["joint"][0]["opensim_coordinate"] = "shoulder_flex_r"
    spec["joint"][3]["opensim_coordinate"] = "arm_flex_r"
    spec["sensor"][1]["rotation"] = Rotation.from_euler("xyz", [20, -35, 50], degrees=True).as_quat(
        scalar_first=True).tolist()
    return model_from_spec(spec)


@pytest.fixture(scope="module")
def estimate(model):
    _, truth = simulate(model, "random", duration=2.0, seed=2)
    # An estimate's standard deviations do not reach either file.
    return Estimate(truth.t, truth.mean, np.full_like(truth.mean, 0.01), truth.columns)


def test_mot_holds_the_joint_angles_in_degrees_under_the_coordinates(tmp_path, model, estimate):
    path = str(tmp_path / "est.mot")
    save_estimate(path, estimate, model=model)
    table = opensim.TimeSeriesTable(path)
    assert model.opensim_coordinates == ["shoulder_flex_r", "q2", "q3", "arm_flex_r", "q5"]
    assert list(table.getColumnLabels()) == model.opensim_coordinates
    assert table.getTableMetaDataAsString("inDegrees") == "yes"
    # Every number is written as the shortest text of its double: nothing is rounded.
    np.testing.assert_array_equal(np.array(table.getIndependentColumn()), estimate.t)
    np.testing.assert_array_equal(table.getMatrix().to_numpy(), np.degrees(estimate.q))
    # The older reader, which OpenSim's GUI and analyses use.
    storage = opensim.Storage(path)
    assert storage.isInDegrees() and storage.getSize() == len(estimate)


def _fk_orientation(spec, q, sensor):
    """base_from_sensor of ``sensor`` at joint angles ``q`` (n,), by standard DH
    (Rz(q + offset) then Rx(alpha) for each joint) and the mounting, with scipy."""
    frames = {"base": Rotation.identity()}
    previous = "base"
    for k, joint in enumerate(spec["joint"]):
        link = Rotation.from_euler(
            "ZX", [q[k] + math.radians(joint.get("offset_deg", 0.0)),
                   math.radians(joint.get("alpha_deg", 0.0))])
        frames[joint["name"]] = frames[joint.get("parent", previous)] * link
        previous = joint["name"]
    entry = next(s for s in spec["sensor"] if s["name"] == sensor)
    mounting = Rotation.from_quat(entry.get("rotation", [1, 0, 0, 0]), scalar_first=True)
    return frames[entry["frame"]] * mounting


def _read_quaternions(path, rows):
    table = opensim.TimeSeriesTableQuaternion(path)
    columns = list(table.getColumnLabels())
    values = np.array([
        [[table.getRowAtIndex(i).getElt(0, k).get(j) for j in range(4)]
         for k in range(len(columns))]
        for i in rows
    ])
    return table, columns, values


def test_sto_holds_each_sensors_orientation_in_the_base_frame(tmp_path, model, estimate):
    path = str(tmp_path / "est.sto")
    save_estimate(path, estimate, model=model)
    rows = range(0, len(estimate), 17)
    table, columns, values = _read_quaternions(path, rows)
    assert columns == ["upperarm_imu", "forearm_imu"]
    # OpenSim reads the type from the header's DataType, and refuses the file as numbers.
    with pytest.raises(RuntimeError, match="Type mismatch"):
        opensim.TimeSeriesTable(path)
    assert float(table.getTableMetaDataAsString("DataRate")) == pytest.approx(100.0)
    np.testing.assert_array_equal(np.array(table.getIndependentColumn()), estimate.t)
    spec = model_spec(model)
    for k, sensor in enumerate(model.sensor_names):
        for row, i in enumerate(rows):
            expected = _fk_orientation(spec, estimate.q[i], sensor).as_quat(scalar_first=True)
            # q and -q are one rotation.
            assert abs(np.dot(values[row, k], expected)) == pytest.approx(1.0, abs=1e-12)
            assert np.linalg.norm(values[row, k]) == pytest.approx(1.0, abs=1e-12)


def test_opensense_tracks_a_model_with_the_sto(tmp_path, model, estimate):
    """OpenSense's IMU inverse kinematics reads the .sto, finds the model's frames by the
    columns' names and turns each segment to the orientation in the file, in OpenSim's ground
    by the documented sensor_to_opensim_rotations."""
    path = str(tmp_path / "est.sto")
    save_estimate(path, estimate, model=model)
    osim_model = opensim.Model()
    for sensor in model.sensor_names:
        body = opensim.Body(sensor, 1.0, opensim.Vec3(0), opensim.Inertia(0.1, 0.1, 0.1))
        osim_model.addBody(body)
        osim_model.addJoint(opensim.BallJoint(f"{sensor}_joint", osim_model.getGround(), body))
        body.addComponent(opensim.PhysicalOffsetFrame(f"{sensor}_imu", body, opensim.Transform()))
    osim_model.finalizeConnections()
    osim_model.printToXML(str(tmp_path / "bodies.osim"))
    tool = opensim.IMUInverseKinematicsTool()
    tool.set_model_file(str(tmp_path / "bodies.osim"))
    tool.set_orientations_file(path)
    tool.set_sensor_to_opensim_rotations(opensim.Vec3(*BASE_TO_OPENSIM))
    tool.set_results_directory(str(tmp_path / "ik"))
    tool.set_time_range(0, 0.0)
    tool.set_time_range(1, 0.3)
    tool.run(False)

    solved = opensim.TimeSeriesTable(str(tmp_path / "ik" / "ik_est.mot"))
    tracked = opensim.Model(str(tmp_path / "bodies.osim"))
    state = tracked.initSystem()
    coordinates = tracked.getCoordinateSet()
    labels = list(solved.getColumnLabels())
    ground_from_base = Rotation.from_euler("XYZ", BASE_TO_OPENSIM).as_matrix()
    spec = model_spec(model)
    assert solved.getNumRows() == 31
    for i in range(solved.getNumRows()):
        row = solved.getRowAtIndex(i).to_numpy()
        for k, label in enumerate(labels):
            coordinates.get(label).setValue(state, math.radians(row[k]), False)
        tracked.realizePosition(state)
        for sensor in model.sensor_names:
            r = tracked.getComponent(f"/bodyset/{sensor}/{sensor}_imu").getTransformInGround(
                state).R()
            reached = np.array([[r.get(a, b) for b in range(3)] for a in range(3)])
            wanted = ground_from_base @ _fk_orientation(spec, estimate.q[i], sensor).as_matrix()
            assert np.abs(reached - wanted).max() < 1e-3


def test_truths_and_the_command_line_write_them_by_extension(tmp_path, model):
    rec, mot, sto = (str(tmp_path / name) for name in ("rec.csv", "truth.mot", "est.sto"))
    model_file = tmp_path / "model.toml"
    model_file.write_text(model.to_toml())
    assert main(["simulate", "--model", str(model_file), "--duration", "1", "-o", rec,
                 "--truth", mot]) == 0
    table = opensim.TimeSeriesTable(mot)
    assert list(table.getColumnLabels())[3] == "arm_flex_r" and table.getNumRows() == 100
    assert main(["track", rec, "--model", str(model_file), "-o", sto]) == 0
    assert opensim.TimeSeriesTableQuaternion(sto).getNumRows() == 100
    # A batch's workers write each estimate with the model too.
    assert main(["track", rec, "--model", str(model_file), "--suffix", ".mot", "--jobs", "1"]) == 0
    assert list(opensim.TimeSeriesTable(str(tmp_path / "rec.mot")).getColumnLabels())[0] == (
        "shoulder_flex_r")
