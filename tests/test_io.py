import io
import os
import stat
import subprocess
import sys
import warnings

import numpy as np
import pytest

from limbtrack import Model
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.recording import (
    Estimate,
    Recording,
    load_estimate,
    load_recording,
    load_truth,
    save_estimate,
    save_recording,
    save_truth,
)
from limbtrack.io.streams import open_output


@pytest.fixture
def columns(arm5):
    return list(arm5.measurement_columns())


def csv_text(header, rows):
    lines = [",".join(header)]
    lines += [",".join(str(v) for v in row) for row in rows]
    return "\n".join(lines) + "\n"


def valid_rows(n_rows, n_cols, rate=100.0):
    rng = np.random.default_rng(0)
    return [
        [repr(i / rate)] + [repr(float(v)) for v in rng.normal(size=n_cols)]
        for i in range(n_rows)
    ]


def write(tmp_path, text, name="rec.csv"):
    path = tmp_path / name
    path.write_text(text)
    return path


def load_error(path, model):
    with pytest.raises(RecordingError) as info:
        load_recording(path, model)
    message = str(info.value)
    assert message.startswith(str(path) + ": "), message
    return info.value, message


# --- valid input ---------------------------------------------------------------------------


def test_round_trip_is_exact(tmp_path, arm5, columns):
    rng = np.random.default_rng(7)
    n = 50
    # Epoch-like times and awkward values: shortest repr must still read back bit for bit.
    t = 1.7e9 + np.cumsum(rng.uniform(0.001, 0.02, n))
    z = rng.normal(scale=10.0, size=(n, len(columns)))
    z[0, 0] = 1 / 3
    z[1, 1] = -0.0
    z[2, 2] = 5e-324
    z[3, 3] = 1.7976931348623157e308
    z[4, 4] = 0.1 + 0.2
    recording = Recording(t, z, columns, "x")
    path = tmp_path / "rec.csv"
    save_recording(path, recording)
    loaded = load_recording(path, arm5)
    assert loaded.columns == columns
    assert loaded.source == str(path)
    assert loaded.t.tobytes() == t.tobytes()
    assert loaded.z.tobytes() == z.tobytes()
    assert path.read_text().splitlines()[0] == ",".join(["t", *columns])


def test_columns_in_any_order_are_put_in_model_order(tmp_path, arm5, columns):
    rows = valid_rows(5, len(columns))
    header = ["t", *columns]
    order = [0, *range(len(header) - 1, 0, -1)]
    shuffled_header = [header[i] for i in order]
    shuffled_rows = [[row[i] for i in order] for row in rows]
    loaded = load_recording(write(tmp_path, csv_text(shuffled_header, shuffled_rows)), arm5)
    expected = np.array(rows, dtype=float)
    assert loaded.columns == columns
    np.testing.assert_array_equal(loaded.t, expected[:, 0])
    np.testing.assert_array_equal(loaded.z, expected[:, 1:])


def test_t_need_not_be_first(tmp_path, arm5, columns):
    rows = valid_rows(3, len(columns))
    header = [*columns, "t"]
    rows = [[*row[1:], row[0]] for row in rows]
    loaded = load_recording(write(tmp_path, csv_text(header, rows)), arm5)
    np.testing.assert_array_equal(loaded.t, [0.0, 0.01, 0.02])


def test_reads_stdin_file_objects_bom_crlf_and_blank_lines(tmp_path, arm5, columns, monkeypatch):
    rows = valid_rows(4, len(columns))
    text = csv_text(["t", *columns], rows)
    expected = np.array(rows, dtype=float)

    monkeypatch.setattr(sys, "stdin", io.StringIO(text))
    from_stdin = load_recording("-", arm5)
    assert from_stdin.source == "<stdin>"
    np.testing.assert_array_equal(from_stdin.z, expected[:, 1:])

    from_text = load_recording(io.StringIO(text), arm5)
    np.testing.assert_array_equal(from_text.z, expected[:, 1:])

    awkward = ("\ufeff" + text.replace("\n", "\r\n") + "\r\n\r\n").encode()
    from_bytes = load_recording(io.BytesIO(awkward), arm5)
    np.testing.assert_array_equal(from_bytes.z, expected[:, 1:])

    path = tmp_path / "excel.csv"
    path.write_bytes(awkward)
    np.testing.assert_array_equal(load_recording(path, arm5).z, expected[:, 1:])


