"""The core's arm5 measurement model against the finite-difference oracle in oracle.py."""

import numpy as np
import pytest

import oracle

# Central differences with step H err by O(H^2): on the trajectories below (joint speeds up
# to ~10 rad/s) halving H changes the oracle by < 3e-6 rad/s and < 1.2e-5 m/s^2, so its error
# at H stays below ~4e-6 and ~2e-5; the tolerances leave a margin of about 5 over that.
H = 1e-4
TOL = {"gyr": 2e-5, "acc": 1e-4, "mag": 1e-12}


def columns_of(model, channel):
    return [i for i, c in enumerate(model.measurement_columns()) if f"_{channel}_" in c]


def test_oracle_reproduces_the_documented_wrist_positions():
    def wrist(q):
        return oracle.frame(np.array(q, dtype=float), 5)[:3, 3]

    np.testing.assert_allclose(wrist([0, 0, 0, 0, 0]), [0.55, 0, 0], atol=1e-15)
    np.testing.assert_allclose(wrist([np.pi / 2, 0, 0, 0, 0]), [0, 0.55, 0], atol=1e-15)
    np.testing.assert_allclose(wrist([0, 0, 0, np.pi / 2, 0]), [0.30, 0.25, 0], atol=1e-15)


def test_oracle_differences_converge_within_the_tolerances():
    rng = np.random.default_rng(11)
    for _ in range(5):
        trajectory = oracle.SineTrajectory.random(rng)
        for t in rng.uniform(0, 10, 5):
            coarse = oracle.readings(trajectory.q, t, H)
            fine = oracle.readings(trajectory.q, t, H / 2)
            for key in coarse:
                assert np.abs(coarse[key] - fine[key]).max() < TOL[key[-3:]] / 4, key


def test_layout(arm5):
    assert arm5.name == "arm5"
    assert arm5.n_joints == 5
    assert list(arm5.joint_names) == ["q1", "q2", "q3", "q4", "q5"]
    assert list(arm5.sensor_names) == ["upperarm", "forearm"]
    expected = [
        f"{s}_{c}_{a}" for s in ("upperarm", "forearm") for c in ("gyr", "acc", "mag")
        for a in "xyz"
    ]
    assert list(arm5.measurement_columns()) == expected
    assert list(arm5.state_columns()) == [
        f"{p}q{i}" for p in ("", "d", "dd") for i in range(1, 6)
    ]
    assert list(arm5.depends_on("upperarm")) == [0, 1, 2]
    assert list(arm5.depends_on("forearm")) == [0, 1, 2, 3, 4]


def test_at_rest_the_core_reads_gravity_and_field_in_the_sensor_frames(arm5):
    rng = np.random.default_rng(5)
    q = rng.uniform(-np.pi, np.pi, (20, 5))
    zero = np.zeros_like(q)
    measured = arm5.measure(q, zero, zero)
    columns = list(arm5.measurement_columns())
    for k in range(len(q)):
        expected = oracle.measurement_vector(oracle.readings(lambda t, k=k: q[k], 0.0, H), columns)
        np.testing.assert_allclose(measured[k], expected, rtol=0, atol=1e-9)
    # The accelerometer reads 9.81 m/s^2 upwards whatever the pose.
    for sensor in ("upperarm", "forearm"):
        acc = [columns.index(f"{sensor}_acc_{a}") for a in "xyz"]
        np.testing.assert_allclose(np.linalg.norm(measured[:, acc], axis=1), 9.81, rtol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_moving_arm_matches_the_oracle(arm5, seed):
    rng = np.random.default_rng(100 + seed)
    trajectory = oracle.SineTrajectory.random(rng)
    times = np.sort(rng.uniform(0, 10, 25))
    q = np.array([trajectory.q(t) for t in times])
    dq = np.array([trajectory.dq(t) for t in times])
    ddq = np.array([trajectory.ddq(t) for t in times])
    measured = arm5.measure(q, dq, ddq)
    columns = list(arm5.measurement_columns())
    assert measured.shape == (len(times), len(columns))
    expected = np.array(
        [oracle.measurement_vector(oracle.readings(trajectory.q, t, H), columns) for t in times]
    )
    for channel, tol in TOL.items():
        index = columns_of(arm5, channel)
        np.testing.assert_allclose(
            measured[:, index], expected[:, index], rtol=0, atol=tol,
            err_msg=f"{channel} readings differ",
        )
    # The tolerance is tight enough to see the sensors' offsets from their frames' origins.
    at_origins = {name: (parent, np.zeros(3)) for name, (parent, _) in oracle.SENSORS.items()}
    without_offsets = np.array(
        [
            oracle.measurement_vector(oracle.readings(trajectory.q, t, H, at_origins), columns)
            for t in times
        ]
    )
    acc = columns_of(arm5, "acc")
    assert np.abs(without_offsets[:, acc] - measured[:, acc]).max() > 1000 * TOL["acc"]


def test_upper_arm_sensor_ignores_the_elbow_and_forearm(arm5):
    rng = np.random.default_rng(9)
    q, dq, ddq = (rng.normal(size=(4, 5)) for _ in range(3))
    moved = [a.copy() for a in (q, dq, ddq)]
    for a in moved:
        a[:, 3:] = rng.normal(size=(4, 2))
    upper = [i for i, c in enumerate(arm5.measurement_columns()) if c.startswith("upperarm")]
    fore = [i for i, c in enumerate(arm5.measurement_columns()) if c.startswith("forearm")]
    before, after = arm5.measure(q, dq, ddq), arm5.measure(*moved)
    np.testing.assert_array_equal(before[:, upper], after[:, upper])
    assert (np.abs(before[:, fore] - after[:, fore]).max(axis=1) > 1e-3).all()
