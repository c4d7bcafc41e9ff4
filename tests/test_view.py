"""The 3D view: forward kinematics of positions against the core's measurement model, the
uncertainty carried to the IMUs, and ``limbtrack view`` read back by rerun's own loader."""

import os
import subprocess
import sys

import numpy as np
import pytest

from helpers import LIMBTRACK
from limbtrack import (
    load_estimate,
    load_model,
    load_truth,
    save_estimate,
    save_recording,
    save_truth,
    track,
)
from limbtrack.body.orientation import frame_poses, quat_to_matrix, sensor_pose
from limbtrack.experiment.simulation import simulate
from limbtrack.live.view import chain_geometry, entity_paths, position_covariance

MODEL = load_model("arm5")


def test_sensor_positions_move_as_the_core_measures_their_acceleration():
    """The accelerometer reading the core predicts is the sensor's acceleration less gravity,
    in its frame: the positions forward kinematics gives, differentiated twice, match it."""
    step = 1e-4
    t = np.arange(0.0, 2.0, step)
    q = np.stack([0.6 * np.sin(1.5 * t + k) + 0.2 * k for k in range(MODEL.n_joints)], axis=1)
    dq = np.gradient(q, step, axis=0)
    ddq = np.gradient(dq, step, axis=0)
    readings = MODEL.measure(q, dq, ddq)
    columns = list(MODEL.measurement_columns())
    gravity = np.array([9.81, 0.0, 0.0])
    for sensor in MODEL.sensor_names:
        position, orientation = sensor_pose(MODEL, q, sensor)
        acceleration = np.gradient(np.gradient(position, step, axis=0), step, axis=0)
        k = columns.index(f"{sensor}_acc_x")
        base_from_sensor = quat_to_matrix(orientation)
        specific_force = np.einsum("nij,nj->ni", base_from_sensor, readings[:, k : k + 3])
        np.testing.assert_allclose((specific_force + gravity)[10:-10], acceleration[10:-10],
                                   atol=1e-5)


def test_chain_runs_shoulder_elbow_wrist():
    """arm5 at zero: the upper arm (0.3 m) and the forearm (0.25 m) end to end."""
    geometry = chain_geometry(MODEL, np.zeros(1), np.zeros((1, MODEL.n_joints)))
    assert len(geometry.segments) == MODEL.n_joints
    lengths = [np.linalg.norm(geometry.points[0, a] - geometry.points[0, b])
               for a, b in geometry.segments]
    np.testing.assert_allclose(lengths, [0, 0, 0.3, 0, 0.25], atol=1e-12)
    elbow, wrist = frame_poses(MODEL, np.zeros((1, MODEL.n_joints)))["q3"][1][0], \
        geometry.points[0, -1]
    np.testing.assert_allclose(np.linalg.norm(wrist - elbow), 0.25, atol=1e-12)


def test_position_uncertainty_matches_sampled_joint_errors():
    """The first-order covariance of an IMU's position against the spread of positions of
    joint angles drawn with the given standard deviations."""
    rng = np.random.default_rng(3)
    q = np.array([[0.4, 0.3, -0.2, 1.0, 0.5]])
    std = np.array([[0.01, 0.02, 0.015, 0.01, 0.03]])
    covariance = position_covariance(MODEL, q, std)
    draws = q + std * rng.standard_normal((20000, MODEL.n_joints))
    for sensor in MODEL.sensor_names:
        sampled = np.cov(sensor_pose(MODEL, draws, sensor)[0].T)
        np.testing.assert_allclose(covariance[sensor][0], sampled, atol=0.03 * sampled.max())
    assert np.all(np.linalg.eigvalsh(covariance["forearm"][0]) > 0)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("view")
    recording, truth = simulate(MODEL, "paper", 3.0, 100.0, seed=7)
    save_recording(folder / "rec.csv", recording)
    save_truth(folder / "truth.csv", truth)
    save_estimate(folder / "est.csv", track(MODEL, recording))
    return folder


def _chunks(path):
    chunk = pytest.importorskip("rerun.chunk",
                                reason="the 3D view needs rerun-sdk (the 'view' extra)")
    rows, columns = {}, {}
    for c in chunk.RrdReader(path).stream():
        if c.is_static:
            continue
        rows[c.entity_path] = rows.get(c.entity_path, 0) + c.num_rows
        columns.setdefault(c.entity_path, []).append(c.to_record_batch())
    return rows, columns


def test_view_writes_a_recording_rerun_reads(files):
    pytest.importorskip("rerun", reason="the 3D view needs rerun-sdk (the 'view' extra)")
    out = files / "est.rrd"
    result = subprocess.run(
        [*LIMBTRACK, "view", files / "est.csv", "--truth", files / "truth.csv",
         "--recording", files / "rec.csv", "--save", out],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    rows, batches = _chunks(out)
    estimate = load_estimate(files / "est.csv", MODEL)
    truth = load_truth(files / "truth.csv", MODEL)
    expected = entity_paths(MODEL, truth=True, readings=True)
    assert sorted(rows) == sorted("/" + p for p in expected)
    for path in expected:
        frames = len(truth) if "/truth" in path else len(estimate)
        assert rows["/" + path] == frames, path
    # The IMU frames at each instant: forward kinematics of the estimate's angles.
    position, _ = sensor_pose(MODEL, estimate.q, "forearm")
    translations = np.array([
        row[0]  # one translation per instant, stored as float32
        for batch in batches["/world/base/estimate/forearm"]
        for name in batch.schema.names if name.endswith("translation")
        for row in batch.column(name).to_pylist()
    ])
    np.testing.assert_allclose(translations, position, atol=1e-6)


def test_view_figure_and_a_clear_error_without_a_display(files):
    pytest.importorskip("matplotlib")
    figure = files / "chain.png"
    result = subprocess.run(
        [*LIMBTRACK, "view", files / "est.csv", "--truth", files / "truth.csv", "--figure",
         figure, "--instants", "4"],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if sys.platform.startswith("linux"):
        pytest.importorskip("rerun")
        env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
        result = subprocess.run([*LIMBTRACK, "view", files / "est.csv"], capture_output=True,
                                text=True, timeout=300, env=env)
        assert result.returncode == 2
        assert "no display for the rerun viewer" in result.stderr
        assert "--save FILE.rrd" in result.stderr


def test_view_refuses_an_estimate_of_another_model(files):
    other = files / "other.toml"
    text = MODEL.to_toml().replace('name = "q5"', 'name = "wrist"')
    text = text.replace('frame = "q5"', 'frame = "wrist"')
    other.write_text(text)
    result = subprocess.run(
        [*LIMBTRACK, "view", files / "est.csv", "--model", other, "--save", files / "x.rrd"],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "wrist" in result.stderr
    assert not (files / "x.rrd").exists()


def test_view_takes_the_model_from_the_estimate_s_header(tmp_path):
    pytest.importorskip("matplotlib")
    from limbtrack import Estimate
    from limbtrack.cli import main

    _, truth = simulate(load_model("upper-body"), "random", duration=0.5)
    estimate = tmp_path / "est.csv"
    save_estimate(estimate, Estimate(truth.t, truth.mean, np.ones_like(truth.mean),
                                     truth.columns))
    figure = tmp_path / "chain.png"
    assert main(["view", str(estimate), "--figure", str(figure), "--instants", "2"]) == 0
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
