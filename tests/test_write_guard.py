"""Every command that writes refuses, before any work, a path the system would not open as the
file it reads as (``..`` after a missing folder or a file, a trailing slash, a folder that
does not exist), an output that is one of its inputs (recording, model, mapping, truth,
estimate, trial) and two outputs that are one file: the exit status is 2, the message names
the path, and no file or folder of the working folder changes."""

import os
import shutil

import numpy as np
import pytest

from limbtrack import Model, Recording, load_recording
from limbtrack.cli import main
from limbtrack.io.recording import save_recording
from vendor_exports import mt_files

UPPERARM, FOREARM = "MT_012005D6_009-001_00B421E6.txt", "MT_012005D6_009-001_00B421ED.txt"


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """A working folder with every kind of input the writing commands read."""
    folder = tmp_path_factory.mktemp("inputs")
    model = Model.builtin("arm5")
    (folder / "m.toml").write_text(model.to_toml())
    m, r = str(folder / "m.toml"), str(folder / "r.csv")
    assert main(["simulate", "--model", m, "--duration", "2", "--seed", "1", "-o", r,
                 "--truth", str(folder / "truth.csv")]) == 0
    assert main(["track", r, "--model", m, "-o", str(folder / "est.csv")]) == 0
    assert main(["simulate", "--model", m, "--scenario", "static", "--duration", "1",
                 "-o", str(folder / "still.csv")]) == 0
    recording = load_recording(folder / "r.csv", model)
    # Field directions all round, for the magnetometer's ellipsoid fit.
    sphere = recording.z.copy()
    rng = np.random.default_rng(0)
    for i, column in enumerate(recording.columns):
        if column.endswith("_mag_x"):
            directions = rng.normal(size=(len(recording), 3))
            sphere[:, i : i + 3] = directions / np.linalg.norm(directions, axis=1)[:, None]
    save_recording(folder / "sphere.csv", Recording(recording.t, sphere, recording.columns))
    assert {p.name for p in mt_files(folder, recording).values()} == {UPPERARM, FOREARM}
    columns = "\n".join(f'{c} = "{c}"' for c in model.measurement_columns())
    (folder / "map.toml").write_text(f'[time]\ncolumn = "t"\nunit = "s"\n\n[columns]\n{columns}\n')
    (folder / "in").mkdir()
    save_recording(folder / "in" / "a.csv", recording)
    shutil.copy(folder / "m.toml", folder / "in" / "a.toml")
    (folder / "trials").mkdir()
    (folder / "trials" / "t.hdf5").write_bytes(b"not read before the output is checked")
    (folder / "afile").write_text("a file, not a folder\n")
    return folder


@pytest.fixture
def workdir(template, tmp_path, monkeypatch):
    work = tmp_path / "work"
    shutil.copytree(template, work)
    monkeypatch.chdir(work)
    return work


def snapshot(folder):
    """Every file's bytes and every folder under ``folder``."""
    found = {}
    for root, dirs, files in os.walk(folder):
        for name in dirs:
            found[os.path.relpath(os.path.join(root, name), folder)] = "<folder>"
        for name in files:
            path = os.path.join(root, name)
            with open(path, "rb") as f:
                found[os.path.relpath(path, folder)] = f.read()
    return found


#: Each writing command: its arguments with "{}" for the output, and the input file an output
#: resolved lexically would land on.
WRITERS = {
    "track": (["track", "r.csv", "--model", "m.toml", "-o", "{}"], "r.csv"),
    "track-batch": (["track", "in/a.csv", "--suffix", ".csv", "--model", "m.toml", "-o", "{}"],
                    "in"),
    "angles": (["angles", "truth.csv", "--model", "m.toml", "-o", "{}"], "truth.csv"),
    "convert": (["convert", f"upperarm={UPPERARM}", f"forearm={FOREARM}", "--model", "m.toml",
                 "-o", "{}"], UPPERARM),
    "gyro-bias": (["calibrate", "gyro-bias", "still.csv", "--model", "m.toml", "-o", "{}"],
                  "still.csv"),
    "mag": (["calibrate", "mag", "sphere.csv", "--model", "m.toml", "-o", "{}"], "sphere.csv"),
    "field": (["calibrate", "field", "r.csv", "--model", "m.toml", "--rest", "0:0.5",
               "--write-model", "{}"], "r.csv"),
    "mounting": (["calibrate", "mounting", "r.csv", "--model", "m.toml", "--sensor", "forearm",
                  "--npose", "0:0.5", "--tpose", "1:1.5", "--write-model", "{}"], "r.csv"),
    "view-save": (["view", "est.csv", "--model", "m.toml", "--truth", "truth.csv", "--save",
                   "{}"], "est.csv"),
    "view-figure": (["view", "est.csv", "--model", "m.toml", "--truth", "truth.csv", "--figure",
                     "{}"], "truth.csv"),
    # simulate reads no recording: r.csv stands for any file that is there.
    "simulate": (["simulate", "--model", "m.toml", "--duration", "1", "-o", "{}"], "r.csv"),
    "simulate-truth": (["simulate", "--model", "m.toml", "--duration", "1", "-o", "new.csv",
                        "--truth", "{}"], "r.csv"),
    "live": (["live", "--lsl-in", "absent-imu", "--lsl-out", "absent-arm", "--model", "m.toml",
              "--timeout", "0.1", "--view-save", "{}"], "r.csv"),
    "benchmark": (["benchmark", "broad", "trials", "--out", "{}"], "trials/t.hdf5"),
    "experiment": (["experiment", "synthetic", "--runs", "1", "--duration", "1", "--estimators",
                    "ukf", "--output-dir", "{}"], "out"),
    "experiment-figures": (["experiment", "synthetic", "--runs", "1", "--duration", "1",
                            "--estimators", "ukf", "--figures", "{}"], "out"),
}

