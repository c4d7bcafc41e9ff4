"""Each calibration routine against simulated recordings whose truth is known."""

from __future__ import annotations

import numpy as np
import pytest

import limbtrack
from limbtrack.body.orientation import (
    joint_axis,
    quat_about,
    quat_angle,
    quat_conj,
    quat_mul,
    quat_normalize,
    quat_to_matrix,
)
from limbtrack.body.spec import model_from_spec, model_spec, with_sensor_rotation
from limbtrack.calibration.mounting import (
    heading_offset,
    hinge_axes,
    hinge_information,
    mounting_from_functional,
    mounting_from_poses,
)
from limbtrack.calibration.sensors import (
    apply_calibration,
    detect_rest,
    estimate_dip,
    fit_ellipsoid,
    gyro_bias,
    with_dip,
)
from limbtrack.tracking.preprocess import stabilized_lowpass

SEGMENT = limbtrack.load_model("segment3")


def _concat(*parts: limbtrack.Recording) -> limbtrack.Recording:
    t, z, offset = [], [], 0.0
    for p in parts:
        t.append(p.t - p.t[0] + offset)
        z.append(p.z)
        offset = t[-1][-1] + (p.t[1] - p.t[0])
    return limbtrack.Recording(np.concatenate(t), np.vstack(z), parts[0].columns)


def test_gyro_bias_from_detected_rest_within_0_002() -> None:
    bias = np.array([0.021, -0.017, 0.012])
    # Sensor-like noise (segment3's own acc noise stands for unmodelled linear acceleration).
    noise = {"gyr_noise": 0.005, "acc_noise": 0.05}
    still, _ = limbtrack.simulate(
        SEGMENT,
        "static",
        duration=3.0,
        rate_hz=200.0,
        seed=1,
        pose=[0.3, -0.2, 1.0],
        gyr_bias=bias,
        **noise,
    )
    moving, _ = limbtrack.simulate(
        SEGMENT,
        "random",
        duration=5.0,
        rate_hz=200.0,
        seed=2,
        gyr_bias=bias,
        bandwidth=1.0,
        **noise,
    )
    rec = _concat(still, moving)
    rest = detect_rest(rec.t, rec.z[:, 0:3], rec.z[:, 3:6])
    assert rest[: int(2.5 * 200)].all()
    assert rest[len(still.t) + 200 :].mean() < 0.05
    assert np.abs(gyro_bias(rec.z[:, 0:3], rest) - bias).max() < 0.002
    corrected = apply_calibration(rec, gyr_bias={"imu": gyro_bias(rec.z[:, 0:3], rest)})
    assert np.abs(corrected.z[rest, 0:3].mean(axis=0)).max() < 0.002


def test_gyro_bias_refuses_too_little_rest() -> None:
    with pytest.raises(ValueError, match="only 3 samples at rest"):
        gyro_bias(np.zeros((3, 3)))


def test_gyro_bias_refuses_a_moving_window_naming_its_spread() -> None:
    rec, _ = limbtrack.simulate(SEGMENT, "random", duration=2.0, rate_hz=100.0, seed=3)
    with pytest.raises(ValueError, match=r"not at rest: the angular rate spreads by [0-9.]+ "
                       r"rad/s .* more than 0.025 \(5 times the gyroscope noise, 0.005\)"):
        gyro_bias(rec.z[:, 0:3], gyr_noise=0.005)


def test_gyro_bias_refuses_an_accelerometer_away_from_gravity() -> None:
    rng = np.random.default_rng(0)
    gyr = 0.02 + 0.01 * rng.standard_normal((100, 3))
    # Still by the gyroscope, but turning at a steady rate about an axis off the sensor would
    # read a steady centripetal acceleration too.
    still = np.array([0.0, 0.0, 9.81]) + 0.05 * rng.standard_normal((100, 3))
    np.testing.assert_allclose(gyro_bias(gyr, acc=still), 0.02, atol=0.005)
    acc = still + [0.0, 0.0, 1.69]
    with pytest.raises(ValueError, match=r"the accelerometer's norm is 1.69 m/s\^2 from gravity "
                       r"\(9.81; RMS\), more than 0.544"):
        gyro_bias(gyr, acc=acc)


