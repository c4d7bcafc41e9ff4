"""The ISB angles of arm5 against segment frames built here from the arm's landmarks (the
shoulder, elbow and wrist of tests/oracle.py's forward kinematics) and decomposed by scipy;
their standard deviations against sampling."""

import math

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

import oracle
from helpers import unit, wrap_deg
from limbtrack import Estimate, load_model, save_estimate, save_truth, simulate
from limbtrack.body.spec import model_from_spec, model_spec
from limbtrack.cli import main
from limbtrack.evaluation.clinical import ISB_ANGLES, clinical_angles, isb_angles, isb_chain
from limbtrack.io.recording import load_trajectory


def _segments(q):
    """ISB frames (axes as columns) of thorax, humerus and forearm at joint angles ``q``,
    from landmarks: Y from the distal joint centre to the proximal one, Z the elbow's
    flexion axis (turned with the forearm about its own axis by pronation), X = Y x Z."""
    shoulder = oracle.frame(q, 2)[:3, 3]
    elbow_pose, wrist_pose = oracle.frame(q, 3), oracle.frame(q, 5)
    elbow, wrist = elbow_pose[:3, 3], wrist_pose[:3, 3]
    up = unit(-oracle.GRAVITY)
    forward = np.array([0.0, 1.0, 0.0])
    thorax = np.column_stack([forward, up, np.cross(forward, up)])
    flexion_axis = elbow_pose[:3, 2]
    y_h = unit(shoulder - elbow)
    humerus = np.column_stack([np.cross(y_h, flexion_axis), y_h, flexion_axis])
    y_f = unit(elbow - wrist)
    # Joint 5 turns the forearm about its distal axis, -Y_f.
    z_f = Rotation.from_rotvec(-y_f * q[4]).apply(flexion_axis)
    forearm = np.column_stack([np.cross(y_f, z_f), y_f, z_f])
    return thorax, humerus, forearm, (shoulder, elbow)


def _expected(q):
    thorax, humerus, forearm, _ = _segments(q)
    a, b, c = Rotation.from_matrix(thorax.T @ humerus).as_euler("YXY", degrees=True)
    flexion, carrying, pronation = Rotation.from_matrix(humerus.T @ forearm).as_euler(
        "ZXY", degrees=True)
    # Ry(a) Rx(b) Ry(c) with b >= 0 is Ry(a - 180) Rx(-b) Ry(c + 180): elevation b >= 0.
    return np.array([wrap_deg(a - 180), b, wrap_deg(c + 180), flexion, pronation]), carrying


def _postures(count, seed):
    """Random postures within arm5's ranges, away from the elevations (0 and 180 deg) at
    which the plane and the axial rotation are not separable."""
    rng = np.random.default_rng(seed)
    low = np.radians([-90, -90, -100, -10, -120])
    high = np.radians([180, 180, 100, 160, 120])
    out = []
    while len(out) < count:
        q = rng.uniform(low, high)
        thorax, humerus, _, _ = _segments(q)
        if 0.1 < math.acos(np.clip(thorax[:, 1] @ humerus[:, 1], -1, 1)) < math.pi - 0.1:
            out.append(q)
    return np.array(out)


def test_isb_angles_match_scipy_on_landmark_frames(arm5):
    postures = _postures(200, seed=1)
    ours = np.degrees(isb_angles(arm5, postures))
    for q, row in zip(postures, ours, strict=True):
        expected, carrying = _expected(q)
        np.testing.assert_allclose(wrap_deg(row - expected), 0.0, atol=1e-8)
        # arm5's elbow is a hinge square to the forearm: no carrying angle.
        assert abs(carrying) < 1e-8


def test_elevation_is_the_angle_between_the_humerus_and_the_downward_vertical(arm5):
    postures = _postures(200, seed=2)
    elevation = np.degrees(isb_angles(arm5, postures)[:, 1])
    down = unit(oracle.GRAVITY)
    for q, angle in zip(postures, elevation, strict=True):
        _, _, _, (shoulder, elbow) = _segments(q)
        expected = math.degrees(math.acos(np.dot(unit(elbow - shoulder), down)))
        assert angle == pytest.approx(expected, abs=1e-8)


@pytest.mark.parametrize(
    ("q_deg", "expected"),
    [
        # abduction: plane 0
        ([0, 90, 0, 0, 0], [0, 90, 0, 0, 0]),
        ([0, 45, 0, 0, 0], [0, 45, 0, 0, 0]),
        # forward flexion: plane 90 (a turn about the thorax's Z is axial -90 in Y-X-Y)
        ([90, 0, 0, 0, 0], [90, 90, -90, 0, 0]),
        # elbow flexion, and arm5's q5 > 0 is supination
        ([0, 0, 0, 90, 0], [0, 0, 0, 90, 0]),
        ([0, 0, 0, 60, 30], [0, 0, 0, 60, -30]),
        # hanging, the plane and the axial rotation turn about one axis: plane 0, and the
        # external rotation, arm5's q3 > 0, is negative
        ([0, 0, 40, 0, 0], [0, 0, -40, 0, 0]),
        ([0, 0, 0, 0, 0], [0, 0, 0, 0, 0]),
    ],
)
def test_clinical_meaning_of_arm5_postures(arm5, q_deg, expected):
    ours = np.degrees(isb_angles(arm5, np.radians([q_deg]))[0])
    np.testing.assert_allclose(ours, expected, atol=1e-9)