def test_large_recording_spans_several_blocks(tmp_path, arm5, columns):
    n = 20000
    rng = np.random.default_rng(3)
    recording = Recording(np.arange(n) / 100.0, rng.normal(size=(n, len(columns))), columns)
    path = tmp_path / "long.csv"
    save_recording(path, recording)
    loaded = load_recording(path, arm5)
    assert loaded.z.tobytes() == recording.z.tobytes()


def test_estimate_and_truth_round_trip(tmp_path, arm5):
    rng = np.random.default_rng(1)
    state = list(arm5.state_columns())
    n = 30
    t = np.arange(n) * 0.01
    estimate = Estimate(t, rng.normal(size=(n, 15)), rng.uniform(0, 1, (n, 15)), state)
    path = tmp_path / "est.csv"
    save_estimate(path, estimate)
    header = path.read_text().splitlines()[0].split(",")
    assert header == ["t", *state, *(c + "_std" for c in state)]

    for model in (arm5, None):
        loaded = load_estimate(path, model)
        assert loaded.columns == state
        assert loaded.mean.tobytes() == estimate.mean.tobytes()
        assert loaded.std.tobytes() == estimate.std.tobytes()
        np.testing.assert_array_equal(loaded.q, estimate.mean[:, :5])
        np.testing.assert_array_equal(loaded.dq, estimate.mean[:, 5:10])
        np.testing.assert_array_equal(loaded.ddq, estimate.mean[:, 10:])

    # An estimate serves as a reference: the std columns are then ignored.
    as_truth = load_truth(path)
    assert as_truth.std is None
    assert as_truth.mean.tobytes() == estimate.mean.tobytes()

    truth_path = tmp_path / "truth.csv"
    save_truth(truth_path, estimate)
    assert truth_path.read_text().splitlines()[0] == ",".join(["t", *state])
    truth = load_truth(truth_path, arm5)
    assert truth.mean.tobytes() == estimate.mean.tobytes()
    assert truth.joint_names == ["q1", "q2", "q3", "q4", "q5"]


def test_truth_columns_inferred_from_header_in_any_order(tmp_path):
    header = ["t", "ddelbow", "shoulder", "dshoulder", "elbow", "delbow", "ddshoulder"]
    rows = [[0.0, 6, 1, 3, 2, 4, 5], [0.5, 6, 1, 3, 2, 4, 5]]
    truth = load_truth(write(tmp_path, csv_text(header, rows), "truth.csv"))
    assert truth.columns == ["shoulder", "elbow", "dshoulder", "delbow", "ddshoulder", "ddelbow"]
    np.testing.assert_array_equal(truth.mean[0], [1, 2, 3, 4, 5, 6])


def test_to_pandas(arm5):
    pandas = pytest.importorskip("pandas")
    state = list(arm5.state_columns())
    estimate = Estimate([0.0, 0.1], np.ones((2, 15)), np.full((2, 15), 0.5), state)
    frame = estimate.to_pandas()
    assert isinstance(frame, pandas.DataFrame)
    assert list(frame.columns) == state + [c + "_std" for c in state]
    assert frame.index.name == "t"
    assert frame["q3_std"].tolist() == [0.5, 0.5]


# --- invalid input: every message names the file, the place and the fix ---------------------


def test_empty_file(tmp_path, arm5):
    _, message = load_error(write(tmp_path, ""), arm5)
    assert "empty" in message
    assert "header" in message


def test_header_only(tmp_path, arm5, columns):
    error, message = load_error(write(tmp_path, csv_text(["t", *columns], [])), arm5)
    assert "no data rows" in message
    assert error.line == 1


def test_missing_header(tmp_path, arm5, columns):
    text = csv_text(*[valid_rows(1, len(columns))[0], valid_rows(3, len(columns))])
    error, message = load_error(write(tmp_path, text), arm5)
    assert "line 1" in message
    assert "header" in message
    assert "t,upperarm_gyr_x" in message