def test_calibrate_gyro_bias_refuses_a_moving_rest_window(tmp_path, capsys) -> None:
    from limbtrack.cli import main

    recording = tmp_path / "rec.csv"
    assert main(["simulate", "--duration", "3", "-o", str(recording)]) == 0
    corrected = tmp_path / "corrected.csv"
    assert main(["calibrate", "gyro-bias", str(recording), "--rest", "0:2",
                 "-o", str(corrected)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert "sensor 'upperarm', --rest 0:2: the 201 samples are not at rest: the angular rate " \
        "spreads by" in err
    assert "give --rest a still part" in err
    assert not corrected.exists()
    still = tmp_path / "still.csv"
    assert main(["simulate", "--scenario", "static", "--duration", "3", "--gyr-bias",
                 "0.02,0,0", "-o", str(still)]) == 0
    assert main(["calibrate", "gyro-bias", str(still), "--rest", "0:2"]) == 0
    assert "upperarm: gyroscope bias [0.020" in capsys.readouterr().out


def _many_poses(
    model: limbtrack.Model, count: int, seed: int, **options: object
) -> limbtrack.Recording:
    rng = np.random.default_rng(seed)
    parts = []
    for k in range(count):
        pose = [rng.uniform(-np.pi, np.pi), rng.uniform(-1.4, 1.4), rng.uniform(-np.pi, np.pi)]
        rec, _ = limbtrack.simulate(
            model, "static", duration=0.1, rate_hz=100.0, seed=seed + k, pose=pose, **options
        )
        parts.append(rec)
    return _concat(*parts)


def test_ellipsoid_fit_recovers_hard_and_soft_iron_within_2_percent() -> None:
    soft = np.array([[1.10, 0.08, -0.05], [0.08, 0.92, 0.04], [-0.05, 0.04, 1.02]])
    hard = np.array([0.35, -0.2, 0.5])
    rec = _many_poses(SEGMENT, 60, 10, mag_noise=0.01, mag_soft_iron=soft, mag_hard_iron=hard)
    fit = fit_ellipsoid(rec.z[:, 6:9])
    field_norm = 1.0  # segment3's field is a unit direction
    assert np.linalg.norm(fit.hard_iron - hard) < 0.02 * field_norm
    assert np.linalg.norm(fit.ellipsoid - soft * field_norm, 2) < 0.02 * field_norm
    corrected = fit.correct(rec.z[:, 6:9]) / fit.field_norm
    assert np.abs(np.linalg.norm(corrected, axis=1) - 1).mean() < 0.02


def test_ellipsoid_fit_refuses_too_few_directions() -> None:
    rec, _ = limbtrack.simulate(SEGMENT, "static", duration=1.0, seed=0, mag_noise=0.01)
    with pytest.raises(ValueError, match="rotate the sensor through all directions"):
        fit_ellipsoid(rec.z[:, 6:9])


def test_dip_from_data_and_written_into_the_model() -> None:
    dip = np.radians(58.0)
    model = with_dip(SEGMENT, dip)
    field = np.array(model_spec(model)["field"])
    assert np.linalg.norm(field) == pytest.approx(1.0)
    # Magnetic north of segment3 is its base x axis, up its base y axis.
    assert field == pytest.approx([np.cos(dip), -np.sin(dip), 0.0])
    rec = _many_poses(model, 5, 3, acc_noise=0.05, mag_noise=0.01)
    rest = np.ones(len(rec.t), dtype=bool)
    assert np.degrees(estimate_dip(rec.z[:, 3:6], rec.z[:, 6:9], rest)) == pytest.approx(
        58.0, abs=0.3
    )


ARM = limbtrack.load_model("arm5")
MOUNT = quat_normalize(np.array([0.93, 0.2, -0.25, 0.18]))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(quat_angle(quat_mul(a, quat_conj(b)))))


@pytest.mark.parametrize("sensor", ["upperarm", "forearm"])
def test_mounting_from_n_and_t_pose_within_1_degree(sensor: str) -> None:
    model = with_sensor_rotation(ARM, sensor, MOUNT)
    t_pose = [0.0, np.pi / 2, 0.0, 0.0, 0.0]
    n_rec, _ = limbtrack.simulate(model, "static", duration=2.0, seed=1, pose=[0.0] * 5)
    t_rec, _ = limbtrack.simulate(model, "static", duration=2.0, seed=2, pose=t_pose)
    acc = slice(*[model.measurement_columns().index(f"{sensor}_acc_x") + k for k in (0, 3)])
    found = mounting_from_poses(
        ARM, sensor, [([0.0] * 5, n_rec.z[:, acc]), (t_pose, t_rec.z[:, acc])]
    )
    assert _angle_deg(found, MOUNT) < 1.0
    # The default (identity) mounting is off by the whole misalignment.
    assert _angle_deg(np.array([1.0, 0, 0, 0]), MOUNT) > 20


@pytest.mark.parametrize(
    ("sensor", "joint", "window"), [("upperarm", "q1", (1.0, 5.0)), ("forearm", "q4", (16.0, 20.0))]
)
def test_mounting_from_rest_and_functional_movement_within_1_degree(
    sensor: str, joint: str, window: tuple[float, float]
) -> None:
    model = with_sensor_rotation(ARM, sensor, MOUNT)
    rec, truth = limbtrack.simulate(model, "functional", duration=21.0, seed=4)
    columns = model.measurement_columns()
    gyr = slice(columns.index(f"{sensor}_gyr_x"), columns.index(f"{sensor}_gyr_x") + 3)
    acc = slice(columns.index(f"{sensor}_acc_x"), columns.index(f"{sensor}_acc_x") + 3)
    rest = rec.t < 0.9
    move = (rec.t >= window[0]) & (rec.t <= window[1])
    found = mounting_from_functional(
        ARM, sensor, [0.0] * 5, rec.z[rest, acc], joint, rec.z[move, gyr]
    )
    assert _angle_deg(found, MOUNT) < 1.0


def _elbow_arm() -> limbtrack.Model:
    """arm5 without pronation: the elbow is then a hinge between the two sensors."""
    spec = model_spec(ARM)
    spec["joint"] = spec["joint"][:4]
    spec["sensor"][1]["frame"] = "q4"
    spec["name"] = "arm4"
    return model_from_spec(spec)


def test_hinge_axes_from_two_gyroscopes_within_1_degree() -> None:
    mount_u = quat_normalize(np.array([0.9, -0.3, 0.2, 0.1]))
    model = with_sensor_rotation(
        with_sensor_rotation(_elbow_arm(), "upperarm", mount_u), "forearm", MOUNT
    )
    rec, _ = limbtrack.simulate(model, "random", duration=30.0, seed=5, bandwidth=1.0)
    ja, jb = hinge_axes(rec.z[::2, 0:3], rec.z[::2, 9:12])
    # The elbow axis in each sensor's frame: the segment frame's axis turned by the mounting.
    true_a = quat_to_matrix(mount_u).T @ joint_axis(model, "q4", "upperarm", np.zeros(4))
    true_b = quat_to_matrix(MOUNT).T @ joint_axis(model, "q4", "forearm", np.zeros(4))
    sign = np.sign(ja @ true_a)
    assert np.degrees(np.arccos(min(1.0, sign * ja @ true_a))) < 1.0
    assert np.degrees(np.arccos(min(1.0, sign * jb @ true_b))) < 1.0


def test_a_still_joint_tells_its_axis_less_than_a_moving_one() -> None:
    """Segments turning together, the elbow held, fit many axes (any pair the fixed turn
    between them maps onto each other): their samples carry far less of the axis than as
    many in which the elbow bends as well."""
    from scipy.spatial.transform import Rotation

    model = with_sensor_rotation(_elbow_arm(), "forearm", MOUNT)
    rec, _ = limbtrack.simulate(model, "random", duration=20.0, seed=5, bandwidth=1.0)
    gyr_a, gyr_b = rec.z[:, 0:3], rec.z[:, 9:12]
    ja, jb = hinge_axes(gyr_a, gyr_b)
    # The forearm rigid on the upper arm, turned so that the axes match: its gyroscope reads
    # the upper arm's rate in its own frame.
    fixed, _ = Rotation.align_vectors([jb], [ja])
    still = gyr_a @ fixed.as_matrix().T
    told = hinge_information(gyr_a, gyr_b, ja, jb)
    assert hinge_information(gyr_a, still, ja, jb) < 0.01 * told


def test_heading_offset_of_a_turned_earth_frame() -> None:
    rng = np.random.default_rng(0)
    reference = quat_normalize(rng.normal(size=(200, 4)))
    turned = quat_mul(quat_about([0, 0, 1], np.radians(-7.0)), reference)
    tilt = quat_about(rng.normal(size=(200, 3)), np.radians(rng.normal(0, 0.5, 200)))
    estimate = quat_mul(tilt, turned)
    assert np.degrees(heading_offset(estimate, reference)) == pytest.approx(7.0, abs=0.2)


def test_stabilized_lowpass_keeps_rotation_and_holds_through_distrust() -> None:
    rec, _ = limbtrack.simulate(
        SEGMENT,
        "random",
        duration=20.0,
        rate_hz=200.0,
        seed=3,
        gyr_noise=0.0,
        acc_noise=0.0,
        mag_noise=0.0,
        bandwidth=1.0,
    )
    gyr, mag = rec.z[:, 0:3], rec.z[:, 6:9]
    trust = np.ones(len(rec.t), dtype=bool)
    trust[1000:3000] = False
    disturbed = mag.copy()
    disturbed[990:3000] += [0.5, 0.0, 0.0]  # a disturbance that starts before it is detected
    held = stabilized_lowpass(rec.t, gyr, disturbed, 0.0, trust, lookback=0.1)
    assert np.abs(held[1000:3000] - mag[1000:3000]).max() < 0.01
    smoothed = stabilized_lowpass(
        rec.t, gyr, mag + np.random.default_rng(1).normal(0, 0.05, mag.shape), 1.0
    )
    assert np.abs(smoothed[400:] - mag[400:]).max() < 0.03
