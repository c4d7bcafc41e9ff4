"""Cohorts on a cluster: `limbtrack track DIR --scheduler ADDRESS` on a local Dask cluster
gives the local batch's files and reports, `Model` pickles through its TOML, and
`track_arrays` serves loops of one's own."""

import pickle
import re
from pathlib import Path

import numpy as np
import pytest

import limbtrack
from conftest import SEEDS
from helpers import run
from limbtrack import Model, simulate

DOCS = Path(__file__).resolve().parent.parent / "docs" / "cohorts.md"


MY_ARM = Model.builtin("arm5").to_toml().replace('name = "arm5"', 'name = "my_arm"')


def test_a_model_pickles_through_its_toml():
    model = Model.from_toml(MY_ARM)
    data = pickle.dumps(model)
    # What crosses to a worker is the TOML text, whole.
    assert model.to_toml().encode() in data
    again = pickle.loads(data)
    assert isinstance(again, Model) and again.to_toml() == model.to_toml()
    assert again.name == "my_arm"
    recording, _ = simulate(model, "paper", duration=2.0, seed=5)
    a = limbtrack.track(model, recording)
    b = limbtrack.track(again, recording)
    assert np.array_equal(a.mean, b.mean) and np.array_equal(a.std, b.std)


def test_track_arrays_is_track_on_arrays():
    model = Model.builtin("arm5")
    recording, _ = simulate(model, "paper", duration=2.0, seed=6)
    estimate = limbtrack.track(model, recording, "ukf", {"gyr_noise": 0.02})
    out = limbtrack.track_arrays(model, recording.t, recording.z, "ukf", {"gyr_noise": 0.02})
    assert list(out) == ["t", *estimate.columns, *(c + "_std" for c in estimate.columns)]
    assert np.array_equal(out["t"], estimate.t)
    for j, column in enumerate(estimate.columns):
        assert np.array_equal(out[column], estimate.mean[:, j])
        assert np.array_equal(out[column + "_std"], estimate.std[:, j])
    # Columns in another order are named.
    order = list(reversed(recording.columns))
    shuffled = limbtrack.track_arrays(model, recording.t, recording.z[:, ::-1], "ukf",
                                      {"gyr_noise": 0.02}, columns=order)
    assert np.array_equal(shuffled["q1"], out["q1"])


def _unaligned(values):
    """A copy of ``values`` that starts one byte into its buffer, as a Dask worker is
    handed small arrays."""
    values = np.ascontiguousarray(values, dtype=np.float64)
    buffer = np.zeros(values.nbytes + 1, dtype=np.uint8)
    copy = np.frombuffer(buffer.data, np.float64, values.size, offset=1).reshape(values.shape)
    copy[...] = values
    assert not copy.flags["ALIGNED"]
    return copy


def test_arrays_that_start_at_any_byte_are_tracked():
    model = Model.builtin("arm5")
    recording, truth = simulate(model, "paper", duration=1.0, seed=8)
    out = limbtrack.track_arrays(model, _unaligned(recording.t), _unaligned(recording.z))
    assert np.array_equal(out["q1"], limbtrack.track(model, recording).q[:, 0])
    tracker = limbtrack.Tracker(model, "ukf")
    mean, _ = tracker.run(_unaligned(recording.t), _unaligned(recording.z))
    again, _ = limbtrack.Tracker(model, "ukf").run(recording.t, recording.z)
    assert np.array_equal(mean, again)
    readings = model.measure(_unaligned(truth.q), _unaligned(truth.dq), _unaligned(truth.ddq))
    assert np.array_equal(readings, model.measure(truth.q, truth.dq, truth.ddq))


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed", reason="the cluster tests need "
                                      "dask.distributed (pip install 'limbtrack[cluster]')")
    # Worker processes, as on a real cluster: the model and settings cross by pickle.
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as local:
        yield local


def _lines(text):
    # The seconds each file took differ from run to run; the rest is the report.
    return sorted(re.sub(r" in [0-9.]+ s$", "", line) for line in text.splitlines())


def test_the_cluster_batch_is_the_local_batch(cluster, recordings, tmp_path):
    local = run("track", recordings, "-o", tmp_path / "local", "--jobs", 2)
    far = run("track", recordings, "-o", tmp_path / "cluster", "--scheduler",
              cluster.scheduler_address)
    assert local.returncode == far.returncode == 2
    assert "Traceback" not in far.stderr
    # The bad file is reported as the local batch reports it, and the others finish.
    assert far.stderr == local.stderr
    assert far.stderr.strip() == (
        f"limbtrack: error: {recordings / 'broken.csv'}: line 6, column 4 'upperarm_gyr_z': "
        "'oops' is not a number; every cell must be a decimal number such as 0.25 or -1.5e-3"
    )
    assert _lines(far.stdout) == _lines(local.stdout.replace(str(tmp_path / "local"),
                                                             str(tmp_path / "cluster")))
    assert far.stdout.splitlines()[-1] == (
        f"3 of 4 recordings tracked; failed: {recordings / 'broken.csv'}")
    for seed in SEEDS:
        name = f"walk{seed}.est.csv"
        far_file, local_file = tmp_path / "cluster" / name, tmp_path / "local" / name
        assert far_file.read_bytes() == local_file.read_bytes()
    assert sorted(p.name for p in (tmp_path / "cluster").iterdir()) == [
        f"walk{s}.est.csv" for s in SEEDS]


