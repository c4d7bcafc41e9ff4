import math

import numpy as np
import pytest

from limbtrack.evaluation.scores import Evaluation, correlation, evaluate, rmse
from limbtrack.io.recording import Estimate


def test_rmse_by_hand():
    est = np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]])
    ref = np.array([[1.0, 1.0], [2.0, -1.0], [5.0, 2.0]])
    # column 0: errors 0, 0, -2 -> sqrt(4/3); column 1: errors -1, 1, -2 -> sqrt(6/3)
    np.testing.assert_allclose(rmse(est, ref), [math.sqrt(4 / 3), math.sqrt(2)], rtol=1e-15)


def test_correlation_by_hand():
    x = np.array([1.0, 2.0, 3.0])
    y = np.array([2.0, 4.0, 7.0])
    # deviations (-1, 0, 1) and (-7/3, -1/3, 8/3): r = 5 / sqrt(2 * 114/9) = 15 / sqrt(228)
    assert correlation(x[:, None], y[:, None])[0] == pytest.approx(15 / math.sqrt(228), rel=1e-14)


def test_correlation_centres_each_series_on_its_own_mean():
    x = np.linspace(0.0, 1.0, 11)[:, None]
    assert correlation(x, x + 10.0)[0] == pytest.approx(1.0, abs=1e-14)
    assert correlation(x, 3 * x - 2.0)[0] == pytest.approx(1.0, abs=1e-14)
    assert correlation(x, -x)[0] == pytest.approx(-1.0, abs=1e-14)
    assert rmse(x, x + 10.0)[0] == pytest.approx(10.0, rel=1e-14)


def test_correlation_of_a_constant_series_is_nan():
    x = np.array([[1.0], [2.0], [3.0]])
    assert math.isnan(correlation(x, np.ones_like(x))[0])


def test_shape_mismatch():
    with pytest.raises(ValueError, match="shapes differ"):
        rmse(np.zeros((3, 2)), np.zeros((3, 3)))


def trajectory(t, q, source=None, names=("q1", "q2")):
    q = np.asarray(q, dtype=float)
    mean = np.hstack([q, np.zeros_like(q), np.zeros_like(q)])
    columns = [*names, *("d" + n for n in names), *("dd" + n for n in names)]
    return Estimate(np.asarray(t, dtype=float), mean, None, columns, source)


def test_evaluate_skips_the_start():
    t = np.arange(10.0)
    truth_q = np.column_stack([np.sin(t), np.cos(t)])
    est_q = truth_q.copy()
    est_q[:5] += 1.0  # only during the skipped first 5 s
    est_q[5:, 0] += 0.01  # constant offset: RMSE 0.01 rad, correlation still 1
    est_q[5:, 1] += np.array([0.02, -0.02, 0.02, -0.02, 0.02])
    result = evaluate(trajectory(t, est_q), trajectory(t, truth_q), skip=5.0)
    assert result.n_samples == 5
    assert result.joints == ["q1", "q2"]
    np.testing.assert_allclose(result.rmse, [0.01, 0.02], rtol=1e-9)
    np.testing.assert_allclose(result.rmse_deg, np.degrees([0.01, 0.02]), rtol=1e-9)
    assert result.correlation[0] == pytest.approx(1.0, abs=1e-12)
    ref = truth_q[5:, 1]
    expected = np.corrcoef(est_q[5:, 1], ref)[0, 1]
    assert result.correlation[1] == pytest.approx(expected, rel=1e-12)

    everything = evaluate(trajectory(t, est_q), trajectory(t, truth_q), skip=0.0)
    assert everything.n_samples == 10
    assert everything.rmse[0] > 0.5


