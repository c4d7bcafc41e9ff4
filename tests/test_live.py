"""Live tracking over Lab Streaming Layer: ``limbtrack replay`` into ``limbtrack live``, the
estimates pulled back with pylsl, against ``limbtrack track`` on the same recording.

Each test uses streams of its own names and resolves them by name, and waits generously:
CI runs on two cores that other jobs share.
"""

import re
import signal
import subprocess
import threading
import time
import uuid

import numpy as np
import pytest

from processes import interruptible

pylsl = pytest.importorskip("pylsl", reason="live streams need pylsl (the 'lsl' extra)")

from helpers import LIMBTRACK  # noqa: E402
from limbtrack import load_estimate, load_model, load_truth, save_recording, save_truth  # noqa: E402
from limbtrack.experiment.simulation import simulate  # noqa: E402

#: Generous bounds for a loaded two-core machine, s.
RESOLVE = 60.0
EXIT = 60.0
MODEL = load_model("arm5")


def unique(what):
    return f"limbtrack-test-{what}-{uuid.uuid4().hex[:10]}"


def start(*args):
    return subprocess.Popen([*LIMBTRACK, *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=interruptible)


def finish(process, timeout=EXIT):
    out, err = process.communicate(timeout=timeout)
    return process.returncode, err


class Consumer:
    """A pylsl inlet on a stream, pulling in a thread until told to stop: each sample, its
    time stamp and when it came."""

    def __init__(self, name, source_id=None):
        found = pylsl.resolve_byprop("name", name, 1, RESOLVE)
        assert found, f"no stream {name}"
        assert len(found) == 1
        self.info = found[0]
        if source_id is not None:
            assert self.info.source_id() == source_id
        self.inlet = pylsl.StreamInlet(self.info, recover=True)
        self.full = self.inlet.info(RESOLVE)
        self.inlet.time_correction(RESOLVE)
        self.inlet.open_stream(RESOLVE)
        self.rows, self.stamps, self.arrivals = [], [], []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._pull, daemon=True)
        self._thread.start()

    def _pull(self):
        while not self._stop.is_set():
            row, stamp = self.inlet.pull_sample(0.1)
            if row is not None:
                self.arrivals.append(pylsl.local_clock())
                self.rows.append(row)
                self.stamps.append(stamp)

    def stop(self, quiet=1.0):
        """Stop once nothing has come for ``quiet`` s."""
        count = -1
        while count != len(self.rows):
            count = len(self.rows)
            time.sleep(quiet)
        self._stop.set()
        self._thread.join(10)
        return np.array(self.rows)

    def labels(self):
        channel = self.full.desc().child("channels").child("channel")
        labels = []
        while not channel.empty():
            labels.append(channel.child_value("label"))
            channel = channel.next_sibling()
        return labels


def imu_outlet(name, columns):
    """An input stream as any LSL source would make one: t and the recording's columns named
    in desc/channels/channel/label."""
    info = pylsl.StreamInfo(name, "IMU", len(columns) + 1, 100.0, pylsl.cf_double64, name)
    channels = info.desc().append_child("channels")
    for label in ["t", *columns]:
        channels.append_child("channel").append_child_value("label", label)
    return pylsl.StreamOutlet(info)


