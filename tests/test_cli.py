import argparse
import csv
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from helpers import LIMBTRACK, run
from limbtrack import Model, load_estimate, load_recording, load_truth
from limbtrack.cli import main


def assert_clean_error(result, *fragments):
    assert result.returncode == 2, result.stderr
    assert "Traceback" not in result.stderr
    assert result.stderr.startswith("limbtrack: error: ") or "error:" in result.stderr
    for fragment in fragments:
        assert fragment in result.stderr, result.stderr


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    """A short simulated recording and its truth, written by the command line."""
    folder = tmp_path_factory.mktemp("sim")
    result = run("simulate", "--duration", 8, "--seed", 4, "-o", folder / "rec.csv",
                 "--truth", folder / "truth.csv")
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""
    return folder


def test_help_explains_itself_with_examples():
    result = run("--help")
    assert result.returncode == 0
    for word in ("simulate", "track", "evaluate", "models", "examples:", "limbtrack track -"):
        assert word in result.stdout
    for command in ("simulate", "track", "evaluate", "models"):
        sub = run(command, "--help")
        assert sub.returncode == 0, sub.stderr
        assert "example" in sub.stdout


def test_no_command_prints_help_and_fails():
    result = run()
    assert result.returncode == 2
    assert "COMMAND" in result.stderr


def test_simulate_writes_recording_and_truth(simulated):
    arm5 = Model.builtin("arm5")
    recording = load_recording(simulated / "rec.csv", arm5)
    truth = load_truth(simulated / "truth.csv", arm5)
    assert len(recording) == len(truth) == 800
    np.testing.assert_array_equal(recording.t, truth.t)
    np.testing.assert_allclose(np.diff(recording.t), 0.01, rtol=1e-9)


def test_simulate_is_reproducible_and_seeded(simulated):
    again = run("simulate", "--duration", 8, "--seed", 4)
    assert again.returncode == 0, again.stderr
    assert again.stdout == (simulated / "rec.csv").read_text()
    other = run("simulate", "--duration", 8, "--seed", 5)
    assert other.stdout != again.stdout


def test_simulate_piped_into_track_then_evaluate(simulated, tmp_path):
    simulate = subprocess.Popen(
        [*LIMBTRACK, "simulate", "--duration", "8", "--seed", "4"], stdout=subprocess.PIPE
    )
    track = subprocess.run(
        [*LIMBTRACK, "track", "-"], stdin=simulate.stdout, capture_output=True, text=True,
        timeout=300,
    )
    simulate.stdout.close()
    assert simulate.wait(timeout=60) == 0
    assert track.returncode == 0, track.stderr
    # No terminal: no progress bar either.
    assert track.stderr == ""

    rows = list(csv.reader(track.stdout.splitlines()))
    state = list(Model.builtin("arm5").state_columns())
    assert rows[0] == ["t", *state, *(c + "_std" for c in state)]
    assert len(rows) == 1 + 800

    estimate_path = tmp_path / "est.csv"
    estimate_path.write_text(track.stdout)
    estimate = load_estimate(estimate_path)
    assert (estimate.std > 0).all()

    from_file = run("track", simulated / "rec.csv", "-o", tmp_path / "est2.csv")
    assert from_file.returncode == 0, from_file.stderr
    assert (tmp_path / "est2.csv").read_text() == track.stdout

    evaluated = run("evaluate", estimate_path, "--truth", simulated / "truth.csv", "--skip", 2)
    assert evaluated.returncode == 0, evaluated.stderr
    lines = evaluated.stdout.splitlines()
    assert lines[0].split() == ["joint", "RMSE", "[deg]", "correlation"]
    joints = {line.split()[0]: line.split()[1:] for line in lines[2:8]}
    assert list(joints) == ["q1", "q2", "q3", "q4", "q5", "mean"]
    for joint, (rmse_deg, corr) in joints.items():
        assert 0 <= float(rmse_deg) < 90
        # The paper motion holds q3 still: its correlation is undefined.
        if joint == "q3":
            assert corr == "n/a"
        else:
            assert -1 <= float(corr) <= 1
    assert "600 samples, first 2 s skipped" in evaluated.stdout