def test_table():
    result = Evaluation(["q1", "q2"], np.radians([1.0, 2.5]), np.array([0.99, np.nan]), 400, 5.0)
    table = str(result)
    lines = table.splitlines()
    assert lines[0].split() == ["joint", "RMSE", "[deg]", "correlation"]
    assert lines[2].split() == ["q1", "1.000", "0.9900"]
    assert lines[3].split() == ["q2", "2.500", "n/a"]
    assert lines[4].split() == ["mean", "1.750", "0.9900"]
    assert "400 samples, first 5 s skipped" in lines[-1]
    assert result.as_dict()["q1"] == {"rmse_deg": pytest.approx(1.0), "correlation": 0.99}


def test_table_without_any_correlation():
    result = Evaluation(["q1"], np.zeros(1), np.array([np.nan]), 10, 0.0)
    assert str(result).splitlines()[3].split() == ["mean", "0.000", "n/a"]
    assert str(result).splitlines()[-1] == "(10 samples)"


def test_joints_are_matched_by_name():
    t = np.arange(4.0)
    q = np.column_stack([t, t**2])
    est = trajectory(t, q)
    ref = trajectory(t, q[:, ::-1], names=("q2", "q1"))
    np.testing.assert_array_equal(evaluate(est, ref).rmse, [0.0, 0.0])


def test_mismatched_times_are_refused():
    t = np.arange(4.0)
    q = np.zeros((4, 2))
    with pytest.raises(ValueError, match=r"sample 3 is at t = 2\.5 in the estimate \(est\.csv\)"):
        evaluate(trajectory([0, 1, 2.5, 3], q, "est.csv"), trajectory(t, q, "truth.csv"))
    with pytest.raises(ValueError, match="4 samples but the reference"):
        evaluate(trajectory(t, q), trajectory(t[:3], q[:3]))


def test_missing_joint_and_too_long_skip():
    t = np.arange(4.0)
    with pytest.raises(ValueError, match="lacks the joints q2"):
        evaluate(trajectory(t, np.zeros((4, 2))), trajectory(t, np.zeros((4, 1)), names=("q1",)))
    with pytest.raises(ValueError, match="leaves no samples"):
        evaluate(trajectory(t, np.zeros((4, 2))), trajectory(t, np.zeros((4, 2))), skip=10)


def test_angle_errors_are_wrapped_before_the_rmse():
    t = np.arange(4.0)
    truth = np.radians(np.column_stack([[-179.0, 179.0, 90.0, -90.0], [0.0, 1.0, 2.0, 3.0]]))
    est = truth.copy()
    est[:, 0] += np.radians([-2.0, 2.0, 2.0, -2.0])  # crosses +-180 deg in rows 0 and 1
    est[:, 0] = (est[:, 0] + np.pi) % (2 * np.pi) - np.pi
    result = evaluate(trajectory(t, est), trajectory(t, truth))
    np.testing.assert_allclose(result.rmse_deg, [2.0, 0.0], atol=1e-9)


def test_wrap_angle_range():
    from limbtrack.evaluation.scores import wrap_angle

    np.testing.assert_allclose(
        wrap_angle([np.pi, -np.pi, 3 * np.pi, 0.5, -0.5 - 4 * np.pi]),
        [np.pi, np.pi, np.pi, 0.5, -0.5], atol=1e-12,
    )


def test_reference_gaps_are_left_out_and_counted():
    t = np.arange(10.0)
    truth_q = np.column_stack([np.sin(t), np.cos(t)])
    est_q = truth_q + 0.01
    truth_q[[1, 6, 7]] = np.nan  # one gap in the skipped start, two after it
    est_q[[6, 7]] = 5.0  # whatever the estimate says during a gap does not count
    result = evaluate(trajectory(t, est_q), trajectory(t, truth_q, "truth.csv"), skip=2.0)
    assert (result.n_samples, result.n_missing) == (6, 2)
    np.testing.assert_allclose(result.rmse, [0.01, 0.01], rtol=1e-9)
    assert str(result).splitlines()[-1] == (
        "(6 samples, first 2 s skipped, 2 reference samples with gaps left out)"
    )
    truth_q[2:] = np.nan
    with pytest.raises(ValueError, match=r"truth\.csv\) has gaps .* at all 8 samples after "
                       "the first 2 s: nothing to compare"):
        evaluate(trajectory(t, est_q), trajectory(t, truth_q, "truth.csv"), skip=2.0)