def test_track_files_on_cluster_takes_a_client_and_names_the_files_as_given(
        cluster, recordings, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    from limbtrack.tracking.batch import track_files
    from limbtrack.tracking.cluster import track_files_on_cluster

    monkeypatch.chdir(recordings)
    sources = ["walk1.csv", "broken.csv"]
    outputs = [str(tmp_path / "far1.csv"), "../far_broken.csv"]
    model = Model.builtin("arm5")
    with distributed.Client(cluster) as client:
        far = {r.source: r for r in track_files_on_cluster(sources, outputs, model,
                                                           scheduler=client)}
        assert client.status == "running"
    near = {r.source: r for r in track_files(sources, outputs, model, jobs=1)}
    assert far["broken.csv"].error == near["broken.csv"].error
    assert far["broken.csv"].error.startswith("broken.csv: line 6, column 4 'upperarm_gyr_z'")
    assert far["walk1.csv"].ok and far["walk1.csv"].output == str(tmp_path / "far1.csv")
    assert far["walk1.csv"].samples == near["walk1.csv"].samples == 200


def test_a_scheduler_that_does_not_answer_is_an_error(recordings, tmp_path, monkeypatch):
    pytest.importorskip("distributed", reason="needs dask.distributed")
    # Port 9 (discard) has no scheduler; Dask's connect timeout, read from the environment.
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT", "2s")
    result = run("track", recordings, "-o", tmp_path / "out", "--scheduler", "tcp://127.0.0.1:9")
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "limbtrack: error: --scheduler tcp://127.0.0.1:9: Timed out trying to connect to "
        "tcp://127.0.0.1:9 after 2 s"
    )


def test_scheduler_with_jobs_or_one_recording_is_a_usage_error(recordings, tmp_path):
    pytest.importorskip("distributed", reason="needs dask.distributed")
    result = run("track", recordings, "-o", tmp_path / "out", "--scheduler",
                 "tcp://127.0.0.1:9", "--jobs", 2)
    assert result.returncode == 2
    assert "--jobs sets local worker processes" in result.stderr
    result = run("track", recordings / "walk1.csv", "--scheduler", "tcp://127.0.0.1:9")
    assert result.returncode == 2
    assert "--scheduler runs a batch" in result.stderr


def test_a_recording_that_fails_raises_its_error_where_its_result_is_collected(cluster):
    distributed = pytest.importorskip("distributed")
    model = Model.builtin("arm5")
    recording, _ = simulate(model, "paper", duration=1.0, seed=9)
    z = recording.z.copy()
    z[40, 3] = 1e9
    error = pickle.loads(pickle.dumps(limbtrack.RecordingError("f.csv", "bad", line=3, fix="x")))
    assert (str(error), error.line, error.fix) == ("f.csv: line 3: bad; x", 3, "x")
    with pytest.raises(limbtrack.RecordingError) as here:
        limbtrack.track_arrays(model, recording.t, z)
    with distributed.Client(cluster) as client:
        future = client.submit(limbtrack.track_arrays, model, recording.t, z)
        with pytest.raises(limbtrack.RecordingError) as there:
            future.result()
    assert str(there.value) == str(here.value)
    assert there.value.column == "upperarm_acc_x"


def test_the_documented_dask_recipe_runs(cluster, recordings, tmp_path, monkeypatch):
    """The docs' loop of one's own, on the cluster: the Ray recipe beside it has its shape."""
    import dask

    blocks = re.findall(r"```python\n(.*?)```", DOCS.read_text(), flags=re.S)
    dask_block = next(b for b in blocks if "client.submit" in b)
    (tmp_path / "recordings").mkdir()
    for seed in SEEDS:
        name = f"walk{seed}.csv"
        (tmp_path / "recordings" / name).write_bytes((recordings / name).read_bytes())
    monkeypatch.chdir(tmp_path)
    scope = {}
    # As DASK_SCHEDULER_ADDRESS would set it.
    with dask.config.set({"scheduler-address": cluster.scheduler_address}):
        exec(compile(dask_block, str(DOCS), "exec"), scope)
    scope["client"].close()
    tables = scope["tables"]
    assert sorted(tables) == [f"recordings/walk{s}.csv" for s in SEEDS]
    model = Model.builtin("arm5")
    for path, table in tables.items():
        estimate = limbtrack.track(model, limbtrack.load_recording(path, model))
        assert np.array_equal(table["q2"].to_numpy(), estimate.q[:, 1])
        assert list(table.columns) == ["t", *estimate.columns,
                                       *(c + "_std" for c in estimate.columns)]
