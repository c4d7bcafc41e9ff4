import csv
import math

import numpy as np
import pytest
from scipy import stats

from limbtrack import Model
from limbtrack.cli import main
from limbtrack.experiment.conditions import (
    ESTIMATORS,
    SMOOTHED,
    SMOOTHED_EM,
    TWICE,
    Condition,
    smoothed,
)
from limbtrack.experiment.runs import run_sweep, run_synthetic
from limbtrack.experiment.statistics import nees, nees_band, spread, wrap_angle
from limbtrack.experiment.tables import (
    nees_table,
    per_joint_table,
    runs_table,
    sweep_tables,
    table_one,
)

SHORT = Condition(duration=3.0)


@pytest.fixture(scope="module")
def small():
    return run_synthetic(SHORT, runs=3, seed=11)


def test_table_one_has_a_row_per_quantity_and_a_column_per_estimator(small, tmp_path):
    table = table_one(small)
    assert table.header == ["", *ESTIMATORS]
    assert [row[0] for row in table.rows] == ["q [rad]", "dq [rad/s]", "ddq [rad/s^2]"]
    assert all(len(row) == 1 + len(ESTIMATORS) for row in table.rows)
    assert "seeds 11-13" in table.note
    markdown = table.to_markdown().splitlines()
    assert markdown[2] == "|  | " + " | ".join(ESTIMATORS) + " |"
    assert len(markdown) == 3 + 1 + 3 + 2

    table.write_csv(tmp_path / "t.csv")
    with open(tmp_path / "t.csv", newline="") as f:
        records = list(csv.DictReader(f))
    assert len(records) == 3 * len(ESTIMATORS)
    for record in records:
        per_run = small.joint_mean_rmse(record["estimator"])[:, ["q", "dq", "ddq"].index(
            record["quantity"])]
        assert float(record["mean"]) == pytest.approx(per_run.mean(), rel=1e-12)
        assert float(record["std"]) == pytest.approx(per_run.std(ddof=1), rel=1e-12)
        assert float(record["ci95_low"]) < float(record["mean"]) < float(record["ci95_high"])
        assert int(record["runs"]) == 3


def test_per_joint_and_raw_tables(small):
    arm5 = Model.builtin("arm5")
    table = per_joint_table(small)
    assert len(table.rows) == 15
    assert table.rows[0][:2] == ["q1 [rad]", arm5.joint_labels[0]]
    assert table.rows[14][0] == "ddq5 [rad/s^2]"
    raw = runs_table(small)
    assert [(r["estimator"], r["seed"]) for r in raw.records] == [
        (e, s) for e in ESTIMATORS for s in (11, 12, 13)
    ]
    first = small.runs["ukf"][0]
    record = next(r for r in raw.records if r["estimator"] == "ukf" and r["seed"] == 11)
    assert record["rmse_dq2"] == first.rmse[6]
    assert record["nees_state"] == pytest.approx(np.mean(first.nees))


def test_rmse_falls_when_noise_falls():
    result = run_sweep("noise", [0.25, 4.0], base=SHORT, runs=2, seed=1)
    quiet, loud = result.results
    for e in ESTIMATORS:
        assert (quiet.joint_mean_rmse(e).mean(axis=0) < loud.joint_mean_rmse(e).mean(axis=0)).all()
    q_table, dq_table, ddq_table, nees_rows, raw = sweep_tables(result)
    assert [row[0] for row in q_table.rows] == ["0.25", "4"]
    assert q_table.rows[0][3] == f"{quiet.joint_mean_rmse('ukf')[:, 0].mean():.6f}"
    assert "%" in q_table.rows[0][1]
    assert len(raw.records) == 2 * 2 * len(ESTIMATORS)


def test_a_fixed_seed_gives_the_same_tables_twice():
    def tables(seed):
        result = run_synthetic(SHORT, runs=2, seed=seed, estimators=("ukf", "s2s1s2"), jobs=2)
        return [t.to_markdown() for t in (table_one(result), per_joint_table(result),
                                          nees_table(result))], result

    first, a = tables(5)
    again, b = tables(5)
    other, _ = tables(6)
    assert first == again
    for e in a.estimators:
        np.testing.assert_array_equal(a.rmse(e), b.rmse(e))
    assert first[0] != other[0]


def test_errors_grow_with_the_initial_error():
    result = run_sweep("init-error", [0.0, 0.5], base=Condition(duration=2.0), runs=2,
                       estimators=("ukf", "s2s1"))
    near, far = result.results
    for e in ("ukf", "s2s1"):
        assert far.joint_mean_rmse(e)[:, 0].mean() > 2 * near.joint_mean_rmse(e)[:, 0].mean()


def test_the_twice_counting_control_tracks_like_s2s1s2():
    result = run_synthetic(Condition(duration=5.0), runs=1, estimators=("s2s1s2", TWICE, "ukf"))
    s2s1s2, twice, ukf = (result.joint_mean_rmse(e)[0] for e in ("s2s1s2", TWICE, "ukf"))
    # dq and ddq: the UKF given the forearm reading twice is s2s1s2 within 1 %, while the
    # plain UKF differs by more.
    np.testing.assert_allclose(twice[1:], s2s1s2[1:], rtol=0.01)
    assert abs(ukf[2] / s2s1s2[2] - 1) > 0.05