def turntable(gravity):
    """One joint turning about the base z axis, its sensor mounted at an angle."""
    from limbtrack import Model

    return Model.from_toml(f"""
name = "turntable"
gravity = {list(gravity)}
field = [0.0, 1.0, 0.0]

[noise]
gyr = 0.01
acc = 0.1
mag = 0.01
jerk = 1.0

[[joint]]
name = "q1"
alpha_deg = 0.0

[[sensor]]
name = "imu"
frame = "q1"
position = [0.1, 0.0, 0.0]
rotation = [0.8775825618903728, 0.479425538604203, 0.0, 0.0]
""")


def one_joint(t, q):
    q = np.asarray(q, dtype=float)[:, None]
    return Estimate(t, np.hstack([q, 0 * q, 0 * q]), None, ["q1", "dq1", "ddq1"])


@pytest.mark.parametrize(
    "gravity, inclination, heading",
    [
        ([0.0, 0.0, -9.81], 0.0, 0.3),  # the joint turns about the vertical: heading only
        ([9.81, 0.0, 0.0], 0.3, 0.0),  # about a horizontal axis: inclination only
    ],
)
def test_orientation_error_splits_about_the_models_vertical(gravity, inclination, heading):
    from limbtrack.evaluation.scores import evaluate_orientation

    t = np.arange(5.0)
    truth = np.array([0.0, 0.5, -1.0, 2.0, np.nan])
    result = evaluate_orientation(turntable(gravity), one_joint(t, truth + 0.3),
                                  one_joint(t, truth))
    assert result.sensors == ["imu"]
    assert (result.n_samples, result.n_missing) == (4, 1)
    np.testing.assert_allclose(result.total, [0.3], atol=1e-9)
    np.testing.assert_allclose(result.inclination, [inclination], atol=1e-7)
    np.testing.assert_allclose(result.heading, [heading], atol=1e-7)
    lines = str(result).splitlines()
    assert lines[0].split() == ["sensor", "total", "[deg]", "inclination", "[deg]", "heading",
                                "[deg]"]
    assert lines[2].split() == ["imu", "17.189", f"{np.degrees(inclination):.3f}",
                                f"{np.degrees(heading):.3f}"]
    assert lines[-1] == "(4 samples, 1 reference samples with gaps left out)"


def test_orientation_inclination_is_the_angle_between_the_verticals_seen_by_each_sensor():
    from limbtrack import load_model
    from limbtrack.body.orientation import quat_conj, rotate, sensor_orientation
    from limbtrack.evaluation.scores import evaluate_orientation

    model = load_model("arm5")
    rng = np.random.default_rng(5)
    t = np.arange(20.0)
    truth = rng.uniform(-1.0, 1.0, (20, 5))
    est = truth + rng.normal(scale=0.2, size=(20, 5))
    columns = list(model.state_columns())

    def state(q):
        return Estimate(t, np.hstack([q, 0 * q, 0 * q]), None, columns)

    result = evaluate_orientation(model, state(est), state(truth))
    # arm5's gravity points along base x.
    up = np.array([-1.0, 0.0, 0.0])
    for k, sensor in enumerate(model.sensor_names):
        q_est = sensor_orientation(model, est, sensor)
        q_ref = sensor_orientation(model, truth, sensor)
        # Inclination: the angle between the vertical seen by the estimated and true sensor.
        seen_est = rotate(quat_conj(q_est), up)
        seen_ref = rotate(quat_conj(q_ref), up)
        angle = np.arccos(np.clip(np.sum(seen_est * seen_ref, axis=1), -1, 1))
        assert result.inclination[k] == pytest.approx(np.sqrt(np.mean(angle**2)), rel=1e-9)
        assert result.heading[k] > 0.01 and result.total[k] >= result.inclination[k]
