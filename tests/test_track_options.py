"""`limbtrack track` and `evaluate` on real-world recordings: gaps, channels left out, noise
per sensor, a given starting state, references with gaps, and orientation errors."""

import csv
import subprocess
import sys

import numpy as np
import pytest

from limbtrack import (
    TrackerParams,
    evaluate,
    load_estimate,
    load_model,
    load_recording,
    load_truth,
    save_estimate,
    save_recording,
    save_truth,
    simulate,
    track,
)
from limbtrack._core import Tracker
from limbtrack.body.spec import without_channels
from limbtrack.cli import main
from limbtrack.evaluation.scores import evaluate_orientation
from limbtrack.tracking.pipeline import ReacquisitionWarning

ARM5 = load_model("arm5")


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A simulated recording and its truth, and a copy of the recording with gaps: empty
    cells in forearm_mag_y at samples 100-149, NaN in upperarm_acc_x at 300-309."""
    folder = tmp_path_factory.mktemp("session")
    recording, truth = simulate(ARM5, "paper", duration=4.0, seed=3)
    save_recording(folder / "rec.csv", recording)
    save_truth(folder / "truth.csv", truth)
    rows = list(csv.reader((folder / "rec.csv").read_text().splitlines()))
    mag, acc = rows[0].index("forearm_mag_y"), rows[0].index("upperarm_acc_x")
    for row in rows[101:151]:
        row[mag] = ""
    for row in rows[301:311]:
        row[acc] = "NaN"
    with open(folder / "gaps.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)
    return folder, recording


def tracked(capsys, *args):
    """Run `limbtrack track` in process; returns (status, stderr)."""
    status = main(["track", *map(str, args)])
    return status, capsys.readouterr().err


def api_estimate(model, recording, **params):
    return track(model, recording, "s2s1s2", TrackerParams(**params)).mean


# --- --missing ---------------------------------------------------------------------------


def test_missing_skip_tracks_through_gaps(session, tmp_path, capsys):
    folder, recording = session
    gaps = folder / "gaps.csv"
    status, err = tracked(capsys, gaps, "-o", tmp_path / "est.csv")
    assert status == 2
    assert err.startswith(f"limbtrack: error: {gaps}: line 102, column 18 'forearm_mag_y': "
                          "empty cell")
    assert "--missing skip" in err

    status, err = tracked(capsys, gaps, "--missing", "skip", "-o", tmp_path / "est.csv")
    assert status == 0, err
    assert err == (f"limbtrack: {gaps}: missing readings left out: upperarm_acc at 10 samples, "
                   "forearm_mag at 50 samples (of 400)\n")
    estimate = load_estimate(tmp_path / "est.csv")
    assert np.isfinite(estimate.mean).all() and np.isfinite(estimate.std).all()
    with_gaps = load_recording(gaps, ARM5, missing="skip")
    np.testing.assert_array_equal(estimate.mean, api_estimate(ARM5, with_gaps, missing="skip"))
    # Up to the first gap the readings are the same as without gaps; from it on they are not.
    whole = api_estimate(ARM5, recording)
    np.testing.assert_array_equal(estimate.mean[:100], whole[:100])
    assert not np.array_equal(estimate.mean[100:], whole[100:])
    truth = load_truth(folder / "truth.csv")
    assert np.degrees(evaluate(estimate, truth, skip=1.0).rmse).max() < 3.0

    # The channel with a gap, all three axes, is what the update leaves out.
    # The gate off: a reading it refuses would be flagged too.
    *_, rejected = Tracker(ARM5, "s2s1s2", {"missing": "skip", "gate_modalities": []}).run(
        with_gaps.t, with_gaps.z, rejected=True)
    channels = [c[:-2] for c in ARM5.measurement_columns()[::3]]
    expected = np.zeros_like(rejected)
    expected[100:150, channels.index("forearm_mag")] = True
    expected[300:310, channels.index("upperarm_acc")] = True
    np.testing.assert_array_equal(rejected, expected)


# --- --no-mag, --no-acc, --ignore -------------------------------------------------------------


@pytest.mark.parametrize(
    "options, removed",
    [
        (["--no-mag"], ["upperarm_mag", "forearm_mag"]),
        (["--no-acc"], ["upperarm_acc", "forearm_acc"]),
        (["--ignore", "forearm_mag,upperarm_acc"], ["forearm_mag", "upperarm_acc"]),
        (["--ignore", "forearm_mag", "--no-mag"], ["forearm_mag", "upperarm_mag"]),
    ],
)
def test_channels_left_out(session, tmp_path, capsys, options, removed):
    folder, recording = session
    # The gate off: without accelerometers it refuses a few magnetometer readings and says so.
    status, err = tracked(capsys, folder / "rec.csv", *options, "--no-gate",
                          "-o", tmp_path / "est.csv")
    assert status == 0, err
    model = without_channels(ARM5, removed)
    ignored = [c for c in ARM5.measurement_columns() if c[:-2] in removed]
    assert err == (f"limbtrack: warning: {folder / 'rec.csv'}: ignoring the columns "
                   f"{', '.join(ignored)}: model {model.name!r} does not use them\n")
    estimate = load_estimate(tmp_path / "est.csv")
    np.testing.assert_array_equal(estimate.mean, api_estimate(model, recording,
                                                              gate_modalities=[]))
    assert not np.array_equal(estimate.mean, api_estimate(ARM5, recording, gate_modalities=[]))


CHANNEL_ERRORS = [
    (["--ignore", "forearm_magn"],
     "'forearm_magn': sensor 'forearm' of model 'arm5' has no 'magn' channel"),
    (["--ignore", "hand_mag"], "'hand_mag': model 'arm5' has no sensor 'hand'"),
    (["--ignore", "forearm_gyr,forearm_acc", "--no-mag"],
     "would leave sensor 'forearm' of model 'arm5' without readings"),
]


# --- --noise ------------------------------------------------------------------------------


def test_noise_per_sensor_over_the_global_one(session, tmp_path, capsys):
    folder, recording = session
    status, err = tracked(capsys, folder / "rec.csv", "--mag-noise", "0.5", "--noise",
                          "forearm.mag=0.02", "--noise", "upperarm.acc=2", "-o",
                          tmp_path / "est.csv")
    assert status == 0, err
    estimate = load_estimate(tmp_path / "est.csv").mean
    expected = api_estimate(ARM5, recording, mag_noise=0.5, sensor_noise={
        "forearm": {"mag": 0.02}, "upperarm": {"acc": 2.0}})
    np.testing.assert_array_equal(estimate, expected)
    assert not np.array_equal(estimate, api_estimate(ARM5, recording, mag_noise=0.5))


NOISE_ERRORS = [
    (["--noise", "forearm:mag=1"], "expected SENSOR.CHANNEL=STD"),
    (["--noise", "forearm.magn=1"], "expected SENSOR.CHANNEL=STD"),
    (["--noise", "forearm.mag=-1"], "'-1' is not positive"),
    (["--noise", "forearm.mag=1", "--noise", "forearm.mag=2"], "forearm.mag is given twice"),
    (["--noise", "hand.mag=1"], "noise for sensor 'hand': model 'arm5' has no such sensor"),
    (["--noise", "forearm.mag=1", "--no-mag"],
     "noise for forearm.mag: sensor 'forearm' of model 'arm5 without upperarm_mag, "
     "forearm_mag' has no 'mag' channel; it has gyr, acc"),
]


# --- --init-state, --init-std ---------------------------------------------------------------


def test_starting_state_and_spread(session, tmp_path, capsys):
    folder, recording = session
    angles = [0.1, 0.2, 0.3, 0.4, 0.5]
    status, err = tracked(capsys, folder / "rec.csv", "--init-state", ",".join(map(str, angles)),
                          "--init-std", "q=0.2,dq=1,ddq=5,bias=0.03", "-o", tmp_path / "a.csv")
    assert status == 0, err
    estimate = load_estimate(tmp_path / "a.csv").mean
    expected = api_estimate(ARM5, recording, init="state", x0=angles + [0.0] * 10,
                            init_std=[0.2, 1.0, 5.0], gyr_bias_std=0.03)
    np.testing.assert_array_equal(estimate, expected)
    assert not np.array_equal(estimate, api_estimate(ARM5, recording, x0=angles + [0.0] * 10))

    status, err = tracked(capsys, folder / "rec.csv", "--init-std", "bias=0.03", "-o",
                          tmp_path / "b.csv")
    assert status == 0, err
    np.testing.assert_array_equal(load_estimate(tmp_path / "b.csv").mean,
                                  api_estimate(ARM5, recording, gyr_bias_std=0.03))


START_ERRORS = [
    (["--init-state", "0,0"], "--init-state: model 'arm5' has 5 joints (q1, q2, q3, q4, q5), "
     "got 2 angles"),
    (["--init-state", "0,0,0,0,0", "--init", "zero"], "leave out --init"),
    (["--init-std", "q=0.2"], "give q, dq and ddq together"),
    (["--init-std", "q=0.2,dq=1,ddq=5,q=1"], "q is given twice"),
    (["--init-std", "angle=0.2"], "expected KEY=STD with KEY one of q, dq, ddq, bias"),
    (["--init-std", "bias=0.1", "--gyr-bias-walk", "0"], "leaves out the bias states"),
]


@pytest.mark.parametrize("options, message", CHANNEL_ERRORS + NOISE_ERRORS + START_ERRORS)
def test_bad_options_exit_2_naming_the_mistake(session, capsys, options, message):
    folder, _ = session
    status, err = tracked(capsys, folder / "rec.csv", *options)
    assert status == 2
    assert err.startswith("limbtrack: error: ") or "usage:" in err, err
    assert message in err, err


# --- evaluate: gaps in the reference, orientation ---------------------------------------------


def test_evaluate_leaves_out_reference_gaps_and_scores_orientation(session, tmp_path, capsys):
    folder, recording = session
    estimate = track(ARM5, recording)
    est = tmp_path / "est.csv"
    save_estimate(est, estimate)
    rows = list(csv.reader((folder / "truth.csv").read_text().splitlines()))
    for row in rows[201:221]:  # an optical gap: all angles lost for 20 samples
        row[1:6] = [""] * 5
    with open(tmp_path / "truth.csv", "w", newline="") as f:
        csv.writer(f, lineterminator="\n").writerows(rows)

    assert main(["evaluate", str(est), "--truth", str(tmp_path / "truth.csv"), "--skip", "1",
                 "--orientation"]) == 0
    out = capsys.readouterr().out
    joints, orientation = out.split("\n\n")
    assert joints.splitlines()[-1] == (
        "(280 samples, first 1 s skipped, 20 reference samples with gaps left out)"
    )
    truth = load_truth(tmp_path / "truth.csv", ARM5, missing="skip")
    expected = evaluate_orientation(ARM5, estimate, truth, skip=1.0)
    assert orientation.strip() == str(expected)
    assert [line.split()[0] for line in orientation.splitlines()[2:4]] == ["upperarm", "forearm"]
    assert (expected.total > 0).all() and np.isfinite(expected.total).all()


def test_orientation_is_for_truth_files(capsys):
    assert main(["evaluate", "est.csv", "--reference", "trial.hdf5", "--orientation"]) == 2
    assert "--orientation goes with --truth" in capsys.readouterr().err


# --- several recordings ----------------------------------------------------------------------


def test_batch_reports_ignored_columns_and_gaps_per_file(session, tmp_path):
    folder, _ = session
    result = subprocess.run(
        [sys.executable, "-m", "limbtrack", "track", str(folder / "rec.csv"),
         str(folder / "gaps.csv"), "--no-mag", "--missing", "skip", "-o", str(tmp_path),
         "--jobs", "2"],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    lines = sorted(result.stderr.splitlines())
    name = "'arm5 without upperarm_mag, forearm_mag'"
    assert lines == sorted([
        f"limbtrack: warning: {folder / 'rec.csv'}: ignoring the columns upperarm_mag_x, "
        f"upperarm_mag_y, upperarm_mag_z, forearm_mag_x, forearm_mag_y, forearm_mag_z: model "
        f"{name} does not use them",
        f"limbtrack: warning: {folder / 'gaps.csv'}: ignoring the columns upperarm_mag_x, "
        f"upperarm_mag_y, upperarm_mag_z, forearm_mag_x, forearm_mag_y, forearm_mag_z: model "
        f"{name} does not use them",
        # The forearm magnetometer's gap is in a column the model does not read.
        f"limbtrack: {folder / 'gaps.csv'}: missing readings left out: upperarm_acc at 10 "
        "samples (of 400)",
    ])
    assert np.isfinite(load_estimate(tmp_path / "gaps.est.csv").mean).all()


def test_magnetometer_headings_keep_a_disturbance_off_the_arm(tmp_path, capsys):
    """A magnet near the forearm for 3 s: read as vectors that nothing tests the field drags
    the arm off by degrees; the default gate, or headings (`--magnetometer heading`) with
    their disturbance test, leave the burst out."""
    recording, truth = simulate(ARM5, "paper", duration=12.0, seed=4,
                                mag_disturbances=[("forearm", 6.0, 9.0, [0.5, -0.3, 0.4])])
    save_recording(tmp_path / "rec.csv", recording)
    errors = {}
    for name, options in {"ungated": ["--no-gate"], "vector": [],
                          "heading": ["--magnetometer", "heading"]}.items():
        out = tmp_path / f"{name}.csv"
        status, err = tracked(capsys, tmp_path / "rec.csv", *options, "-o", out)
        assert status == 0, err
        errors[name] = evaluate(load_estimate(out), truth, skip=5.0).rmse_deg.mean()
    assert errors["ungated"] > 1.0 and errors["vector"] < 0.3 and errors["heading"] < 0.3, errors
    status, err = tracked(capsys, tmp_path / "rec.csv", "--field-time-constant", "5")
    assert status == 2 and "--magnetometer heading" in err


def test_a_pause_is_re_acquired_and_said_with_its_line(tmp_path, capsys):
    recording, truth = simulate(ARM5, "paper", duration=8.0, seed=2)
    t = recording.t.copy()
    t[300:] += 3.0
    save_recording(tmp_path / "rec.csv", type(recording)(t, recording.z, recording.columns, ""))
    status, err = tracked(capsys, tmp_path / "rec.csv", "-o", tmp_path / "est.csv")
    assert status == 0, err
    assert "line 302 (t = 6.000 s, 3.010 s after the previous sample)" in err, err
    assert "posture re-fitted" in err
    estimate = load_estimate(tmp_path / "est.csv")
    after = estimate.t >= t[300] + 2.0
    error = np.degrees(np.abs(estimate.q[after] - truth.q[after]))
    assert np.sqrt(np.mean(error**2)) < 0.2


@pytest.mark.parametrize("rate, option, cause", [
    (100.0, ["--process-noise", "1e12"], "likely because of the process noise: a jerk density "
     "of 1e+12 rad^2/s^5 (default 50) spreads an angle by 2.24 rad over a step of 0.01 s"),
    (0.1, [], "likely because the samples are too far apart: a jerk density of 50 rad^2/s^5 "
     "spreads an angle by 500 rad over a step of 10 s"),
])
def test_a_re_fit_at_every_step_is_said_a_few_times_then_counted_with_its_cause(
    tmp_path, capsys, rate, option, cause
):
    recording, _ = simulate(ARM5, "paper", duration=300.0 if rate < 1 else 1.0, rate_hz=rate,
                            seed=2)
    n = len(recording)
    save_recording(tmp_path / "rec.csv", recording)
    status, err = tracked(capsys, tmp_path / "rec.csv", *option, "-o", tmp_path / "est.csv")
    assert status == 0, err
    lines = err.splitlines()
    assert len(lines) == 5, err
    for line, number in zip(lines[:3], (3, 4, 5), strict=True):
        assert f"rec.csv: line {number} (t = " in line and "posture re-fitted there" in line
    last = recording.t[-1]
    assert lines[3].endswith(f"rec.csv: posture re-fitted {n - 4} more times, from line 6 "
                             f"(t = {recording.t[4]:.3f} s) to line {n + 1} (t = {last:.3f} s)")
    assert (f"rec.csv: posture re-fitted at {n - 1} of the {n - 1} steps, {cause}, more than "
            "a fresh start's 0.1 rad; ") in lines[4], lines[4]
    # The same lines as the Python API's warnings.
    with pytest.warns(ReacquisitionWarning) as caught:
        track(ARM5, recording, params={"process_noise": 1e12} if option else None)
    name = recording.source or "<recording>"
    assert [f"limbtrack: warning: {w.message}".replace(name, str(tmp_path / "rec.csv"))
            for w in caught] == lines


def test_the_readings_left_out_are_counted_per_channel_and_cause(tmp_path, capsys):
    """Standard error says, per channel, how many readings the update left out: missing
    ones (test_missing_skip_tracks_through_gaps), a magnetometer's disturbance, the gate."""
    recording, _ = simulate(ARM5, "paper", duration=12.0, seed=4,
                            mag_disturbances=[("forearm", 6.0, 9.0, [0.5, -0.3, 0.4])])
    save_recording(tmp_path / "rec.csv", recording)
    status, err = tracked(capsys, tmp_path / "rec.csv", "--magnetometer", "heading",
                          "-o", tmp_path / "est.csv")
    assert status == 0, err
    line = next(x for x in err.splitlines() if "refused by the update" in x)
    disturbed = int(line.split("forearm_mag ")[1].split("disturbed ")[1].split(",")[0].split(")")[0])
    # The 3 s of the magnet at 100 Hz, give or take the edges where it is still weak.
    assert 250 <= disturbed <= 301 and "disturbed" in line and "upperarm" not in line, line
    status, err = tracked(capsys, tmp_path / "rec.csv", "--gate", "0.9", "-o", tmp_path / "g.csv")
    assert status == 0, err
    assert "gated" in next(x for x in err.splitlines() if "refused by the update" in x), err