def test_missing_columns_are_all_listed(tmp_path, arm5, columns):
    kept = [c for c in columns if not c.startswith("forearm_mag")]
    text = csv_text(["t", *kept], valid_rows(2, len(kept)))
    error, message = load_error(write(tmp_path, text), arm5)
    assert "line 1" in message
    assert "forearm_mag_x, forearm_mag_y, forearm_mag_z" in message
    assert "3 columns" in message


def test_missing_time_column(tmp_path, arm5, columns):
    text = csv_text(columns, [row[1:] for row in valid_rows(2, len(columns))])
    _, message = load_error(write(tmp_path, text), arm5)
    assert "missing column: t" in message


def test_unknown_sensor_is_named_with_the_models_sensors(tmp_path, arm5, columns):
    header = ["t", *columns, "hand_gyr_x"]
    text = csv_text(header, valid_rows(2, len(header) - 1))
    error, message = load_error(write(tmp_path, text), arm5)
    assert "'hand'" in message
    assert "upperarm, forearm" in message
    assert error.column == "hand_gyr_x"
    assert error.column_number == len(header)
    assert "line 1" in message


def test_column_that_is_no_measurement(tmp_path, arm5, columns):
    header = ["t", "temperature", *columns]
    text = csv_text(header, valid_rows(2, len(header) - 1))
    error, message = load_error(write(tmp_path, text), arm5)
    assert "'temperature' is not a measurement column" in message
    assert "column 2" in message
    assert "<sensor>_<gyr|acc|mag>_<x|y|z>" in message


def test_duplicate_column(tmp_path, arm5, columns):
    header = ["t", *columns, columns[4]]
    text = csv_text(header, valid_rows(2, len(header) - 1))
    _, message = load_error(write(tmp_path, text), arm5)
    assert f"column {columns[4]!r} appears twice (columns 6 and {len(header)})" in message
    assert "line 1" in message


def test_non_numeric_cell(tmp_path, arm5, columns):
    rows = valid_rows(5, len(columns))
    rows[3][4] = "abc"
    error, message = load_error(write(tmp_path, csv_text(["t", *columns], rows)), arm5)
    assert error.line == 5
    assert error.column == columns[3]
    assert f"line 5, column 5 {columns[3]!r}: 'abc' is not a number" in message


def test_empty_cell(tmp_path, arm5, columns):
    rows = valid_rows(5, len(columns))
    rows[1][2] = ""
    error, message = load_error(write(tmp_path, csv_text(["t", *columns], rows)), arm5)
    assert f"line 3, column 3 {columns[1]!r}: empty cell" in message


def test_first_bad_cell_in_file_order_is_reported(tmp_path, arm5, columns, monkeypatch):
    import limbtrack.io.formats.csv

    monkeypatch.setattr(limbtrack.io.formats.csv, "BLOCK_ROWS", 4)
    rows = valid_rows(12, len(columns))
    rows[9][18] = "x"
    rows[10][1] = "y"
    error, _ = load_error(write(tmp_path, csv_text(["t", *columns], rows)), arm5)
    assert (error.line, error.column) == (11, columns[17])


@pytest.mark.parametrize("bad", ["nan", "NaN", "inf", "-Infinity"])
def test_non_finite_value(tmp_path, arm5, columns, bad):
    rows = valid_rows(6, len(columns))
    rows[4][10] = bad
    error, message = load_error(write(tmp_path, csv_text(["t", *columns], rows)), arm5)
    assert f"line 6, column 11 {columns[9]!r}: value {bad!r} is not finite" in message


def test_time_going_backwards(tmp_path, arm5, columns):
    rows = valid_rows(6, len(columns))
    rows[3][0] = "0.015"
    error, message = load_error(write(tmp_path, csv_text(["t", *columns], rows)), arm5)
    assert "line 5" in message
    assert "t = 0.015 comes before the previous sample's t = 0.02 (line 4)" in message
    assert "strictly increasing" in message


def test_repeated_time(tmp_path, arm5, columns):
    rows = valid_rows(6, len(columns))
    rows[2][0] = rows[1][0]
    _, message = load_error(write(tmp_path, csv_text(["t", *columns], rows)), arm5)
    assert "line 4" in message
    assert "t = 0.01 repeats the previous sample's t = 0.01 (line 3)" in message


