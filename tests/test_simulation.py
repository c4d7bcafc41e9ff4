import numpy as np
import pytest

from limbtrack import simulate


def test_noise_free_readings_follow_the_measurement_model(arm5):
    recording, truth = simulate(
        arm5, "random", duration=5.0, rate_hz=50.0, seed=1,
        gyr_noise=0.0, acc_noise=0.0, mag_noise=0.0, gyr_bias=0.0,
    )
    assert recording.columns == list(arm5.measurement_columns())
    assert truth.columns == list(arm5.state_columns())
    assert truth.std is None
    assert len(recording) == len(truth) == 250
    np.testing.assert_allclose(
        recording.z, arm5.measure(truth.q, truth.dq, truth.ddq), rtol=0, atol=1e-9
    )


def test_truth_derivatives_are_consistent(arm5):
    _, truth = simulate(arm5, "functional", duration=10.0, rate_hz=1000.0, seed=3)
    dt = np.diff(truth.t)
    # The midpoint rule integrates each derivative over one step with an O(dt^3) error.
    np.testing.assert_allclose(
        np.diff(truth.q, axis=0), 0.5 * (truth.dq[1:] + truth.dq[:-1]) * dt[:, None], atol=1e-5
    )
    np.testing.assert_allclose(
        np.diff(truth.dq, axis=0), 0.5 * (truth.ddq[1:] + truth.ddq[:-1]) * dt[:, None],
        atol=1e-4,
    )


def test_static_pose_is_held(arm5):
    pose = [0.1, 0.2, -0.3, 0.8, 0.4]
    _, truth = simulate(arm5, "static", duration=2.0, seed=0, pose=pose)
    np.testing.assert_allclose(truth.q, np.tile(pose, (len(truth), 1)), atol=1e-12)
    np.testing.assert_allclose(truth.dq, 0.0, atol=1e-12)


def test_seeded_and_reproducible(arm5):
    a, _ = simulate(arm5, duration=2.0, seed=7)
    b, _ = simulate(arm5, duration=2.0, seed=7)
    c, _ = simulate(arm5, duration=2.0, seed=8)
    np.testing.assert_array_equal(a.z, b.z)
    assert not np.array_equal(a.z, c.z)


def test_model_by_name_and_bad_arguments():
    recording, _ = simulate("arm5", duration=1.0, rate_hz=20.0)
    assert len(recording) == 20
    with pytest.raises(ValueError, match="duration"):
        simulate("arm5", duration=0.0)
    with pytest.raises(ValueError, match="walking"):
        simulate("arm5", "walking")


def test_iron_in_the_room_changes_only_the_magnetometers(arm5):
    clean, _ = simulate(arm5, "random", duration=2.0, seed=4, gyr_noise=0.0, acc_noise=0.0,
                        mag_noise=0.0)
    near, _ = simulate(arm5, "random", duration=2.0, seed=4, gyr_noise=0.0, acc_noise=0.0,
                       mag_noise=0.0, magnetic_dipoles=[([0.3, 0.4, 0.0], [0.0, 0.02, 0.01])])
    mag = np.array(["_mag_" in c for c in clean.columns])
    np.testing.assert_array_equal(near.z[:, ~mag], clean.z[:, ~mag])
    added = np.linalg.norm((near.z - clean.z)[:, mag].reshape(len(near), -1, 3), axis=2)
    # It changes as the arm moves the sensors through it.
    assert added.min() > 0.01 and added.max() > 1.2 * added.min()
    with pytest.raises(ValueError, match="finite"):
        simulate(arm5, duration=1.0, magnetic_dipoles=[([np.nan, 0.0, 0.0], [0.0, 0.0, 1.0])])