def test_track_options_reach_the_tracker(simulated, tmp_path):
    default = run("track", simulated / "rec.csv")
    tuned = run("track", simulated / "rec.csv", "--acc-noise", "2.5", "--process-noise",
                "0.3,0.3,0.3,0.5,0.5")
    schedule = run("track", simulated / "rec.csv", "--schedule", "forearm,upperarm,forearm",
                   "--reapply", "add")
    for result in (default, tuned, schedule):
        assert result.returncode == 0, result.stderr
    assert tuned.stdout != default.stdout
    # s2s1s2 is the forearm, upper-arm, forearm schedule adding the forearm's evidence twice.
    assert schedule.stdout == default.stdout


def run_on_a_terminal(*args):
    """Run limbtrack with standard error on a pseudo-terminal; returns the process and
    everything the terminal showed."""
    pty = pytest.importorskip("pty")
    import fcntl
    import struct
    import termios
    import threading

    controller, terminal = pty.openpty()
    # A new pseudo-terminal is 0 columns wide, which leaves no room for a bar.
    fcntl.ioctl(terminal, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))
    shown = []

    def read_terminal():
        while True:
            try:
                chunk = os.read(controller, 4096)
            except OSError:  # the other side is closed
                return
            if not chunk:
                return
            shown.append(chunk)

    reader = threading.Thread(target=read_terminal)
    reader.start()
    try:
        result = subprocess.run(
            [*LIMBTRACK, *map(str, args)], stderr=terminal, stdout=subprocess.PIPE, timeout=300,
        )
    finally:
        os.close(terminal)
        reader.join(timeout=10)
        os.close(controller)
    return result, b"".join(shown)


def test_progress_bar_on_a_terminal(simulated, tmp_path):
    result, output = run_on_a_terminal("track", simulated / "rec.csv", "-o", tmp_path / "est.csv")
    assert result.returncode == 0
    assert b"tracking" in output and b"sample" in output, output
    assert result.stdout == b""
    assert (tmp_path / "est.csv").exists()


def test_progress_bar_of_a_file_gives_the_time_left_and_stays(tmp_path):
    # Five blocks of the reader: the checks' pass, at most four blocks ahead of the tracking,
    # learns the length only well after the tracking has begun.
    recording = tmp_path / "long.csv"
    assert run("simulate", "--duration", 400, "-o", recording).returncode == 0
    result, output = run_on_a_terminal("track", recording, "-o", tmp_path / "est.csv")
    assert result.returncode == 0
    shown = output.decode()
    # From the first sample on, a percentage and the time left; never a bare count.
    assert "ksample [" not in shown, shown
    assert re.search(r"tracking: +\d+%\|.*\| [0-9.]+k/40\.0k \[00:\d\d<00:\d\d", shown), shown
    # The last state stays, a line of its own (the terminal shows a new line as \r\n).
    last = shown.rsplit("\r", 2)[-2]
    assert last.startswith("tracking: 100%|") and "| 40.0k/40.0k [" in last, shown[-300:]
    assert shown.endswith("\r\n")


def test_progress_bar_over_files_on_a_terminal(simulated, tmp_path):
    result, output = run_on_a_terminal("track", simulated / "rec.csv", simulated / "truth.csv",
                                       "-o", tmp_path)
    # truth.csv is no recording: reported, and the bar still counts it.
    assert result.returncode == 2
    assert b"tracking" in output and b"/2 " in output and b"file/s" in output, output
    assert b"truth.csv: line 1" in output
    assert result.stdout.decode().endswith(
        f"1 of 2 recordings tracked; failed: {simulated / 'truth.csv'}\n"
    )
    assert (tmp_path / "rec.est.csv").exists()


