"""Failures end in an error that names what is wrong and where, never in a panic, a
traceback or the loss of a whole batch."""

import multiprocessing
import os
import signal
import subprocess
import time

import numpy as np
import pytest

import limbtrack
from helpers import LIMBTRACK
from limbtrack import Recording, RecordingError, Tracker, load_model, save_recording
from limbtrack.body.spec import model_spec
from limbtrack.cli import main
from limbtrack.tracking.batch import output_paths, track_files


@pytest.fixture(scope="module")
def model():
    return load_model("arm5")


@pytest.fixture(scope="module")
def recording(model):
    return limbtrack.simulate(model, "paper", duration=8.0, seed=3)[0]


def model_toml(model, **changes):
    spec = model_spec(model)
    spec.update(changes)
    from limbtrack.body.spec import _to_toml

    return _to_toml(spec)


@pytest.mark.parametrize("key", ["gravity", "field"])
def test_a_zero_gravity_or_field_is_refused_when_the_model_loads(model, tmp_path, capsys, key):
    path = tmp_path / "m.toml"
    path.write_text(model_toml(model, **{key: [0.0, 0.0, 0.0]}))
    with pytest.raises(ValueError, match=rf"m.toml: {key} = \[0.0, 0.0, 0.0\] has no usable "
                       r"length.*give"):
        load_model(str(path))
    rec = tmp_path / "rec.csv"
    save_recording(rec, limbtrack.simulate(model, "paper", duration=1.0)[0])
    assert main(["track", str(rec), "--model", str(path), "-o", str(tmp_path / "e.csv")]) == 2
    assert "has no usable length" in capsys.readouterr().err


def test_an_overflowing_norm_or_unbounded_range_is_refused(model):
    with pytest.raises(ValueError, match="gravity"):
        limbtrack.Model.from_toml(model_toml(model, gravity=[1e200, 0.0, 0.0]))
    spec = model_spec(model)
    spec["joint"][0]["range_deg"] = [-1e308, 1e308]
    from limbtrack.body.spec import _to_toml

    with pytest.raises(ValueError, match="range_deg"):
        limbtrack.Model.from_toml(_to_toml(spec))


def test_no_rust_panic_reaches_python(model):
    # Readings whose sum overflows leave the posture fit without a finite candidate, which
    # panicked in the core; whatever the core does with them, Python gets a ValueError.
    tracker = Tracker(model)
    t = np.arange(5) * 0.01
    with pytest.raises(ValueError) as caught:
        tracker.run(t, np.full((5, 18), 1e308))
    assert type(caught.value).__name__ != "PanicException"
    if "internal error" in str(caught.value):
        with pytest.raises(ValueError, match="make a new one"):
            tracker.run(t + 1.0, np.zeros((5, 18)))


def test_an_absurd_reading_names_file_line_and_channel(model, recording, tmp_path):
    z = recording.z.copy()
    z[498, recording.columns.index("upperarm_gyr_y")] = 1e300
    path = tmp_path / "rec.csv"
    save_recording(path, Recording(recording.t, z, recording.columns))
    rec = limbtrack.load_recording(path, model)
    with pytest.raises(RecordingError) as caught:
        limbtrack.track(model, rec)
    e = caught.value
    assert (e.source, e.line, e.column) == (str(path), 500, "upperarm_gyr_y")
    assert "beyond any physical reading" in str(e)


def test_a_sample_the_tracker_refuses_is_named_by_its_line(model, recording, tmp_path):
    z = recording.z.copy()
    z[300, recording.columns.index("forearm_acc_x")] = 1e100
    path = tmp_path / "rec.csv"
    save_recording(path, Recording(recording.t, z, recording.columns))
    rec = limbtrack.load_recording(path, model)
    with pytest.raises(RecordingError) as caught:
        limbtrack.track(model, rec, check=False)
    message = str(caught.value)
    assert message.startswith(f"{path}: line 302: ")
    assert "sample 300" not in message
    assert "forearm_acc reads" in message


