"""Tracking a file a chunk at a time (``limbtrack.tracking.pipeline.track_file``, what ``limbtrack
track REC -o OUT`` runs) against the whole recording in memory: the same estimate file, byte
for byte in CSV, the same warnings and the same errors, for a bad cell wherever it is."""

import re
import warnings

import numpy as np
import pytest

import limbtrack
import limbtrack.io.formats.parquet
from limbtrack import Model, RecordingError, TrackerParams, load_recording, save_estimate, track
from limbtrack.cli import main
from limbtrack.io.recording import Recording, recording_blocks, save_recording
from limbtrack.tracking.checks import ReadingChecks, check_readings
from limbtrack.tracking.pipeline import missing_note, track_file

pq = pytest.importorskip("pyarrow.parquet")

ARM5 = Model.builtin("arm5")
#: 30 s at 100 Hz: some four of the CSV reader's blocks and two of the tracker's chunks.
DURATION = 30.0


@pytest.fixture(scope="module")
def recording():
    return limbtrack.simulate(ARM5, "paper", duration=DURATION, seed=4)[0]


@pytest.fixture(autouse=True)
def parquet_batches(monkeypatch):
    """Parquet read in batches of 700 rows, so that a short file has several, as the CSV
    reader's blocks of 256 kB are some 730 rows."""
    monkeypatch.setattr(limbtrack.io.formats.parquet, "BLOCK_ROWS", 700)


def _with_gaps(recording):
    """A dropout of the forearm sensor's magnetometer for a second, across a chunk's end,
    and single empty cells."""
    z = recording.z.copy()
    first = recording.columns.index("forearm_mag_x")
    z[1950:2050, first : first + 3] = np.nan
    z[[10, 700, 2999], [0, 5, 13]] = np.nan
    return Recording(recording.t, z, recording.columns)


def _with_pause(recording):
    """Two pauses: 3 s after sample 1500 and 0.5 s after sample 2200."""
    t = recording.t.copy()
    t[1500:] += 3.0
    t[2200:] += 0.5
    return Recording(t, recording.z, recording.columns)


def _clipped(recording):
    """The forearm gyroscope clipped at 80 % of its range."""
    z = recording.z.copy()
    first = recording.columns.index("forearm_gyr_x")
    limit = 0.8 * np.abs(z[:, first + 2]).max()
    z[:, first : first + 3] = np.clip(z[:, first : first + 3], -limit, limit)
    return Recording(recording.t, z, recording.columns)


#: What is tracked: the recording as it is or changed, and the settings.
CASES = {
    "defaults": (None, {}),
    "free base": (None, {"free_base": True}),
    "no bias states": (None, {"gyr_bias_walk": 0.0}),
    "gaps skipped": (_with_gaps, {"missing": "skip"}),
    "pauses": (_with_pause, {}),
    "clipped channel": (_clipped, {}),
    "fixed lag": (None, {"lag": 0.1}),
}


def _in_memory(source, output, algorithm, params):
    """Today's whole-recording path: read it all, track it, write it all."""
    recording = load_recording(source, ARM5, missing=params.missing or "error")
    save_estimate(output, track(ARM5, recording, algorithm, params))


def _caught(action):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        action()
    return [(w.category, str(w.message)) for w in caught]


@pytest.mark.parametrize("extension", [".csv", ".parquet"])
@pytest.mark.parametrize("case", CASES)
@pytest.mark.parametrize("algorithm", ["ukf", "s2s1", "s2s1s2"])
def test_a_streamed_estimate_is_the_whole_recordings(tmp_path, recording, extension, case,
                                                     algorithm):
    change, options = CASES[case]
    source = tmp_path / f"rec{extension}"
    save_recording(source, change(recording) if change else recording)
    params = TrackerParams(**options)
    streamed, whole = tmp_path / f"streamed{extension}", tmp_path / f"whole{extension}"
    notes = []
    streamed_warnings = _caught(
        lambda: track_file(ARM5, source, streamed, algorithm, params, notes=notes.append)
    )
    assert _caught(lambda: _in_memory(source, whole, algorithm, params)) == streamed_warnings
    if extension == ".csv":
        assert streamed.read_bytes() == whole.read_bytes()
    else:
        assert pq.read_table(streamed).equals(pq.read_table(whole))
    assert len(pq.read_table(streamed) if extension == ".parquet"
               else limbtrack.load_estimate(streamed, ARM5)) == len(recording)
    note = missing_note(load_recording(source, ARM5, missing=params.missing or "error"))
    assert notes == ([note] if note else [])
    if case == "gaps skipped":
        assert "forearm_mag at 100 samples" in note
    if case == "clipped channel":
        assert any("forearm_gyr sits at exactly" in m for _, m in streamed_warnings)
    if case == "pauses":
        assert any("posture re-fitted there" in m for _, m in streamed_warnings)