def test_times_far_apart_are_compared_without_numpys_warnings(tmp_path, arm5, columns):
    rows = valid_rows(6, len(columns))
    rows[0][0], rows[1][0] = "-1e308", "1e308"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, message = load_error(write(tmp_path, csv_text(["t", *columns], rows)), arm5)
    assert "line 4, column 1 't': time t = 0.02 comes before the previous sample's t = 1e+308 " \
        "(line 3)" in message


@pytest.mark.parametrize("change", ["drop", "add"])
def test_wrong_number_of_fields(tmp_path, arm5, columns, change):
    rows = valid_rows(4, len(columns))
    if change == "drop":
        rows[2] = rows[2][:-1]
    else:
        rows[2] = [*rows[2], "1.0"]
    error, message = load_error(write(tmp_path, csv_text(["t", *columns], rows)), arm5)
    n = len(columns) + (0 if change == "drop" else 2)
    assert f"line 4: {n} fields, but the header has {len(columns) + 1} columns" in message


def test_binary_file(tmp_path, arm5):
    path = tmp_path / "rec.csv"
    path.write_bytes(b"t,\xff\xfe\x00\x81\n")
    _, message = load_error(path, arm5)
    assert "UTF-8" in message


def test_a_file_without_line_ends_is_refused_at_its_first_megabyte(tmp_path):
    path = tmp_path / "rec.csv"
    with open(path, "wb") as f:
        for _ in range(40):
            f.write(b"0123456789abcdef" * (1 << 16))
    # A process of its own, for its peak memory: the 40 MiB line read whole would add at
    # least twice that (the bytes and the text).
    code = (
        "import resource, sys\n"
        "import limbtrack\n"
        "model = limbtrack.Model.builtin('arm5')\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "try:\n"
        "    limbtrack.load_recording(sys.argv[1], model)\n"
        "except limbtrack.RecordingError as e:\n"
        "    print(e)\n"
        "print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) // 1024)\n"
    )
    result = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    message, grown_mb = result.stdout.splitlines()
    assert message == (
        f"{path}: line 1: longer than 1,048,576 characters; a header or a row is far shorter: a "
        "file without line ends (a binary or damaged file) is no text table")
    assert int(grown_mb) < 16


def test_a_row_without_its_line_end_is_refused_at_its_first_megabyte(tmp_path, arm5, columns):
    path = write(tmp_path, csv_text(["t", *columns], valid_rows(3, len(columns))))
    with open(path, "a") as f:
        f.write("1" * (2 << 20))
    _, message = load_error(path, arm5)
    assert message.startswith(f"{path}: line 5: longer than 1,048,576 characters; ")


def test_many_unknown_columns_are_named_in_a_short_line(tmp_path, arm5, columns):
    names = ["t", *columns, *(f"x{i}" for i in range(100_000))]
    path = write(tmp_path, ",".join(names) + "\n" + ",".join("0" * len(names)) + "\n")
    _, message = load_error(path, arm5)
    assert message == (
        f"{path}: line 1, column {len(columns) + 2} 'x0': 'x0' is not a measurement column (nor "
        "are 'x1', 'x2', 'x3', 'x4', 'x5', 'x6', ..., 'x99999'); columns are 't' and "
        "'<sensor>_<gyr|acc|mag>_<x|y|z>'; remove or rename it")


def test_estimate_without_std_columns(tmp_path, arm5):
    state = list(arm5.state_columns())
    path = write(tmp_path, csv_text(["t", *state], [[0.0] * 16]), "est.csv")
    with pytest.raises(RecordingError, match=r"est\.csv: line 1: no standard deviation") as info:
        load_estimate(path, arm5)
    assert "load_truth" in str(info.value)


def test_truth_missing_state_columns(tmp_path, arm5):
    state = [c for c in arm5.state_columns() if c not in ("dq2", "ddq5")]
    path = write(tmp_path, csv_text(["t", *state], [[0.0] * 14]), "truth.csv")
    with pytest.raises(RecordingError, match=r"truth\.csv: line 1: missing 2 columns: dq2, ddq5"):
        load_truth(path, arm5)