def test_a_semicolon_separated_file_says_the_separator_looks_wrong(model, recording, tmp_path):
    path = tmp_path / "rec.csv"
    save_recording(path, recording)
    path.write_text(path.read_text().replace(",", ";"))
    with pytest.raises(RecordingError, match="holds semicolons: the separator looks wrong"):
        limbtrack.load_recording(path, model)


def test_an_interrupt_while_the_arrays_are_read_stays_an_interrupt(model):
    """Ctrl-C during the conversion of a tracker's input is the user's, not a bad argument
    (it once came out as a TypeError naming the parameter, and a live session exited 1)."""
    class Interrupting:
        def __array__(self, dtype=None, copy=None):
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        Tracker(model).run(Interrupting(), np.zeros((3, 18)))
    with pytest.raises(KeyboardInterrupt):
        Tracker(model).run(np.arange(3.0), Interrupting())


def test_type_errors_name_the_parameter(model, recording):
    with pytest.raises(TypeError, match=r"parameter 'model' must be a Model \(limbtrack.load_"):
        limbtrack.track("arm5", recording)
    with pytest.raises(TypeError, match="parameter 'recording'"):
        limbtrack.track(model, "rec.csv")
    with pytest.raises(TypeError, match="parameter 'params'"):
        limbtrack.track(model, recording, params=5)
    with pytest.raises(TypeError, match="parameter 'z'"):
        Tracker(model).run(np.arange(3.0), "readings")
    with pytest.raises(TypeError, match=r"parameter 't'.*2"):
        Tracker(model).run(np.zeros((3, 2)), np.zeros((3, 18)))
    with pytest.raises(TypeError, match="parameter 'gyr_noise'"):
        limbtrack.TrackerParams(gyr_noise="0.1")
    # Integers are numbers: converted, not refused.
    mean, _ = Tracker(model).run(np.arange(3), np.ones((3, 18), dtype=int))
    assert mean.shape == (3, 15)


@pytest.fixture(scope="module")
def batch(model, tmp_path_factory):
    folder = tmp_path_factory.mktemp("batch")
    sources = []
    for seed in range(6):
        path = folder / f"rec{seed}.csv"
        save_recording(path, limbtrack.simulate(model, "paper", duration=40.0, seed=seed)[0])
        sources.append(str(path))
    return sources


def test_a_killed_worker_costs_no_file(model, batch, tmp_path):
    outputs = output_paths(batch, str(tmp_path), ".est.csv")
    before = set(multiprocessing.active_children())
    results = []
    killed = None
    for result in track_files(batch, outputs, model, jobs=2):
        results.append(result)
        if killed is None:
            # Killed the moment its result is in, the worker that sent it may hold no file
            # yet, and the other may have just finished its own: the kill would then cost
            # nothing to retry. A worker's temporary output is there while it holds a file,
            # so the kill waits until both are, and then ends a worker that holds one.
            deadline = time.monotonic() + 60
            while len(list(tmp_path.glob(".*.tmp"))) < 2 and time.monotonic() < deadline:
                time.sleep(0.001)
            workers = [c for c in multiprocessing.active_children() if c not in before]
            killed = workers[0].pid
            os.kill(killed, signal.SIGKILL)
    assert killed is not None
    assert sorted(r.source for r in results) == sorted(batch)
    assert all(r.ok for r in results), [r.error for r in results]
    # The files the workers held, and any whose result the broken pool lost, went again.
    retried = [r for r in results if any("worker process died" in n for n in r.notes)]
    assert retried
    assert all(os.path.exists(o) for o in outputs)


def test_a_terminated_batch_leaves_no_temporary_file(batch, tmp_path):
    child = subprocess.Popen(
        [*LIMBTRACK, "track", *batch, "-o", str(tmp_path), "--jobs", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    # Once one estimate is written, the other worker is tracking or writing its file.
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not any(tmp_path.iterdir()):
        time.sleep(0.005)
    child.send_signal(signal.SIGTERM)
    _, err = child.communicate(timeout=120)
    assert child.returncode == 128 + signal.SIGTERM, err
    assert "Traceback" not in err
    time.sleep(0.5)
    left = [p.name for p in tmp_path.iterdir()]
    assert not [name for name in left if name.endswith(".tmp")]
    assert len(left) < len(batch)