def test_bad_recording_exits_2_with_file_line_and_column(simulated, tmp_path):
    lines = (simulated / "rec.csv").read_text().splitlines()
    fields = lines[5].split(",")
    fields[3] = "nan"
    lines[5] = ",".join(fields)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    out = tmp_path / "est.csv"
    result = run("track", bad, "-o", out)
    assert_clean_error(result, f"{bad}: line 6, column 4 'upperarm_gyr_z'", "not finite")
    assert result.stderr.startswith("limbtrack: error: ")
    assert not out.exists()
    assert os.listdir(tmp_path) == ["bad.csv"]


def test_failed_track_leaves_an_existing_output_alone(tmp_path):
    out = tmp_path / "est.csv"
    out.write_text("previous\n")
    (tmp_path / "empty.csv").write_text("")
    result = run("track", tmp_path / "empty.csv", "-o", out)
    assert_clean_error(result, "empty.csv: the file is empty")
    assert out.read_text() == "previous\n"


def test_bad_stdin_is_named(tmp_path):
    result = run("track", "-", stdin="t,upperarm_gyr_x\n0,1\n")
    assert_clean_error(result, "<stdin>: line 1: missing 17 columns")


def test_missing_file():
    result = run("track", "no/such/rec.csv")
    assert_clean_error(result, "no/such/rec.csv: No such file or directory")


def test_unknown_model_and_bad_toml(tmp_path):
    assert_clean_error(run("track", "rec.csv", "--model", "leg9"), "unknown model 'leg9'", "arm5")
    broken = tmp_path / "broken.toml"
    broken.write_text("name = \n")
    assert_clean_error(run("models", "show", broken), f"{broken}: line 1")


def test_core_errors_are_reported_cleanly(simulated):
    assert_clean_error(
        run("track", simulated / "rec.csv", "--schedule", "forearm,hand"),
        "no sensor hand", "upperarm, forearm",
    )
    assert_clean_error(run("simulate", "--scenario", "static", "--pose", "0.1,0.2"))


def test_usage_errors_exit_2():
    result = run("track", "rec.csv", "--algorithm", "ukf", "--schedule", "forearm")
    assert_clean_error(result, "--schedule needs --algorithm schedule")
    result = run("simulate", "--duration", "-3")
    assert_clean_error(result, "'-3' is not positive")


def test_usage_errors_show_the_usage_of_their_command(capsys):
    for argv, usage, error in [
        (["track", "rec.csv", "--bogus"], "limbtrack track [-h]",
         "limbtrack track: error: unrecognized arguments: --bogus"),
        (["calibrate", "gyro-bias", "rec.csv", "--bogus"], "limbtrack calibrate gyro-bias [-h]",
         "unrecognized arguments: --bogus"),
        (["calibrate", "gyro-bias"], "limbtrack calibrate gyro-bias [-h]",
         "the following arguments are required: REC"),
        (["calibrate"], "limbtrack calibrate [-h] STEP", "calibrate: choose one: gyro-bias"),
        (["track", "rec.csv", "--algorithm", "ukf", "--schedule", "forearm"],
         "limbtrack track [-h]", "--schedule needs --algorithm schedule"),
    ]:
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.startswith(f"usage: {usage}"), err
        assert error in err, err


def _parsers(parser, path=("limbtrack",)):
    """Every parser of the command line with its command's words, and the help line its
    parent lists it with (None for the top level)."""
    yield path, parser, None
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            lines = {a.dest: a.help for a in action._choices_actions}
            for name, sub in action.choices.items():
                yield from ((p, s, lines[name] if s is sub else h)
                            for p, s, h in _parsers(sub, (*path, name)))