def test_truth_without_state_columns(tmp_path):
    path = write(tmp_path, csv_text(["t", "a", "b"], [[0, 1, 2]]), "truth.csv")
    with pytest.raises(RecordingError, match=r"truth\.csv: line 1: no joint state columns"):
        load_truth(path)


# --- writing --------------------------------------------------------------------------------


def test_failed_write_leaves_existing_file_and_no_temporary(tmp_path):
    path = tmp_path / "out.csv"
    path.write_text("old\n")
    with pytest.raises(RuntimeError), open_output(path) as f:
        f.write("partial")
        raise RuntimeError("boom")
    assert path.read_text() == "old\n"
    assert os.listdir(tmp_path) == ["out.csv"]


def test_failed_write_creates_nothing(tmp_path):
    path = tmp_path / "new.csv"
    with pytest.raises(RuntimeError), open_output(path) as f:
        f.write("partial")
        raise RuntimeError("boom")
    assert os.listdir(tmp_path) == []


def test_output_gets_ordinary_permissions(tmp_path, columns):
    path = tmp_path / "rec.csv"
    save_recording(path, Recording([0.0], np.zeros((1, len(columns))), columns))
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~umask


def test_write_into_missing_directory_names_the_path(tmp_path, columns):
    path = tmp_path / "nowhere" / "rec.csv"
    with pytest.raises(FileNotFoundError) as info:
        save_recording(path, Recording([0.0], np.zeros((1, len(columns))), columns))
    assert info.value.filename == str(path)


@pytest.mark.skipif(not os.path.exists("/dev/full"), reason="needs /dev/full, a device that "
                    "is always full")
def test_a_full_device_is_named():
    result = subprocess.run([sys.executable, "-m", "limbtrack", "simulate", "--duration", "1",
                             "-o", "/dev/full"], capture_output=True, text=True, timeout=300)
    assert result.returncode == 2
    assert result.stderr == "limbtrack: error: /dev/full: No space left on device\n"


@pytest.mark.parametrize("name", ["rec.csv", "rec.parquet"])
def test_a_write_refused_by_the_system_names_the_output(tmp_path, name):
    # Past the file size limit a write fails as on a full disk, with an error of the system
    # that names no file.
    code = (
        "import resource, signal, sys\n"
        "signal.signal(signal.SIGXFSZ, signal.SIG_IGN)\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (20000, 20000))\n"
        "from limbtrack.cli import main\n"
        "sys.exit(main(['simulate', '--duration', '5', '-o', sys.argv[1]]))\n"
    )
    path = tmp_path / name
    result = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True,
                            text=True, timeout=300,
                            env={**os.environ, "PYTHONDONTWRITEBYTECODE": "1"})
    assert result.returncode == 2
    assert result.stderr == f"limbtrack: error: {path}: File too large\n"
    assert os.listdir(tmp_path) == []


def test_recording_shape_is_checked(columns):
    with pytest.raises(ValueError, match="shape"):
        Recording(np.zeros(3), np.zeros((3, 2)), columns)


# --- gaps and columns the model does not use -------------------------------------------------


def test_gaps_are_read_as_nan_with_missing_skip(tmp_path, arm5, columns):
    rows = valid_rows(6, len(columns))
    rows[2][5] = ""
    rows[3][7] = "NaN"
    rows[4][8] = " nan "
    path = write(tmp_path, csv_text(["t", *columns], rows))
    # By default a gap stays an error that points to the way to accept it.
    _, message = load_error(path, arm5)
    assert f"line 4, column 6 {columns[4]!r}: empty cell" in message
    assert "--missing skip" in message
    loaded = load_recording(path, arm5, missing="skip")
    gaps = np.argwhere(np.isnan(loaded.z)).tolist()
    assert gaps == [[2, 4], [3, 6], [4, 7]]
    assert np.isfinite(np.delete(loaded.z.ravel(), [2 * 18 + 4, 3 * 18 + 6, 4 * 18 + 7])).all()
    # A gap on one axis takes its whole channel (three axes) out of the update.
    assert loaded.missing_counts() == {columns[4][:-2]: 1, columns[6][:-2]: 2}