#: Path forms of the input a writer's output lands on, as the system resolves them.
FORMS = {
    "missing-dotdot": "sub/../{}",
    "file-dotdot": "afile/../{}",
    "trailing-slash": "{}/",
    "missing-folder": "nodir/{}",
}

#: Commands whose output is a folder, where a trailing slash is how one names it, and which
#: create a missing one.
FOLDERS = {"track-batch", "experiment", "experiment-figures"}

#: Inputs as the output, by name: the model (which a calibration may update, below), the
#: truth a view draws, the recording a calibration reads.
AS_OUTPUT = {
    "m.toml": [w for w, (args, _) in WRITERS.items()
               if "m.toml" in args and w not in ("field", "mounting", "track-batch")],
    "truth.csv": ["view-save", "view-figure"],
    "r.csv": ["field", "mounting"],
}


def cases():
    for writer, (_, target) in WRITERS.items():
        for form, pattern in FORMS.items():
            if writer in FOLDERS and form in ("trailing-slash", "missing-folder"):
                continue
            yield pytest.param(writer, pattern.format(target), id=f"{writer}-{form}")
    for name, writers in AS_OUTPUT.items():
        for writer in writers:
            yield pytest.param(writer, name, id=f"{writer}-{name}")
    for form in ("missing-dotdot", "file-dotdot"):
        yield pytest.param("field", FORMS[form].format("m.toml"), id=f"field-model-{form}")


@pytest.mark.parametrize(("writer", "output"), list(cases()))
def test_a_writer_refuses_and_changes_nothing(workdir, capsys, writer, output):
    args, _ = WRITERS[writer]
    before = snapshot(workdir)
    status = main([output if a == "{}" else a for a in args])
    err = capsys.readouterr().err
    assert status == 2, err
    assert output in err, err
    assert "Traceback" not in err
    assert snapshot(workdir) == before


#: More commands with an input or another output as an output, and the path to be named.
OTHER_CASES = {
    "convert-mapping": (["convert", "r.csv", "--mapping", "map.toml", "--model", "m.toml",
                         "-o", "map.toml"], "map.toml"),
    "track-batch-model": (["track", "in/a.csv", "--model", "in/a.toml", "--suffix", ".toml"],
                          "in/a.toml"),
    "track-batch-file-named-folder": (["track", "in", "--model", "m.toml", "-o", "new.csv"],
                                      "new.csv"),
    "view-two-outputs": (["view", "est.csv", "--model", "m.toml", "--save", "v.rrd",
                          "--figure", "v.rrd"], "v.rrd"),
    "simulate-two-outputs": (["simulate", "--model", "m.toml", "--duration", "1", "-o",
                              "s.csv", "--truth", "./s.csv"], "s.csv"),
    "field-recording-as-model": (["calibrate", "field", "r.csv", "--model", "r.csv", "--rest",
                                  "0:0.5", "--write-model", "r.csv"], "r.csv"),
}


@pytest.mark.parametrize("case", OTHER_CASES)
def test_an_input_or_another_output_is_refused(workdir, capsys, case):
    args, named = OTHER_CASES[case]
    before = snapshot(workdir)
    status = main(args)
    err = capsys.readouterr().err
    assert status == 2, err
    assert named in err, err
    assert snapshot(workdir) == before


@pytest.mark.parametrize("step", ["field", "mounting"])
def test_a_calibration_may_update_its_model_file_in_place(workdir, capsys, step):
    args, _ = WRITERS[step]
    before = (workdir / "m.toml").read_text()
    assert main([a if a != "{}" else "m.toml" for a in args]) == 0, capsys.readouterr().err
    after = (workdir / "m.toml").read_text()
    assert after != before
    Model.from_toml(after)


@pytest.mark.parametrize("form", FORMS)
def test_the_write_itself_refuses_what_the_system_would_not_open(workdir, form):
    target = FORMS[form].format("r.csv")
    before = snapshot(workdir)
    recording = load_recording("in/a.csv", Model.builtin("arm5"))
    with pytest.raises(OSError) as caught:
        save_recording(target, recording)
    assert caught.value.filename == target
    assert snapshot(workdir) == before
