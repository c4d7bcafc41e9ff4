"""The formats by extension: CSV through pyarrow with the slow reader behind it for errors, and
Parquet, checked with pyarrow's own reader."""

import io
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

import limbtrack.io.formats.csv
import limbtrack.io.formats.mot
import limbtrack.io.formats.sto
from limbtrack import simulate
from limbtrack.cli import main
from limbtrack.io.formats import format_of
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.recording import (
    Estimate,
    Recording,
    load_estimate,
    load_recording,
    load_trajectory,
    load_truth,
    save_estimate,
    save_recording,
    save_truth,
)


@pytest.fixture(scope="module")
def simulated(arm5):
    recording, truth = simulate(arm5, "paper", duration=3.0, seed=4)
    z = recording.z.copy()
    # Awkward values and gaps: both formats must keep every bit of them.
    z[3, 2], z[4, 5], z[5, 6], z[6, 7] = 1 / 3, -0.0, 5e-324, 100.0
    z[10, 4] = np.nan
    rng = np.random.default_rng(0)
    n = len(truth)
    estimate = Estimate(truth.t, truth.mean, rng.uniform(0, 1, (n, 15)), truth.columns)
    return Recording(recording.t, z, recording.columns), truth, estimate


@pytest.fixture
def no_slow_reader(monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("the slow CSV reader was used")

    monkeypatch.setattr(limbtrack.io.formats.csv, "_read_slow", refuse)


def test_registry_by_extension():
    assert format_of("a.parquet") is format_of("B.PARQUET") is limbtrack.io.formats.parquet
    assert format_of("a.mot") is format_of("A.MOT") is limbtrack.io.formats.mot
    assert format_of("a.sto") is limbtrack.io.formats.sto
    for name in ("a.csv", "a.est", "-", "noextension"):
        assert format_of(name) is limbtrack.io.formats.csv


def bits(array):
    return np.ascontiguousarray(array).view(np.int64)


@pytest.mark.parametrize("extension", [".csv", ".parquet"])
def test_round_trips_are_exact(tmp_path, arm5, simulated, extension):
    recording, truth, estimate = simulated
    save_recording(tmp_path / f"rec{extension}", recording)
    save_truth(tmp_path / f"truth{extension}", truth)
    save_estimate(tmp_path / f"est{extension}", estimate)
    rec = load_recording(tmp_path / f"rec{extension}", arm5, missing="skip")
    np.testing.assert_array_equal(bits(rec.z), bits(recording.z))
    np.testing.assert_array_equal(bits(rec.t), bits(recording.t))
    back = load_truth(tmp_path / f"truth{extension}", arm5)
    np.testing.assert_array_equal(bits(back.mean), bits(truth.mean))
    est = load_estimate(tmp_path / f"est{extension}")
    np.testing.assert_array_equal(bits(est.mean), bits(estimate.mean))
    np.testing.assert_array_equal(bits(est.std), bits(estimate.std))


def test_parquet_and_csv_round_trips_give_identical_arrays(tmp_path, arm5, simulated):
    recording, truth, estimate = simulated
    loaded = {}
    for extension in (".csv", ".parquet"):
        save_recording(tmp_path / f"rec{extension}", recording)
        save_estimate(tmp_path / f"est{extension}", estimate)
        loaded[extension] = (
            load_recording(tmp_path / f"rec{extension}", arm5, missing="skip"),
            load_estimate(tmp_path / f"est{extension}", arm5),
        )
    (csv_rec, csv_est), (pq_rec, pq_est) = loaded[".csv"], loaded[".parquet"]
    assert csv_rec.columns == pq_rec.columns
    for a, b in [(csv_rec.t, pq_rec.t), (csv_rec.z, pq_rec.z), (csv_est.mean, pq_est.mean),
                 (csv_est.std, pq_est.std)]:
        np.testing.assert_array_equal(bits(a), bits(b))


def test_parquet_is_read_by_pyarrow(tmp_path, simulated):
    recording, truth, estimate = simulated
    save_recording(tmp_path / "rec.parquet", recording)
    save_estimate(tmp_path / "est.parquet", estimate)
    table = pq.read_table(tmp_path / "rec.parquet")
    assert table.column_names == ["t", *recording.columns]
    np.testing.assert_array_equal(bits(table.column("t").to_numpy()), bits(recording.t))
    np.testing.assert_array_equal(
        bits(np.column_stack([table.column(c).to_numpy() for c in recording.columns])),
        bits(recording.z),
    )
    table = pq.read_table(tmp_path / "est.parquet")
    assert table.column_names == [
        "t", *estimate.columns, *(c + "_std" for c in estimate.columns)
    ]
    np.testing.assert_array_equal(table.column("dq3_std").to_numpy(), estimate.std[:, 7])


def test_csv_cells_are_the_text_pyarrow_writes(tmp_path):
    # Doubles of every exponent (random bits), the edges of the plain-decimal range, zeros
    # and the non-finite: the core's writer lays each out as pyarrow's CSV writer does, and
    # pyarrow's reader gets each double back.
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    rng = np.random.default_rng(4)
    x = rng.integers(0, 2**63, size=(20000, 3), dtype=np.uint64).view(np.float64)
    x[~np.isfinite(x)] = 1.0
    edges = [0.0, -0.0, 1e-7, 1e-6, 9.99e-7, 1e9, 9999999999.0, 1e10, 100.0, 0.1, 5e-324,
             np.finfo(float).max, np.nan, np.inf, -np.inf, 1.5e-5, -123.456]
    x[: len(edges), 0] = edges
    x[:, 2] = rng.normal(scale=10.0 ** rng.integers(-12, 12, len(x)))
    save_table = limbtrack.io.formats.csv.table_writer
    with save_table(tmp_path / "ours.csv", ["t", "a", "b"]) as write:
        write(x[:, 0], x[:, 1:])
    table = pa.table({name: x[:, j] for j, name in enumerate(["t", "a", "b"])})
    sink = pa.BufferOutputStream()
    pa_csv.write_csv(table, sink, pa_csv.WriteOptions(include_header=False))
    ours = (tmp_path / "ours.csv").read_bytes().split(b"\n", 1)[1]
    assert ours == sink.getvalue().to_pybytes()
    back = pa_csv.read_csv(tmp_path / "ours.csv")
    read = np.column_stack([back.column(c).to_numpy() for c in ["t", "a", "b"]])
    finite = np.isfinite(x)
    np.testing.assert_array_equal(bits(read[finite]), bits(x[finite]))


def test_track_reads_and_writes_parquet_by_extension(tmp_path):
    rec, truth, est = (str(tmp_path / n) for n in ("rec.parquet", "truth.parquet", "est.parquet"))
    assert main(["simulate", "--duration", "2", "--seed", "3", "-o", rec, "--truth", truth]) == 0
    assert main(["track", rec, "-o", est, "--algorithm", "ukf"]) == 0
    assert pq.read_table(est).num_rows == pq.read_table(truth).num_rows == 200
    assert main(["track", rec, "-o", str(tmp_path / "est.csv"), "--algorithm", "ukf"]) == 0
    np.testing.assert_array_equal(
        load_estimate(est).mean, load_estimate(tmp_path / "est.csv").mean
    )


def test_fast_path_reads_what_is_written_and_stdin(tmp_path, arm5, simulated, no_slow_reader,
                                                   monkeypatch, capsys):
    recording, _, estimate = simulated
    save_recording(tmp_path / "rec.csv", recording)
    loaded = load_recording(tmp_path / "rec.csv", arm5, missing="skip")
    np.testing.assert_array_equal(loaded.lines, np.arange(2, len(recording) + 2))
    save_estimate("-", estimate)
    text = capsys.readouterr().out
    monkeypatch.setattr(sys, "stdin", io.StringIO(text))
    from_stdin = load_estimate("-", arm5)
    assert from_stdin.source == "<stdin>"
    np.testing.assert_array_equal(bits(from_stdin.std), bits(estimate.std))


def test_pyarrow_reads_the_csv_file_natively(tmp_path, arm5, simulated, monkeypatch):
    """pyarrow's CSV reader reads blocks ahead on threads of its own, even after the reader is
    left: from a Python file, such a thread releases the blocks it read at the interpreter's
    exit and aborts it (apache/arrow#34314); from a file of pyarrow's own, it holds nothing of
    Python's."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    inputs = []
    open_csv = pa_csv.open_csv

    def spy(input_file, *args, **kwargs):
        inputs.append(input_file)
        return open_csv(input_file, *args, **kwargs)

    monkeypatch.setattr(pa_csv, "open_csv", spy)
    path = tmp_path / "rec.csv"
    save_recording(path, simulated[0])
    from_file = load_recording(path, arm5, missing="skip")
    monkeypatch.setattr(sys, "stdin", io.StringIO(path.read_text()))
    from_stdin = load_recording("-", arm5, missing="skip")
    assert len(inputs) == 2
    assert all(isinstance(stream, pa.NativeFile) for stream in inputs)
    np.testing.assert_array_equal(bits(from_stdin.z), bits(from_file.z))


def test_writing_by_blocks_changes_no_byte(tmp_path, simulated, monkeypatch):
    _, _, estimate = simulated
    save_estimate(tmp_path / "whole.csv", estimate)
    monkeypatch.setattr(limbtrack.io.formats.csv, "BLOCK_ROWS", 7)
    save_estimate(tmp_path / "blocks.csv", estimate)
    assert (tmp_path / "blocks.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


@pytest.mark.parametrize("bad, problem", [
    ("abc", "'abc' is not a number"),
    ("", "empty cell"),
    ("inf", "value 'inf' is not finite"),
])
def test_a_bad_cell_is_located_after_the_fast_path(tmp_path, arm5, simulated, monkeypatch,
                                                   bad, problem):
    recording = simulated[0]
    path = tmp_path / "rec.csv"
    full = Recording(recording.t, np.nan_to_num(recording.z), recording.columns)
    save_recording(path, full)
    lines = path.read_text().splitlines()
    cells = lines[250].split(",")
    cells[13] = bad
    lines[250] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    fast_results = []
    fast = limbtrack.io.formats.csv._read_fast

    def spy(*args):
        # The rows pyarrow gave before it met the cell: none, the file is one batch.
        fast_results.append((yield from fast(*args)))
        return fast_results[-1]

    monkeypatch.setattr(limbtrack.io.formats.csv, "_read_fast", spy)
    with pytest.raises(RecordingError) as info:
        load_recording(path, arm5)
    assert fast_results == [0]
    column = recording.columns[12]
    assert (info.value.line, info.value.column) == (251, column)
    assert str(info.value).startswith(f"{path}: line 251, column 14 {column!r}: {problem}")


def test_parquet_errors_name_the_column(tmp_path, arm5, simulated):
    recording, truth, _ = simulated
    z = recording.z.copy()
    z[7, 3] = np.inf
    save_recording(tmp_path / "inf.parquet", Recording(recording.t, z, recording.columns))
    with pytest.raises(RecordingError) as info:
        load_recording(tmp_path / "inf.parquet", arm5, missing="skip")
    assert str(info.value).startswith(
        f"{tmp_path / 'inf.parquet'}: column 5 {recording.columns[3]!r}: value inf in row 8 "
        "is not finite"
    )
    with pytest.raises(RecordingError, match="missing 15 columns: q1, q2"):
        load_truth(tmp_path / "inf.parquet", arm5)
    t = recording.t.copy()
    t[5] = t[4]
    save_recording(tmp_path / "t.parquet", Recording(t, recording.z, recording.columns))
    with pytest.raises(RecordingError, match=r"in row 6 repeats the previous sample's t = "
                       r"0.04 \(row 5\)"):
        load_recording(tmp_path / "t.parquet", arm5, missing="skip")
    (tmp_path / "text.parquet").write_text("t,x\n0,1\n")
    with pytest.raises(RecordingError, match="not a Parquet file"):
        load_recording(tmp_path / "text.parquet", arm5)


def test_arrow_columns_keep_nulls_across_chunks_and_offsets():
    import pyarrow as pa

    from limbtrack.io.formats.table import from_arrow, to_arrow

    values = pa.array(np.arange(20.0), mask=np.arange(20) % 7 == 3)
    column = pa.chunked_array([values.slice(3, 10), values.slice(13, 7)])
    expected = np.where(np.arange(3, 20) % 7 == 3, np.nan, np.arange(3, 20.0))
    np.testing.assert_array_equal(from_arrow([column])[:, 0], expected)
    block = np.random.default_rng(0).standard_normal((5, 3))
    np.testing.assert_array_equal(bits(from_arrow(to_arrow(block, "abc").columns)), bits(block))


def test_opensim_files_are_not_read_back_nor_written_from_other_tables(tmp_path, arm5,
                                                                         simulated):
    """.mot and .sto are written for OpenSim (tests/test_opensim.py reads them with it);
    read back they would lack the rates and standard deviations."""
    recording, _, estimate = simulated
    path = str(tmp_path / "est.mot")
    save_estimate(path, estimate, model=arm5)
    for load in (load_estimate, load_truth, load_trajectory):
        with pytest.raises(RecordingError, match=r"est\.mot: a \.mot file is written for "
                           r"OpenSim and not read back.*\.csv or \.parquet"):
            load(path)
    with pytest.raises(ValueError, match=r"rec\.sto: .*write this table as \.csv or \.parquet"):
        save_recording(str(tmp_path / "rec.sto"), recording)
    with pytest.raises(ValueError, match=r"pass the model"):
        save_truth(str(tmp_path / "truth.sto"), estimate)
    assert not list(tmp_path.glob("*.sto"))
    assert main(["evaluate", path, "--truth", path]) == 2
