"""No command loses a file: outputs that are an input are refused, links and devices are
written through, and a stopped run leaves no temporary file and says what is incomplete."""

import os
import signal
import subprocess
import sys
import time

import pytest

from helpers import LIMBTRACK
from limbtrack.cli import main
from limbtrack.io.streams import (
    Terminated,
    open_output,
    same_file,
    signals_held,
    signals_raise,
    write_behind,
)
from processes import interruptible


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("rec")
    assert main(["simulate", "--duration", "4", "--seed", "2", "-o", str(folder / "rec.csv")]) == 0
    return folder / "rec.csv"


@pytest.fixture
def copy(recording, tmp_path):
    path = tmp_path / "r.csv"
    path.write_bytes(recording.read_bytes())
    return path


def tracked_into(recording, output, capsys):
    before = recording.read_bytes()
    status = main(["track", str(recording), "-o", str(output)])
    err = capsys.readouterr().err
    assert recording.read_bytes() == before
    return status, err


def test_track_refuses_to_write_over_its_recording(copy, capsys):
    status, err = tracked_into(copy, copy, capsys)
    assert status == 2
    assert "is the same file as" in err and "replace the recording" in err


def test_track_refuses_another_path_to_its_recording(copy, tmp_path, capsys, monkeypatch):
    (tmp_path / "x").mkdir()
    monkeypatch.chdir(tmp_path)
    status, err = tracked_into(copy, "./x/../r.csv", capsys)
    assert status == 2 and "same file" in err


def test_track_refuses_a_hard_link_to_its_recording(copy, tmp_path, capsys):
    link = tmp_path / "hard.csv"
    os.link(copy, link)
    status, err = tracked_into(copy, link, capsys)
    assert status == 2 and "same file" in err


def test_simulate_refuses_one_file_for_recording_and_truth(tmp_path, capsys):
    out = tmp_path / "s.csv"
    assert main(["simulate", "--duration", "1", "-o", str(out), "--truth", str(out)]) == 2
    assert "overwrite each other" in capsys.readouterr().err
    assert not out.exists()


def test_same_file_is_not_fooled_by_a_missing_file(tmp_path):
    assert not same_file(tmp_path / "a.csv", tmp_path / "b.csv")
    assert same_file(tmp_path / "a.csv", tmp_path / "." / "a.csv")


def test_a_symbolic_link_is_written_through(recording, tmp_path, capsys):
    target = tmp_path / "target.csv"
    target.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to(target)
    assert main(["track", str(recording), "-o", str(link)]) == 0
    assert link.is_symlink()
    assert target.read_text().startswith("t,q1")


def test_what_is_not_a_regular_file_is_written_in_place(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    reader = subprocess.Popen(["cat", str(fifo)], stdout=subprocess.PIPE)
    with open_output(fifo) as f:
        f.write("a,b\n")
    assert reader.communicate(timeout=10)[0] == b"a,b\n"
    assert fifo.exists() and not fifo.is_file()
    with open_output(os.devnull) as f:
        f.write("nothing\n")
    assert not os.path.isfile(os.devnull)


def _stopped_while_writing(recording, tmp_path, signum, output):
    """Runs `track` in a child whose writing of each block of 4 rows is slowed down (2 s for
    the recording, so that a loaded machine still signals it mid-way), and
    sends it ``signum`` once the output has begun."""
    script = (
        "import sys, time\n"
        "import limbtrack._core\n"
        "import limbtrack.io.formats.csv\n"
        "real = limbtrack._core.csv_rows\n"
        "def slow(*args):\n"
        "    time.sleep(0.02); return real(*args)\n"
        "limbtrack._core.csv_rows = slow\n"
        "limbtrack.io.formats.csv.BLOCK_ROWS = 4\n"
        "from limbtrack.cli import main\n"
        "sys.exit(main(sys.argv[1:]))\n"
    )
    stdout = open(tmp_path / "stdout.csv", "w")
    child = subprocess.Popen(
        [sys.executable, "-c", script, "track", str(recording), *output],
        stdout=stdout, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
        preexec_fn=interruptible,
    )
    deadline = time.monotonic() + 60
    written = tmp_path / "stdout.csv"
    while time.monotonic() < deadline:
        temporaries = [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
        if temporaries or written.stat().st_size > 0:
            break
        time.sleep(0.01)
    time.sleep(0.05)
    child.send_signal(signum)
    err = child.communicate(timeout=60)[1]
    stdout.close()
    return child.returncode, err


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT])
def test_a_stopped_run_leaves_no_temporary_file(recording, tmp_path, signum):
    (tmp_path / "est.csv").write_text("previous\n")
    status, err = _stopped_while_writing(recording, tmp_path, signum, ["-o", "est.csv"])
    assert status == 128 + signum, err
    assert "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["est.csv", "stdout.csv"]
    assert (tmp_path / "est.csv").read_text() == "previous\n"


def test_a_stopped_run_says_standard_output_is_incomplete(recording, tmp_path):
    status, err = _stopped_while_writing(recording, tmp_path, signal.SIGTERM, [])
    assert status == 128 + signal.SIGTERM
    assert "standard output is incomplete" in err
    assert (tmp_path / "stdout.csv").stat().st_size > 0


def test_closed_standard_output_is_one_clear_error(recording):
    result = subprocess.run(
        [*LIMBTRACK, "track", str(recording)], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        text=True, timeout=120, preexec_fn=lambda: os.close(1),
    )
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "limbtrack: error: <stdout>: standard output is closed; write to a file with -o "
        "FILE, or discard the output with -o /dev/null"
    )


def test_writes_behind_keep_their_order_and_stop_at_an_error():
    written = []
    with write_behind(written.append) as write:
        for i in range(10):
            write(i)
    assert written == list(range(10))

    def failing(i):
        if i == 3:
            raise OSError("no space left on device")
        written.append(i)

    written.clear()
    with pytest.raises(OSError, match="no space left"):
        with write_behind(failing) as write:
            for i in range(10):
                write(i)
    assert written == [0, 1, 2]


@pytest.fixture
def ctrl_c_raises():
    """Python's own Ctrl-C handler, which a test worker may have set to ignore the signal."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


@pytest.mark.parametrize("signum, raised", [(signal.SIGINT, KeyboardInterrupt),
                                            (signal.SIGTERM, Terminated)])
@pytest.mark.usefixtures("ctrl_c_raises")
def test_a_held_signal_waits_for_the_block_and_then_stops_it_as_before(signum, raised):
    done = []
    with signals_raise(), pytest.raises(raised):
        with signals_held():
            os.kill(os.getpid(), signum)
            # Enough bytecodes for an unheld signal to have been raised here.
            for k in range(1000):
                done.append(k)
        done.append("after")
    assert done == list(range(1000))
