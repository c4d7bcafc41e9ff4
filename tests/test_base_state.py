"""A free base's state in the estimate: its columns beside the joints', honest against the
simulator's truth, kept by every writer and reader, given to OpenSim as the pelvis
translation, and drawn by the view; a fixed base and older files without any of it."""

import re
import subprocess
import sys

import numpy as np
import pytest

from limbtrack import Estimate, Model, load_estimate, load_model, load_truth, simulate, track
from limbtrack.body.model import default_algorithm
from limbtrack.body.spec import model_from_spec, model_spec
from limbtrack.cli import main
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.recording import (
    BASE_COLUMNS,
    load_trajectory,
    save_estimate,
    save_recording,
    save_truth,
)
from limbtrack.tracking.pipeline import track_arrays, track_file

BODY = load_model("upper-body")
ARM5 = load_model("arm5")
#: ``limbtrack simulate``'s base motion for a body: [peak m, highest Hz].
WALK = [0.2, 0.8]


@pytest.fixture(scope="module")
def carried():
    """upper-body carried about, its truth, and its estimate on the model's free base."""
    recording, truth = simulate(BODY, "random", duration=12.0, seed=1, base_motion=WALK)
    return recording, truth, track(BODY, recording)


def within_3_std(estimate, truth):
    """The share of samples after the first second, over the three axes, whose base position
    lies within 3 reported standard deviations of the truth's."""
    after = estimate.t >= 1.0
    error = (estimate.base_position - truth.base_position)[after]
    return float(np.mean(np.abs(error) <= 3.0 * estimate.base_std[after, :3]))


def test_the_simulated_truth_holds_the_base_it_moved():
    _, still = simulate(BODY, "random", duration=1.0)
    assert still.base is None
    _, truth = simulate(BODY, "random", duration=1.0, base_motion=WALK)
    assert truth.base.shape == (len(truth), 9) and truth.state_columns[-9:] == list(BASE_COLUMNS)
    # Velocity and acceleration are the position's derivatives.
    step = np.diff(truth.t)[:, None]
    np.testing.assert_allclose(np.diff(truth.base[:, :3], axis=0) / step,
                               (truth.base[1:, 3:6] + truth.base[:-1, 3:6]) / 2, atol=2e-3)
    np.testing.assert_allclose(np.diff(truth.base[:, 3:6], axis=0) / step,
                               (truth.base[1:, 6:] + truth.base[:-1, 6:]) / 2, atol=2e-2)


@pytest.mark.parametrize("model, seed, params", [
    ("upper-body", 1, {}),
    ("upper-body", 1, {"smooth": True}),
    ("full-body", 2, {}),
])
def test_the_estimated_base_is_within_3_std_of_the_truth(model, seed, params):
    model = load_model(model)
    recording, truth = simulate(model, "random", duration=12.0, seed=seed, base_motion=WALK)
    estimate = track(model, recording, params=params)
    assert estimate.columns == list(model.state_columns())
    assert estimate.base.shape == estimate.base_std.shape == (len(recording), 9)
    # Measured: every sample of upper-body's seeds 1-10 and of 8 of full-body's seeds 1-9
    # within 3 std (full-body's seed 1 83 %, seed 4 97 %), the position's std some 0.23 m.
    assert within_3_std(estimate, truth) >= 0.9


def test_a_fixed_base_has_no_base_columns(carried, tmp_path):
    recording, _, _ = carried
    estimate = track(BODY, recording, params={"free_base": False})
    assert estimate.base is None and estimate.base_std is None
    save_estimate(tmp_path / "est.csv", estimate)
    header = (tmp_path / "est.csv").read_text().splitlines()[0].split(",")
    assert not set(header) & {*BASE_COLUMNS, *(c + "_std" for c in BASE_COLUMNS)}
    assert load_estimate(tmp_path / "est.csv", BODY).base is None


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_csv_and_parquet_keep_the_base(carried, tmp_path, suffix):
    _, truth, estimate = carried
    path = tmp_path / f"est{suffix}"
    save_estimate(path, estimate)
    for model in (BODY, None):
        back = load_estimate(path, model)
        assert back.columns == estimate.columns
        np.testing.assert_array_equal(back.base, estimate.base)
        np.testing.assert_array_equal(back.base_std, estimate.base_std)
        np.testing.assert_array_equal(back.mean, estimate.mean)
    save_truth(tmp_path / f"truth{suffix}", truth)
    np.testing.assert_array_equal(load_truth(tmp_path / f"truth{suffix}", BODY).base, truth.base)
    assert load_trajectory(tmp_path / f"truth{suffix}").std is None


