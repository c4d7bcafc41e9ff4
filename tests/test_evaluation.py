import math

import numpy as np
import pytest

from limbtrack.evaluation import Evaluation, correlation, evaluate, rmse
from limbtrack.io import Estimate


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