@pytest.mark.parametrize("bad", ["", "nan"])
def test_a_gap_in_time_is_an_error_even_with_missing_skip(tmp_path, arm5, columns, bad):
    rows = valid_rows(4, len(columns))
    rows[2][0] = bad
    error = load_error_with(write(tmp_path, csv_text(["t", *columns], rows)), arm5, "skip")
    assert (error.line, error.column) == (4, "t")
    assert "every sample needs a time t" in str(error)


def test_an_infinity_is_no_gap(tmp_path, arm5, columns):
    rows = valid_rows(4, len(columns))
    rows[1][3] = "inf"
    error = load_error_with(write(tmp_path, csv_text(["t", *columns], rows)), arm5, "skip")
    assert f"line 3, column 4 {columns[2]!r}: value 'inf' is not finite" in str(error)


def test_missing_must_be_error_or_skip(tmp_path, arm5, columns):
    path = write(tmp_path, csv_text(["t", *columns], valid_rows(2, len(columns))))
    with pytest.raises(ValueError, match="missing must be one of error, skip"):
        load_recording(path, arm5, missing="ignore")


def test_truth_with_gaps(tmp_path, arm5):
    state = list(arm5.state_columns())
    rows = [[repr(i / 100), *(["0.5"] * len(state))] for i in range(4)]
    rows[1][1:6] = ["", "nan", "", "", ""]
    path = write(tmp_path, csv_text(["t", *state], rows), "truth.csv")
    with pytest.raises(RecordingError, match="line 3, column 2 'q1': empty cell"):
        load_truth(path, arm5)
    truth = load_truth(path, arm5, missing="skip")
    assert np.isnan(truth.q[1]).all()
    assert np.isfinite(np.delete(truth.mean, 1, axis=0)).all()


def load_error_with(path, model, missing):
    with pytest.raises(RecordingError) as info:
        load_recording(path, model, missing=missing)
    return info.value


def test_unused_channel_columns_are_ignored_with_a_warning(tmp_path, columns):
    from limbtrack.body.spec import without_channels
    from limbtrack.io.recording import IgnoredColumnsWarning

    model = without_channels(Model.builtin("arm5"), ["forearm_mag", "upperarm_acc"])
    rows = valid_rows(3, len(columns))
    path = write(tmp_path, csv_text(["t", *columns], rows))
    with pytest.warns(IgnoredColumnsWarning) as caught:
        loaded = load_recording(path, model)
    assert len(caught) == 1
    assert str(caught[0].message) == (
        f"{path}: ignoring the columns upperarm_acc_x, upperarm_acc_y, upperarm_acc_z, "
        f"forearm_mag_x, forearm_mag_y, forearm_mag_z: model {model.name!r} does not use them"
    )
    assert loaded.columns == list(model.measurement_columns())
    kept = [1 + columns.index(c) for c in loaded.columns]
    np.testing.assert_array_equal(loaded.z, np.array(rows, dtype=float)[:, kept])


@pytest.mark.parametrize(
    "extra, fragment",
    [
        ("forearm_mgn_x", "'forearm_mgn_x' is not a measurement column"),
        ("forearm_mag_w", "'forearm_mag_w' is not a measurement column"),
        ("hand_mag_x", "has no sensor 'hand'"),
    ],
)
def test_typos_stay_errors_next_to_unused_channels(tmp_path, columns, extra, fragment):
    from limbtrack.body.spec import without_channels

    model = without_channels(Model.builtin("arm5"), ["forearm_mag"])
    header = ["t", *columns, extra]
    error, message = load_error(write(tmp_path, csv_text(header, valid_rows(2, 19))), model)
    assert fragment in message
    assert (error.line, error.column, error.column_number) == (1, extra, len(header))


def test_missing_channels_point_to_ignore(tmp_path, arm5, columns):
    kept = [c for c in columns if not c.startswith(("forearm_mag", "upperarm_acc_z"))]
    text = csv_text(["t", *kept], valid_rows(2, len(kept)))
    _, message = load_error(write(tmp_path, text), arm5)
    assert message.endswith(
        "; or track without those channels: --ignore upperarm_acc,forearm_mag "
        "(without_channels in Python)"
    )