def wait_for_consumer(outlet):
    deadline = time.monotonic() + RESOLVE
    while not outlet.have_consumers():
        assert time.monotonic() < deadline, "live never connected"
        time.sleep(0.05)


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A 4 s recording, its truth and the offline estimate of ``limbtrack track``."""
    folder = tmp_path_factory.mktemp("live")
    recording, truth = simulate(MODEL, "paper", 4.0, 100.0, seed=2)
    save_recording(folder / "rec.csv", recording)
    save_truth(folder / "truth.csv", truth)
    result = subprocess.run([*LIMBTRACK, "track", folder / "rec.csv", "-o", folder / "est.csv"],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return folder, recording


def test_replay_into_live_comes_back_at_the_offline_accuracy(session):
    folder, recording = session
    lsl_in, lsl_out = unique("imu"), unique("arm")
    live = start("live", "--lsl-in", lsl_in, "--lsl-out", lsl_out, "--timeout", 30)
    try:
        consumer = Consumer(lsl_out, source_id=f"limbtrack live {lsl_out}")
        replay = start("replay", folder / "rec.csv", "--lsl", lsl_in, "--speed", 4,
                       "--wait", RESOLVE)
        code, replay_err = finish(replay)
        assert code == 0, replay_err
        ended = time.monotonic()
        code, live_err = finish(live)
        assert code == 0, live_err
    finally:
        live.kill()
    # Stopped because the replay's stream left, well before --timeout 30.
    assert "stopped: the input stream has left" in live_err
    assert time.monotonic() - ended < 25
    rows = consumer.stop()
    offline = load_estimate(folder / "est.csv", MODEL)
    assert consumer.labels() == ["t", *offline.columns, *(c + "_std" for c in offline.columns)]
    assert consumer.full.type() == "MoCap"
    assert len(rows) >= 0.95 * len(recording), live_err
    t = rows[:, 0]
    assert np.all(np.diff(t) > 0)
    index = np.searchsorted(offline.t, t)
    assert np.array_equal(offline.t[index], t)
    n = len(offline.columns)
    mean, std = rows[:, 1 : 1 + n], rows[:, 1 + n :]
    # The start fitted to the same window, then the same steps: the offline estimate.
    agree = np.all(np.abs(mean - offline.mean[index]) < 1e-9, axis=1)
    assert agree.mean() >= 0.95
    np.testing.assert_allclose(std[agree], offline.std[index][agree], rtol=1e-9, atol=1e-12)
    truth = load_truth(folder / "truth.csv", MODEL)
    joints = MODEL.n_joints
    live_error = np.sqrt(np.mean((mean[:, :joints] - truth.mean[index, :joints]) ** 2))
    offline_error = np.sqrt(np.mean((offline.q[index] - truth.q[index]) ** 2))
    assert live_error <= 1.01 * offline_error
    # Latency from the replay's time stamp to the estimate's arrival here: two LSL hops and
    # the tracking step; the estimates carry the input's time stamps.
    latency = np.array(consumer.arrivals) - np.array(consumer.stamps)
    assert np.all(latency > 0)
    median, p95 = np.median(latency), np.percentile(latency, 95)
    print(f"loop-back latency: median {1e3 * median:.2f} ms, 95th percentile {1e3 * p95:.2f} ms")
    assert median < 0.5
    assert re.search(r"latency from the input's time stamp: median [\d.]+ ms", live_err)


def _push(outlet, rows, stamps=None, pace=0.004):
    for k, row in enumerate(rows):
        if stamps is not None and stamps[k] is not None:
            outlet.push_sample(list(row), stamps[k])
        else:
            outlet.push_sample(list(row))
        time.sleep(pace)


def test_live_skips_bad_samples_says_so_and_goes_on(tmp_path):
    """Repeated, out-of-order, timeless, stale and unreadable samples are skipped and gaps
    are reported, the joints re-fitted after a long one; the rest is tracked, and the view
    written alongside holds every estimate."""
    chunks = pytest.importorskip("rerun.chunk",
                                 reason="the 3D view needs rerun-sdk (the 'view' extra)")

    recording, _ = simulate(MODEL, "paper", 3.0, 100.0, seed=5)
    columns = list(MODEL.measurement_columns())
    rows = np.column_stack([recording.t, recording.z])
    # 10 samples lost, then half a second: longer than the joints stay better known than a
    # fresh start.
    sent = [rows[k].copy() for k in range(len(rows)) if not (160 <= k < 170 or 200 <= k < 250)]
    bad = {
        3: "nan reading in the start",  # refused inside the start's window
        150: "nan reading",
    }
    for k in bad:
        sent[k][1 + columns.index("forearm_acc_y")] = np.nan
    sent[140][0] = np.nan  # no time
    sent[130], sent[131] = sent[131], sent[130]  # out of order: 130 comes after 131
    sent.insert(121, sent[120].copy())  # repeated
    stamps = [None] * len(sent)
    stale = 100
    stamps[stale] = pylsl.local_clock() - 30.0
    lsl_in, lsl_out = unique("imu"), unique("arm")
    outlet = imu_outlet(lsl_in, columns)
    view = tmp_path / "live.rrd"
    live = start("live", "--lsl-in", lsl_in, "--lsl-out", lsl_out, "--timeout", 30,
                 "--max-delay", 10, "--view-save", view)
    try:
        consumer = Consumer(lsl_out)
        wait_for_consumer(outlet)
        _push(outlet, sent, stamps)
        time.sleep(1.0)
        del outlet  # the input leaves: live stops
        code, err = finish(live)
    finally:
        live.kill()
    assert code == 0, err
    assert "Traceback" not in err
    out = consumer.stop()
    # Skipped: the NaN readings (2), the repeat, the one before its predecessor, the one
    # without time, the stale one.
    expected = len(sent) - 6
    assert len(out) == expected, err
    assert np.all(np.diff(out[:, 0]) > 0)
    assert np.all(np.isfinite(out))
    summary = err.strip().splitlines()[-1]
    assert f"{expected} of {len(sent)} samples tracked" in summary
    assert re.search(r"6 skipped \(.*2 out of order", summary)
    assert "1 no time" in summary and "2 refused" in summary and "1 late" in summary
    # The 60 dropped, and the places of the one without time and of the one out of order.
    assert "62 lost on the way" in summary
    assert "posture re-fitted there" in err
    # At most one note of a kind a second: the rest are counted in the next.
    for fragment in ("repeats the last tracked one's", "missing between",
                     "t = nan", "more than --max-delay 10 s", "not finite"):
        assert fragment in err, err
    estimates = sum(c.num_rows for c in chunks.RrdReader(view).stream()
                    if c.entity_path == "/world/base/estimate/chain" and not c.is_static)
    assert estimates == expected


@pytest.mark.parametrize("stop", [signal.SIGINT, signal.SIGTERM])
def test_live_stops_cleanly_on_a_signal(stop):
    recording, _ = simulate(MODEL, "paper", 30.0, 100.0, seed=1)
    rows = np.column_stack([recording.t, recording.z])
    lsl_in, lsl_out = unique("imu"), unique("arm")
    outlet = imu_outlet(lsl_in, list(MODEL.measurement_columns()))
    live = start("live", "--lsl-in", lsl_in, "--lsl-out", lsl_out, "--timeout", 30)
    done = threading.Event()

    def send():
        for row in rows:
            if done.is_set():
                return
            outlet.push_sample(list(row))
            time.sleep(0.01)

    sender = threading.Thread(target=send, daemon=True)
    try:
        consumer = Consumer(lsl_out)
        wait_for_consumer(outlet)
        sender.start()
        deadline = time.monotonic() + RESOLVE
        while len(consumer.rows) < 50:
            assert time.monotonic() < deadline, "no estimates came"
            time.sleep(0.1)
        live.send_signal(stop)
        code, err = finish(live, timeout=30)
    finally:
        done.set()
        live.kill()
    consumer.stop(quiet=0.5)
    assert code == 0, err
    assert "Traceback" not in err
    assert f"stopped: {signal.Signals(stop).name}" in err


def test_live_without_its_input_is_a_clear_error():
    result = subprocess.run([*LIMBTRACK, "live", "--lsl-in", unique("nothing"), "--lsl-out",
                             unique("arm"), "--timeout", "1"],
                            capture_output=True, text=True, timeout=EXIT)
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert "no LSL stream named" in result.stderr and "raise --timeout" in result.stderr


def test_live_names_a_channel_the_model_lacks():
    lsl_in = unique("imu")
    columns = [c for c in MODEL.measurement_columns() if c != "forearm_mag_z"]
    outlet = imu_outlet(lsl_in, columns)
    result = subprocess.run([*LIMBTRACK, "live", "--lsl-in", lsl_in, "--lsl-out", unique("arm"),
                             "--timeout", "20"], capture_output=True, text=True, timeout=EXIT)
    del outlet
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert f"LSL stream {lsl_in!r}" in result.stderr and "forearm_mag_z" in result.stderr


def test_replay_without_a_consumer_says_so(session):
    folder, _ = session
    result = subprocess.run([*LIMBTRACK, "replay", folder / "rec.csv", "--lsl", unique("imu"),
                             "--wait", "0.5"], capture_output=True, text=True, timeout=EXIT)
    assert result.returncode == 2
    assert "nobody connected within 0.5 s" in result.stderr


def test_replay_describes_its_channels(session):
    """What replay publishes, seen by a pylsl consumer: t and the recording's columns in the
    description, the recording's values bit for bit."""
    folder, recording = session
    name = unique("imu")
    replay = start("replay", folder / "rec.csv", "--lsl", name, "--speed", 20,
                   "--wait", RESOLVE)
    try:
        consumer = Consumer(name)
        code, err = finish(replay)
    finally:
        replay.kill()
    assert code == 0, err
    rows = consumer.stop()
    assert consumer.labels() == ["t", *MODEL.measurement_columns()]
    assert consumer.full.channel_format() == pylsl.cf_double64
    np.testing.assert_array_equal(rows, np.column_stack([recording.t, recording.z]))