def test_the_file_puts_the_base_after_the_joints_and_its_std_last(carried, tmp_path):
    _, _, estimate = carried
    save_estimate(tmp_path / "est.csv", estimate)
    header = (tmp_path / "est.csv").read_text().splitlines()[0].split(",")
    state = [*BODY.state_columns(), *BASE_COLUMNS]
    assert header == ["t", *state, *(c + "_std" for c in state)]
    frame = estimate.to_pandas()
    assert list(frame.columns) == header[1:]
    np.testing.assert_array_equal(estimate.column("dbase_y"), estimate.base[:, 4])


def test_every_writer_writes_the_base(carried, tmp_path):
    recording, _, estimate = carried
    save_recording(tmp_path / "rec.csv", recording)
    save_estimate(tmp_path / "whole.csv", estimate)
    # The tracking pass that writes as it goes, beside the checks' pass: the same bytes.
    track_file(BODY, tmp_path / "rec.csv", tmp_path / "streamed.csv")
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()
    columns = track_arrays(BODY, recording.t, recording.z, default_algorithm(BODY))
    header = (tmp_path / "whole.csv").read_text().splitlines()[0].split(",")
    assert list(columns) == header
    np.testing.assert_array_equal(columns["base_z_std"], estimate.base_std[:, 2])


def test_old_files_and_partial_base_columns(carried, tmp_path):
    _, _, estimate = carried
    old = Estimate(estimate.t, estimate.mean, estimate.std, estimate.columns)
    save_estimate(tmp_path / "old.csv", old)
    assert load_estimate(tmp_path / "old.csv", BODY).base is None
    frame = estimate.to_pandas().drop(columns=["ddbase_z", "ddbase_z_std"])
    frame.to_csv(tmp_path / "partial.csv")
    with pytest.raises(RecordingError, match="missing column: ddbase_z"):
        load_estimate(tmp_path / "partial.csv", BODY)
    with pytest.raises(ValueError, match="base_std must be given with base"):
        Estimate(estimate.t, estimate.mean, estimate.std, estimate.columns, None, estimate.base)


@pytest.mark.parametrize("name", ["base_x", "dbase_y", "base_z_std", "ddbase_x_std"])
def test_a_joint_named_like_a_base_column_is_refused(name):
    text = ARM5.to_toml().replace('name = "q5"', f'name = "{name}"')
    text = text.replace('frame = "q5"', f'frame = "{name}"')
    with pytest.raises(ValueError, match=rf"joint '{name}': its column \w+ is one of a free "
                                         r"base's \(base_x, base_y"):
        Model.from_toml(text)


def test_the_command_line_writes_the_base_columns(tmp_path, capsys):
    rec, truth = tmp_path / "rec.csv", tmp_path / "truth.csv"
    assert main(["simulate", "--model", "upper-body", "--scenario", "random", "--duration", "2",
                 "-o", str(rec), "--truth", str(truth)]) == 0
    assert load_truth(truth, BODY).base is not None
    for flag, has_base in (("--free-base", True), ("--fixed-base", False)):
        out = tmp_path / f"{flag}.csv"
        assert main(["track", str(rec), "--model", "upper-body", flag, "-o", str(out)]) == 0
        assert (load_estimate(out, BODY).base is not None) == has_base
    capsys.readouterr()


# ---------------------------------------------------------------------------------------------
# OpenSim


@pytest.fixture(scope="module")
def opensim():
    opensim = pytest.importorskip("opensim", reason="opensim reads the files under test")
    # OpenSim would log every step into opensim.log in the working directory.
    opensim.Logger.removeFileSink()
    opensim.Logger.setLevelString("warn")
    return opensim


def test_mot_read_by_opensim_has_the_pelvis_translation(carried, tmp_path, opensim):
    _, _, estimate = carried
    path = str(tmp_path / "est.mot")
    save_estimate(path, estimate, model=BODY)
    table = opensim.TimeSeriesTable(path)
    labels = list(table.getColumnLabels())
    assert labels == [*BODY.opensim_coordinates, "pelvis_tx", "pelvis_ty", "pelvis_tz"]
    values = table.getMatrix().to_numpy()
    np.testing.assert_array_equal(values[:, : BODY.n_joints], np.degrees(estimate.q))
    # upper-body's base axes are down, forward, right; OpenSim's ground x forward, y up,
    # z right: metres, not degrees, whatever inDegrees says of the rotations.
    assert model_spec(BODY)["base"]["axes"] == ["down", "forward", "right"]
    x, y, z = estimate.base_position.T
    np.testing.assert_array_equal(values[:, BODY.n_joints :], np.column_stack([y, -x, z]))
    assert opensim.Storage(path).getSize() == len(estimate)