#: Options whose absence leaves something out (a file not written or read, a selection not
#: made), where there is no default to show.
_NOTHING_BY_DEFAULT = {
    "--truth", "--recording", "--reference", "--save", "--figure", "--write-model", "--out",
    "--plots", "--output-dir", "--figures", "--view-save", "--output", "--schedule",
    "--init-state", "--ignore", "--npose", "--tpose", "--rest", "--move", "--joint",
    "--mapping", "--scheduler", "--sensor", "--exclude", "--noise", "--unit", "--em-iterations",
    "--rate", "--true-model", "--pose", "--at",
}


def test_every_command_s_help_is_consistent():
    from limbtrack.cli import build_parser

    for path, parser, line in _parsers(build_parser()):
        command = " ".join(path)
        description = parser.description or ""
        assert description[:1].isupper(), (command, description)
        if line is not None:
            # The line in the parent's list and the description begin with the same verb.
            first = description.split()[0]
            assert line.split()[0] == first.lower(), (command, line, first)
        for action in parser._actions:
            if isinstance(action, argparse._SubParsersAction):
                # A metavar that is a command's name lists that command twice.
                assert action.metavar not in action.choices, (command, action.metavar)
                continue
            if action.choices is not None:
                assert len(set(action.choices)) == len(action.choices), (command, action.dest)
            if not action.option_strings or action.nargs == 0 or action.required:
                continue
            name = action.option_strings[-1]
            if action.default in (None, []) and name in _NOTHING_BY_DEFAULT:
                continue
            assert "default" in (action.help or ""), (command, name, action.help)


def test_values_that_begin_with_a_minus_sign():
    from limbtrack.cli import build_parser

    parser = build_parser()
    args = parser.parse_args(["convert", "mt.txt", "--field-strength", "-48uT"])
    assert args.field_strength == "-48uT"
    args = parser.parse_args(["track", "rec.csv", "--init-state", "-0.3,0.2,0,1,0"])
    assert args.init_state == [-0.3, 0.2, 0.0, 1.0, 0.0]


def test_models_list_and_show(tmp_path, capsys):
    listed = run("models")
    assert listed.returncode == 0, listed.stderr
    assert listed.stdout.startswith("arm5\t5 joints")
    assert main(["models", "list"]) == 0
    assert capsys.readouterr().out == listed.stdout
    shown = run("models", "show", "arm5")
    assert shown.returncode == 0, shown.stderr
    model = Model.from_toml(shown.stdout)
    assert model.to_toml() == shown.stdout
    assert list(model.measurement_columns()) == list(Model.builtin("arm5").measurement_columns())

    # The printed TOML serves as a model file.
    path = tmp_path / "mine.toml"
    path.write_text(shown.stdout)
    assert run("models", "show", path).stdout == shown.stdout


def test_main_returns_status_in_process(tmp_path, capsys):
    assert main(["models"]) == 0
    assert "arm5" in capsys.readouterr().out
    assert main(["evaluate", str(tmp_path / "missing.csv"), "--truth", "x.csv"]) == 2
    assert "missing.csv: No such file or directory" in capsys.readouterr().err
    assert main(["--version"]) == 0


def test_installed_script():
    script = Path(sys.executable).with_name("limbtrack")
    if not script.exists():
        script = shutil.which("limbtrack")
    if script is None:
        pytest.skip("the limbtrack script is not installed in this environment")
    result = subprocess.run([str(script), "models"], capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "arm5" in result.stdout


def test_track_with_gate_and_bias_states(tmp_path):
    rec, est = tmp_path / "rec.csv", tmp_path / "est.csv"
    assert main(["simulate", "--duration", "3", "--gyr-bias", "0.02", "-o", str(rec)]) == 0
    assert main(["track", str(rec), "--gate", "0.9999", "--gyr-bias-walk", "1e-3",
                 "-o", str(est)]) == 0
    estimate = load_estimate(est)
    assert len(estimate) == 300 and np.isfinite(estimate.mean).all()


def test_a_gate_outside_zero_and_one_is_refused(capsys):
    assert main(["track", "x.csv", "--gate", "1.5"]) == 2
    assert "not a probability" in capsys.readouterr().err