def test_a_chain_the_conversion_does_not_know_is_refused(arm5, tmp_path):
    spec = model_spec(arm5)
    spec["joint"][3]["alpha_deg"] = 90.0
    spec["name"] = "bent"
    bent = model_from_spec(spec)
    with pytest.raises(ValueError, match=r"model 'bent': no ISB conversion .*humerus and the "
                       r"forearm.*arm5"):
        isb_chain(bent)
    # Lengths, sensors and names are not what the conversion depends on.
    spec = model_spec(arm5)
    spec["joint"][2]["d"] = 0.35
    spec["name"] = "my arm"
    assert isb_chain(model_from_spec(spec)).name == "arm5"
    (tmp_path / "bent.toml").write_text(bent.to_toml())
    _, truth = simulate(arm5, "static", duration=0.1)
    save_truth(str(tmp_path / "truth.csv"), truth)
    assert main(["angles", str(tmp_path / "truth.csv"), "--model",
                 str(tmp_path / "bent.toml"), "-o", str(tmp_path / "out.csv")]) == 2
    assert not (tmp_path / "out.csv").exists()


def _estimate(q, q_std):
    n = q.shape[1]
    mean = np.hstack([q, np.zeros_like(q), np.zeros_like(q)])
    std = np.hstack([q_std, np.ones_like(q), np.ones_like(q)])
    columns = [f"{p}q{k + 1}" for p in ("", "d", "dd") for k in range(n)]
    return Estimate(np.arange(len(q)) * 0.01, mean, std, columns)


def test_standard_deviations_are_exact_for_angles_linear_in_a_joint(arm5):
    """Elbow flexion is q4 and pronation -q5 at any posture: their standard deviations are
    those of q4 and q5, which the unscented transform gets exactly."""
    q = _postures(5, seed=3)
    q_std = np.tile([0.0, 0.0, 0.0, 0.05, 0.2], (5, 1))
    angles = clinical_angles(arm5, _estimate(q, q_std))
    np.testing.assert_allclose(angles.std[:, 3:], np.degrees(q_std[:, 3:]), rtol=1e-9)
    np.testing.assert_allclose(angles.std[:, :3], 0.0, atol=1e-9)


def test_standard_deviations_agree_with_sampling(arm5):
    rng = np.random.default_rng(4)
    q = np.radians([[30.0, 50.0, 20.0, 70.0, -10.0]])
    q_std = np.radians([[3.0, 2.0, 4.0, 2.5, 5.0]])
    angles = clinical_angles(arm5, _estimate(q, q_std))
    samples = q + q_std * rng.standard_normal((20000, 5))
    sampled = np.std(np.degrees(isb_angles(arm5, samples)), axis=0)
    np.testing.assert_allclose(angles.std[0], sampled, rtol=0.05)
    np.testing.assert_allclose(angles.angles[0], np.degrees(isb_angles(arm5, q)[0]))


def test_a_plane_near_180_deg_spreads_around_the_circle(arm5):
    """Adducted across the body, the plane of elevation is near +-180 deg: sigma points on
    both sides of the cut must not read as 360 deg apart."""
    q = np.radians([[0.0, -40.0, 0.0, 0.0, 0.0]])
    angles = clinical_angles(arm5, _estimate(q, np.radians([[2.0, 2.0, 2.0, 2.0, 2.0]])))
    assert abs(abs(angles.angles[0, 0]) - 180.0) < 1e-9
    assert angles.std[0, 0] < 10.0


def test_the_command_converts_estimates_and_truths(tmp_path):
    model = load_model("arm5")
    recording, truth = simulate(model, "paper", duration=1.0, seed=5)
    save_truth(str(tmp_path / "truth.csv"), truth)
    estimate = _estimate(truth.q, np.full_like(truth.q, 0.01))
    save_estimate(str(tmp_path / "est.csv"), estimate)
    assert main(["angles", str(tmp_path / "est.csv"), "--convention", "isb",
                 "-o", str(tmp_path / "est.isb.parquet")]) == 0
    table = pq.read_table(str(tmp_path / "est.isb.parquet"))
    assert table.column_names == ["t", *ISB_ANGLES, *(f"{a}_std" for a in ISB_ANGLES)]
    np.testing.assert_allclose(
        table.column("elbow_flexion").to_numpy(), np.degrees(truth.q[:, 3]), atol=1e-9)
    assert main(["angles", str(tmp_path / "truth.csv"), "-o", str(tmp_path / "truth.isb.csv")]) == 0
    header = (tmp_path / "truth.isb.csv").read_text().splitlines()[0]
    assert header == ",".join(["t", *ISB_ANGLES])
    assert load_trajectory(str(tmp_path / "est.csv")).std is not None
    assert load_trajectory(str(tmp_path / "truth.csv")).std is None


def test_the_model_of_a_file_comes_from_its_header(tmp_path, capsys):
    _, truth = simulate(load_model("upper-body"), "static", duration=0.1)
    path = str(tmp_path / "upper.csv")
    save_truth(path, truth)
    # Without --model, the upper body's joints in the header make the model upper-body's.
    assert main(["angles", path]) == 0
    assert capsys.readouterr().out.startswith("t,l_shoulder_plane_of_elevation,")
    assert main(["angles", path, "--model", "arm5"]) == 2
    assert "its columns fit model 'upper-body' (--model upper-body)" in capsys.readouterr().err