@pytest.mark.parametrize("stop, name", [("the input ends", "est.csv"),
                                        ("--timeout", "est.parquet"),
                                        ("SIGINT", "est.csv")])
def test_live_writes_what_it_publishes_to_a_file_complete_however_it_stops(
    session, tmp_path, stop, name
):
    _, recording = session
    rows = np.column_stack([recording.t, recording.z])
    lsl_in, lsl_out = unique("imu"), unique("arm")
    outlet = imu_outlet(lsl_in, list(MODEL.measurement_columns()))
    out = tmp_path / name
    live = start("live", "--lsl-in", lsl_in, "--lsl-out", lsl_out, "-o", out,
                 "--timeout", 2 if stop == "--timeout" else 30)
    try:
        consumer = Consumer(lsl_out)
        wait_for_consumer(outlet)
        sender = threading.Thread(target=_push, args=(outlet, rows), daemon=True)
        sender.start()
        # SIGINT while the samples come; the other ways once every estimate has come.
        wanted = len(rows) // 2 if stop == "SIGINT" else len(rows)
        deadline = time.monotonic() + RESOLVE
        while len(consumer.rows) < wanted:
            assert time.monotonic() < deadline, "the estimates never came"
            time.sleep(0.05)
        # Until live stops, the estimates are in a temporary file beside it.
        assert not out.exists()
        if stop == "SIGINT":
            live.send_signal(signal.SIGINT)
        else:
            sender.join()
        if stop == "the input ends":
            del outlet
        code, err = finish(live)
    finally:
        live.kill()
    assert code == 0, err
    assert {"the input ends": "the input stream has left", "--timeout": "no sample for 2 s",
            "SIGINT": "stopped: SIGINT"}[stop] in err
    published = consumer.stop()
    if stop == "SIGINT":
        assert len(published) < len(rows)
    written = load_estimate(out, MODEL)
    np.testing.assert_array_equal(np.column_stack([written.t, written.mean, written.std]),
                                  published)
    assert [p.name for p in tmp_path.iterdir()] == [name]


def test_live_refuses_to_write_what_cannot_be_written_as_it_comes(tmp_path):
    result = subprocess.run([*LIMBTRACK, "live", "--lsl-in", unique("imu"), "--lsl-out",
                             unique("arm"), "-o", tmp_path / "est.mot"],
                            capture_output=True, text=True, timeout=EXIT)
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert "est.mot: live writes its estimates as they come, to CSV or Parquet" in result.stderr
    assert list(tmp_path.iterdir()) == []