def test_the_command_line_streams_the_same_file(tmp_path, recording):
    source = tmp_path / "rec.csv"
    save_recording(source, _with_gaps(recording))
    assert main(["track", str(source), "-o", str(tmp_path / "est.csv"),
                 "--missing", "skip", "--lag", "0.05"]) == 0
    _in_memory(source, tmp_path / "whole.csv", None, TrackerParams(missing="skip", lag=0.05))
    assert (tmp_path / "est.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


def test_a_batch_streams_each_file_the_same(tmp_path, recording, capsys):
    folder = tmp_path / "recordings"
    folder.mkdir()
    save_recording(folder / "gaps.csv", _with_gaps(recording))
    save_recording(folder / "clipped.csv", _clipped(recording))
    assert main(["track", str(folder), "-o", str(tmp_path / "out"), "--missing", "skip",
                 "--jobs", "1"]) == 0
    err = capsys.readouterr().err
    assert f"{folder / 'gaps.csv'}: missing readings left out: " in err
    assert "forearm_gyr sits at exactly its largest |value|" in err
    for name in ("gaps", "clipped"):
        _caught(lambda name=name: _in_memory(folder / f"{name}.csv", tmp_path / f"{name}.csv",
                                             None, TrackerParams(missing="skip")))
        assert ((tmp_path / "out" / f"{name}.est.csv").read_bytes()
                == (tmp_path / f"{name}.csv").read_bytes())


def test_a_file_is_read_a_block_at_a_time(tmp_path, recording):
    for name in ("rec.csv", "rec.parquet"):
        save_recording(tmp_path / name, recording)
        blocks = list(recording_blocks(tmp_path / name, ARM5))
        assert len(blocks) >= 4 and max(len(b) for b in blocks) <= 1000
        whole = load_recording(tmp_path / name, ARM5)
        np.testing.assert_array_equal(np.concatenate([b.z for b in blocks]), whole.z)
        np.testing.assert_array_equal(np.concatenate([b.t for b in blocks]), whole.t)


def test_a_blank_line_deep_in_a_file_hands_over_to_the_slow_reader(tmp_path, recording):
    source = tmp_path / "rec.csv"
    save_recording(source, recording)
    lines = source.read_text().splitlines()
    source.write_text("\n".join([*lines[:2500], "", *lines[2500:]]) + "\n")
    read = load_recording(source, ARM5)
    np.testing.assert_array_equal(read.z, recording.z)
    assert list(read.lines[2498:2500]) == [2500, 2502]
    blocks = list(recording_blocks(source, ARM5))
    assert len(blocks) >= 4
    np.testing.assert_array_equal(np.concatenate([b.lines for b in blocks]), read.lines)
    track_file(ARM5, source, tmp_path / "streamed.csv")
    _in_memory(source, tmp_path / "whole.csv", None, TrackerParams())
    assert (tmp_path / "streamed.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


def _broken_csv(tmp_path, recording, line, column, text):
    source = tmp_path / "rec.csv"
    save_recording(source, recording)
    lines = source.read_text().splitlines()
    cells = lines[line - 1].split(",")
    cells[column] = text
    lines[line - 1] = ",".join(cells)
    source.write_text("\n".join(lines) + "\n")
    return source


def _errors_alike(tmp_path, source, params=None, strict=False):
    """The streamed error, which must be the whole recording's, and nothing written."""
    params = params or TrackerParams()
    output = tmp_path / ("est" + source.suffix)
    with pytest.raises(RecordingError) as whole:
        recording = load_recording(source, ARM5, missing=params.missing or "error")
        track(ARM5, recording, "s2s1", params, strict=strict)
    with pytest.raises(RecordingError) as streamed:
        track_file(ARM5, source, output, "s2s1", params, strict=strict)
    assert str(streamed.value) == str(whole.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == [source.name]
    return str(streamed.value)


@pytest.mark.parametrize("text, problem", [
    ("abc", "'abc' is not a number"),
    ("", "empty cell"),
    ("inf", "value 'inf' is not finite"),
    ("1e300", "value 1e+300 is beyond any physical reading"),
])
def test_a_bad_cell_deep_in_a_file_is_named_with_its_line_and_column(tmp_path, recording,
                                                                     text, problem):
    # Line 2700: past the first chunk of the tracker and the first blocks of the reader.
    source = _broken_csv(tmp_path, recording, 2700, 14, text)
    column = recording.columns[13]
    message = _errors_alike(tmp_path, source)
    assert message.startswith(f"{source}: line 2700, column ")
    assert f"{column!r}: {problem}" in message


def test_a_bad_cell_is_named_before_a_sample_out_of_order_earlier(tmp_path, recording):
    t = recording.t.copy()
    t[2100] = t[2099]
    source = _broken_csv(tmp_path, Recording(t, recording.z, recording.columns), 2900, 3, "x")
    assert "line 2900" in _errors_alike(tmp_path, source)
    save_recording(source, Recording(t, recording.z, recording.columns))
    message = _errors_alike(tmp_path, source)
    assert "line 2102" in message and "repeats the previous sample's t" in message


def test_parquet_errors_deep_in_a_file_name_the_row(tmp_path, recording):
    z, t = recording.z.copy(), recording.t.copy()
    z[2500, 4] = np.inf
    source = tmp_path / "rec.parquet"
    save_recording(source, Recording(recording.t, z, recording.columns))
    assert "value inf in row 2501 is not finite" in _errors_alike(
        tmp_path, source, TrackerParams(missing="skip"))
    t[2300] = t[2299] - 1.0
    save_recording(source, Recording(t, recording.z, recording.columns))
    assert "in row 2301 comes before the previous sample's t" in _errors_alike(tmp_path, source)
    # The first sample of a batch (rows 2101 to 2800) against the last of the one before.
    t = recording.t.copy()
    t[2100] = t[2099]
    save_recording(source, Recording(t, recording.z, recording.columns))
    assert "in row 2101 repeats the previous sample's t" in _errors_alike(tmp_path, source)
    assert "(row 2100)" in _errors_alike(tmp_path, source)


def test_strict_fails_alike_and_writes_nothing(tmp_path, recording):
    source = tmp_path / "rec.csv"
    save_recording(source, _clipped(recording))
    (tmp_path / "est.csv").write_text("an earlier estimate\n")
    with pytest.raises(RecordingError) as streamed:
        track_file(ARM5, source, tmp_path / "est.csv", strict=True)
    with pytest.raises(RecordingError) as whole:
        track(ARM5, load_recording(source, ARM5), strict=True)
    assert str(streamed.value) == str(whole.value)
    assert re.search(r"forearm_gyr sits at exactly its largest \|value\|", str(whole.value))
    assert (tmp_path / "est.csv").read_text() == "an earlier estimate\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["est.csv", "rec.csv"]


@pytest.mark.parametrize("size", [1, 2, 3, 731])
def test_the_checks_a_block_at_a_time_find_what_they_find_at_once(recording, size):
    z = _clipped(recording).z
    first = recording.columns.index("upperarm_acc_x")
    z[:, first : first + 3] /= 9.81
    z[:, 0:3] = z[0, 0:3]
    for length, lines in ((len(z), np.arange(2, len(z) + 2)), (len(z) - 1, None), (15, None)):
        whole = Recording(recording.t[:length], z[:length], recording.columns, "rec.csv",
                          lines if lines is None else lines[:length])
        blocks = [Recording(whole.t[a : a + size], whole.z[a : a + size], whole.columns,
                            whole.source, None if lines is None else whole.lines[a : a + size])
                  for a in range(0, length, size)]
        checks = ReadingChecks(ARM5)
        for block in blocks:
            checks.add(block)
        found = checks.findings(lambda blocks=blocks: blocks)
        expected = check_readings(ARM5, whole)
        assert found == expected
        assert {f.channel for f in found} == (
            {"upperarm_gyr", "upperarm_acc", "forearm_gyr"} if length > 20 else {"upperarm_acc"})


def test_the_error_is_the_one_of_the_passes_one_after_the_other(tmp_path, recording):
    # The tracking pass runs beside the checks' pass and meets line 302 long before the
    # checks reach line 2900: the error is still the one the whole recording gives.
    z = recording.z.copy()
    z[300, recording.columns.index("forearm_acc_x")] = 1e100
    absurd = Recording(recording.t, z, recording.columns)
    source = _broken_csv(tmp_path, absurd, 2900, 3, "x")
    assert "line 2900" in _errors_alike(tmp_path, source)
    save_recording(source, absurd)
    assert "line 302" in _errors_alike(tmp_path, source)