def test_smoothed_rows_beside_their_filters():
    estimators = smoothed(["ukf", "s2s1"])
    assert estimators == ["ukf", "ukf" + SMOOTHED, "s2s1", "s2s1" + SMOOTHED]
    result = run_synthetic(Condition(duration=8.0), runs=2, estimators=estimators, skip=3.0)
    for e in ("ukf", "s2s1"):
        q, q_smoothed = (result.joint_mean_rmse(name)[:, 0].mean() for name in (e, e + SMOOTHED))
        assert q_smoothed < 0.8 * q
    table = nees_table(result)
    assert [row[0] for row in table.rows] == estimators
    assert "inside" in table.rows[1][1]
    with pytest.raises(ValueError, match="-smoothed for its smoothed"):
        run_synthetic(SHORT, runs=1, estimators=("ukf-smooth",))


def test_smoothed_rows_with_the_jerk_estimated():
    estimators = smoothed(["s2s1s2"], em=True)
    assert estimators == ["s2s1s2", "s2s1s2" + SMOOTHED, "s2s1s2" + SMOOTHED_EM]
    result = run_synthetic(Condition(scenario="random", duration=8.0), runs=1,
                           estimators=estimators, skip=3.0)
    plain, tuned = (result.joint_mean_rmse("s2s1s2" + twin)[:, 0] for twin in (SMOOTHED,
                                                                            SMOOTHED_EM))
    assert np.isfinite(tuned).all() and not np.array_equal(plain, tuned)


def test_nees_of_errors_drawn_from_the_reported_covariance():
    rng = np.random.default_rng(0)
    d, n = 6, 4000
    root = rng.normal(size=(n, d, d))
    covariance = root @ root.transpose(0, 2, 1) + 0.1 * np.eye(d)
    error = np.einsum("nij,nj->ni", np.linalg.cholesky(covariance), rng.normal(size=(n, d)))
    values = nees(error, covariance)
    direct = np.einsum("ni,ni->n", error, np.linalg.solve(covariance, error[..., None])[..., 0])
    np.testing.assert_allclose(values, direct, rtol=1e-9)
    assert np.mean(values) == pytest.approx(d, rel=0.05)
    assert np.mean(nees(error, 4 * covariance)) == pytest.approx(d / 4, rel=0.05)


def test_nees_band_and_spread():
    low, high = nees_band(15, 1)
    assert (low, high) == pytest.approx(stats.chi2.ppf([0.025, 0.975], 15))
    low10, high10 = nees_band(15, 10)
    assert low < low10 < 15 < high10 < high
    assert (low10, high10) == pytest.approx(stats.chi2.ppf([0.025, 0.975], 150) / 10)

    s = spread([1.0, 2.0, 3.0, 4.0])
    half = stats.t.ppf(0.975, 3) * np.std([1, 2, 3, 4], ddof=1) / 2
    assert (s.mean, s.low, s.high, s.n) == pytest.approx((2.5, 2.5 - half, 2.5 + half, 4))
    one = spread([3.0])
    assert one.mean == 3.0 and math.isnan(one.std) and math.isnan(one.low)


def test_wrap_angle():
    np.testing.assert_allclose(wrap_angle(np.array([0.1, 2 * np.pi - 0.1, -3 * np.pi / 2])),
                               [0.1, -0.1, np.pi / 2])


def test_bad_settings_are_value_errors():
    with pytest.raises(ValueError, match="rate_hz"):
        Condition(rate_hz=0.0)
    with pytest.raises(ValueError, match="unknown estimator kalman"):
        run_synthetic(SHORT, runs=1, estimators=("kalman",))
    with pytest.raises(ValueError, match="sweep rate: rate_hz must be positive"):
        run_sweep("rate", [-5.0], base=SHORT, runs=1)
    with pytest.raises(ValueError, match="unknown sweep"):
        run_sweep("wind", base=SHORT, runs=1)


def test_command_writes_tables_and_figures(tmp_path, capsys):
    out = tmp_path / "out"
    status = main([
        "experiment", "synthetic", "--runs", "2", "--duration", "1", "--seed", "3",
        "--estimators", "ukf", "--sweep-rate", "50,100", "--output-dir", str(out),
        "--figures", str(out), "--name", "small",
    ])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "**Table I: RMSE averaged over the joints**" in captured.out
    assert "Sweep rate: RMSE of q [rad]" in captured.out
    assert (out / "small.md").read_text() == captured.out
    for name in ("table1", "per_joint", "nees", "runs", "sweep_rate_q", "sweep_rate_nees",
                 "sweep_rate_runs"):
        assert (out / f"small_{name}.csv").stat().st_size > 0
    for name in ("tracking", "errors", "sweep_rate"):
        assert (out / f"small_{name}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with open(out / "small_runs.csv", newline="") as f:
        assert sorted({int(r["seed"]) for r in csv.DictReader(f)}) == [3, 4]


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--estimators", "ukf,kalman"], "unknown estimator kalman"),
        (["--sweep-rate", "0"], "sweep rate: rate_hz must be positive"),
        (["--runs", "0"], "--runs"),
    ],
)
def test_command_errors_are_one_line(args, message, capsys):
    status = main(["experiment", "synthetic", "--duration", "1", *args])
    err = capsys.readouterr().err
    assert status == 2
    assert message in err
    assert "Traceback" not in err


def test_experiment_without_a_name_fails_with_usage(capsys):
    assert main(["experiment"]) == 2
    assert "choose one: synthetic" in capsys.readouterr().err


def test_figures_without_matplotlib_is_a_clear_error(monkeypatch, capsys):
    monkeypatch.setitem(__import__("sys").modules, "matplotlib", None)
    status = main(["experiment", "synthetic", "--figures", "x"])
    assert status == 2
    assert "figures need matplotlib" in capsys.readouterr().err