def test_mot_maps_other_base_axes_and_refuses_what_it_cannot(carried, tmp_path, opensim):
    _, _, estimate = carried
    spec = model_spec(BODY)
    # The same base turned about the vertical: its y now points left, its z forward.
    spec["base"]["axes"] = ["down", "left", "forward"]
    turned = model_from_spec(spec)
    save_estimate(tmp_path / "turned.mot", estimate, model=turned)
    # The table owns the matrix's memory: it is kept while the matrix is read.
    table = opensim.TimeSeriesTable(str(tmp_path / "turned.mot"))
    values = table.getMatrix().to_numpy()
    x, y, z = estimate.base_position.T
    np.testing.assert_array_equal(values[:, BODY.n_joints :], np.column_stack([z, -x, -y]))
    del spec["base"]["axes"]
    with pytest.raises(ValueError, match=r"declare them in the model file, e\.g\. \[base\] axes"):
        save_estimate(tmp_path / "none.mot", estimate, model=model_from_spec(spec))
    spec = model_spec(BODY)
    spec["joint"][0]["opensim_coordinate"] = "pelvis_ty"
    with pytest.raises(ValueError, match="names a joint's coordinate 'pelvis_ty'"):
        save_estimate(tmp_path / "taken.mot", estimate, model=model_from_spec(spec))
    # An orientation table holds quaternions only: the same columns with a base or without.
    save_estimate(tmp_path / "est.sto", estimate, model=BODY)
    orientations = opensim.TimeSeriesTableQuaternion(str(tmp_path / "est.sto"))
    assert list(orientations.getColumnLabels()) == [s + "_imu" for s in BODY.sensor_names]


# ---------------------------------------------------------------------------------------------
# The view


def test_the_view_carries_the_body_with_its_base(carried, tmp_path):
    chunk = pytest.importorskip("rerun.chunk", reason="the 3D view needs rerun-sdk")
    from limbtrack.body.orientation import sensor_pose

    _, truth, estimate = carried
    save_estimate(tmp_path / "est.csv", estimate)
    save_truth(tmp_path / "truth.csv", truth)
    out = tmp_path / "est.rrd"
    result = subprocess.run(
        [sys.executable, "-m", "limbtrack", "view", tmp_path / "est.csv", "--truth",
         tmp_path / "truth.csv", "--save", out],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    static, moving = {}, {}
    for c in chunk.RrdReader(out).stream():
        (static if c.is_static else moving).setdefault(c.entity_path, []).append(
            c.to_record_batch())
    assert {"/world/base/estimate/base_path", "/world/base/truth/base_path"} <= set(static)
    position, _ = sensor_pose(BODY, estimate.q, "rupperarm")
    translations = np.array([
        row[0]
        for batch in moving["/world/base/estimate/rupperarm"]
        for name in batch.schema.names if name.endswith("translation")
        for row in batch.column(name).to_pylist()
    ])
    np.testing.assert_allclose(translations, position + estimate.base_position, atol=1e-5)


def test_the_figure_draws_the_base_path(carried, tmp_path):
    pytest.importorskip("matplotlib")
    from limbtrack.live.view import chain_geometry

    _, truth, estimate = carried
    save_estimate(tmp_path / "est.csv", estimate)
    save_truth(tmp_path / "truth.csv", truth)
    result = subprocess.run(
        [sys.executable, "-m", "limbtrack", "view", tmp_path / "est.csv", "--truth",
         tmp_path / "truth.csv", "--figure", tmp_path / "chain.png", "--instants", "2"],
        capture_output=True, text=True, timeout=300,
    )
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "chain.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    still = chain_geometry(BODY, estimate.t[:3], estimate.q[:3])
    moved = chain_geometry(BODY, estimate.t[:3], estimate.q[:3], estimate.base_position[:3])
    np.testing.assert_allclose(moved.points - still.points,
                               np.repeat(estimate.base_position[:3, None], still.points.shape[1],
                                         axis=1))


def test_the_documented_columns_are_the_cores():
    from pathlib import Path

    text = (Path(__file__).parent.parent / "docs" / "formats.md").read_text()
    assert re.search(r"`base_x`, `base_y`, `base_z`", text)
    assert list(BASE_COLUMNS) == [f"{p}base_{a}" for p in ("", "d", "dd") for a in "xyz"]
