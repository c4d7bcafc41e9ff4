"""`limbtrack track` over several recordings or a folder of them."""


import pytest

from conftest import SEEDS
from helpers import run
from limbtrack import load_estimate
from limbtrack.tracking.batch import expand_inputs, output_paths


@pytest.fixture(scope="module")
def single(recordings, tmp_path_factory):
    """The estimate of each good recording tracked on its own, the reference."""
    folder = tmp_path_factory.mktemp("single")
    for seed in SEEDS:
        result = run("track", recordings / f"walk{seed}.csv", "-o", folder / f"walk{seed}.csv")
        assert result.returncode == 0, result.stderr
    return folder


def test_a_folder_goes_on_past_a_bad_file_and_reports_it(recordings, single, tmp_path):
    out = tmp_path / "estimates"
    result = run("track", recordings, "-o", out, "--jobs", 2)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    # One line per file: the bad one on stderr with file, line, column and reason.
    assert result.stderr.strip() == (
        f"limbtrack: error: {recordings / 'broken.csv'}: line 6, column 4 'upperarm_gyr_z': "
        "'oops' is not a number; every cell must be a decimal number such as 0.25 or -1.5e-3"
    )
    lines = result.stdout.splitlines()
    assert lines[-1] == f"3 of 4 recordings tracked; failed: {recordings / 'broken.csv'}"
    for seed in SEEDS:
        source, output = recordings / f"walk{seed}.csv", out / f"walk{seed}.est.csv"
        line = next(line for line in lines if line.startswith(f"{source} -> "))
        assert line.startswith(f"{source} -> {output}: 200 samples (2.0 s) in ")
        # Tracked in a worker, the estimate is the one a single-file run writes.
        assert output.read_text() == (single / f"walk{seed}.csv").read_text()
    assert sorted(p.name for p in out.iterdir()) == [f"walk{s}.est.csv" for s in SEEDS]


def test_estimates_beside_the_recordings_are_not_read_back_as_recordings(recordings, tmp_path):
    folder = tmp_path / "day"
    folder.mkdir()
    for seed in SEEDS[:2]:
        (folder / f"walk{seed}.csv").write_text((recordings / f"walk{seed}.csv").read_text())
    for _ in range(2):
        result = run("track", folder, "--algorithm", "ukf")
        assert result.returncode == 0, result.stderr
        assert result.stdout.splitlines()[-1] == "2 of 2 recordings tracked"
    assert sorted(p.name for p in folder.iterdir()) == [
        "walk1.csv", "walk1.est.csv", "walk2.csv", "walk2.est.csv"
    ]
    estimate = load_estimate(folder / "walk1.est.csv")
    assert len(estimate) == 200 and (estimate.std > 0).all()


def test_files_and_a_missing_one(recordings, tmp_path):
    missing = tmp_path / "absent.csv"
    result = run("track", recordings / "walk1.csv", missing, "-o", tmp_path / "out",
                 "--suffix", ".ukf.csv", "--algorithm", "ukf")
    assert result.returncode == 2
    assert result.stderr == f"limbtrack: error: {missing}: No such file or directory\n"
    assert (tmp_path / "out" / "walk1.ukf.csv").exists()
    assert result.stdout.splitlines()[-1] == f"1 of 2 recordings tracked; failed: {missing}"


def test_a_single_recording_with_a_suffix_is_written_beside_it(recordings, tmp_path):
    source = tmp_path / "walk3.csv"
    source.write_text((recordings / "walk3.csv").read_text())
    result = run("track", source, "--suffix", "_est.csv")
    assert result.returncode == 0, result.stderr
    assert (tmp_path / "walk3_est.csv").exists()


@pytest.mark.parametrize(("args", "message"), [
    (["-", "{rec}/walk1.csv"], "standard input ('-') is tracked only on its own"),
    (["{rec}/walk1.csv", "{rec}/walk2.csv", "-o", "-"], "give -o DIR"),
    (["{rec}/walk1.csv", "--suffix", "sub/x.csv"], "is not a file name ending"),
    (["{rec}/walk1.csv", "--suffix", ""], "is not a file name ending"),
    (["{rec}/walk1.csv", "{rec}/walk2.csv", "-o", "{rec}/walk1.csv"], "Not a directory"),
    (["{rec}/walk1.csv", "--suffix", ".csv"], "would overwrite a recording"),
    (["{rec}", "--jobs", "0"], "'0' is not at least 1"),
])
def test_refused_before_any_work(recordings, args, message):
    before = sorted(p.name for p in recordings.iterdir())
    result = run("track", *(a.format(rec=recordings) for a in args))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert message in result.stderr, result.stderr
    assert sorted(p.name for p in recordings.iterdir()) == before


def test_folder_expansion(tmp_path):
    for name in ("b.csv", "a.CSV", "a.est.csv", "c.txt"):
        (tmp_path / name).write_text("")
    (tmp_path / "sub.csv").mkdir()
    assert expand_inputs([str(tmp_path), "x.csv"], ".est.csv") == [
        str(tmp_path / "a.CSV"), str(tmp_path / "b.csv"), "x.csv"
    ]
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(ValueError, match="the folder has no .csv recordings"):
        expand_inputs([str(empty)], ".est.csv")


def test_a_folder_s_files_that_are_not_recordings_are_skipped_with_a_note(recordings, tmp_path):
    folder = tmp_path / "day"
    (folder / "calib").mkdir(parents=True)
    for name in ("walk1.csv", "calib/still.csv", "walk3_calib.csv"):
        (folder / name).write_text((recordings / "walk1.csv").read_text())
    (folder / "truth.csv").write_text("t,q1,q2,dq1,dq2,ddq1,ddq2\n0,0,0,0,0,0,0\n")
    (folder / "upper.csv").write_text("t,sternum_gyr_x,sternum_gyr_y,sternum_gyr_z\n0,0,0,0\n")
    out = tmp_path / "out"
    result = run("track", folder, "--glob", "**/*.csv", "--exclude", "*_calib.csv", "-o", out)
    assert result.returncode == 0, result.stderr
    assert result.stderr.splitlines() == [
        f"limbtrack: skipping {folder / 'truth.csv'}: its columns are the joint states of a "
        "truth or an estimate (q1, dq1, ...), not readings",
        f"limbtrack: skipping {folder / 'upper.csv'}: it has no column of model 'arm5'",
    ]
    assert result.stdout.splitlines()[-1] == "2 of 2 recordings tracked"
    assert sorted(p.name for p in out.iterdir()) == ["still.est.csv", "walk1.est.csv"]


def test_folder_selection_by_glob_and_exclude(tmp_path):
    from limbtrack import Model

    arm5 = Model.builtin("arm5")
    header = "t," + ",".join(arm5.measurement_columns()) + "\n"
    for name in ("a.csv", "b.csv", "a.parquet.txt", "truth.csv"):
        (tmp_path / name).write_text(header)
    (tmp_path / "truth.csv").write_text("t,q1,dq1,ddq1\n")
    notes: list[str] = []
    folder = str(tmp_path)
    assert expand_inputs([folder], ".est.csv", arm5, "?.csv", note=notes.append) == [
        str(tmp_path / "a.csv"), str(tmp_path / "b.csv")
    ]
    assert notes == []
    assert expand_inputs([folder], ".est.csv", arm5, exclude=["b*"], note=notes.append) == [
        str(tmp_path / "a.csv")
    ]
    assert notes == [f"skipping {tmp_path / 'truth.csv'}: its columns are the joint states of "
                     "a truth or an estimate (q1, dq1, ...), not readings"]
    with pytest.raises(ValueError, match="no file of the folder matches --glob '\\*.mat'"):
        expand_inputs([folder], ".est.csv", arm5, "*.mat")
    with pytest.raises(ValueError, match="nothing left to track of the 3 files found: 2 left out "
                       "by --exclude, 1 not recordings of model 'arm5'"):
        expand_inputs([folder], ".est.csv", arm5, exclude=["a.csv", "b.csv"])


def test_two_recordings_of_the_same_name_do_not_share_an_estimate(tmp_path):
    assert output_paths(["d1/rec.csv", "d2/rec.csv"], None, ".est.csv") == [
        "d1/rec.est.csv", "d2/rec.est.csv"
    ]
    with pytest.raises(ValueError, match="d1/rec.csv and d2/rec.csv would both be written"):
        output_paths(["d1/rec.csv", "d2/rec.csv"], str(tmp_path), ".est.csv")
