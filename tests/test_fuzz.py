"""Property tests, in bounded time, of what reads user input: the CSV readers and the
command line's options. Every input ends in a result that is valid or in the library's own
error, never in another exception. More examples: HYPOTHESIS_PROFILE=long (see
docs/conventions.md)."""

import io
import os

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from limbtrack import RecordingError, load_estimate, load_model, load_recording, load_truth
from limbtrack.cli import main

settings.register_profile(
    "ci", max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("long", max_examples=20000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

MODEL = load_model("arm5")
COLUMNS = ["t", *MODEL.measurement_columns()]
STATES = ["t", *MODEL.state_columns(), *(c + "_std" for c in MODEL.state_columns())]

cells = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**30, 10**30).map(str),
    st.sampled_from(["", " ", "nan", "NaN", "inf", "-inf", "1e309", "1,5", '"3"', "x", "0x1p3"]),
    st.text(max_size=6),
)


@st.composite
def tables(draw, names):
    header = draw(st.permutations(names))
    if draw(st.booleans()):
        # Columns lost, doubled or foreign.
        header = draw(st.lists(st.sampled_from([*names, "foo", "t", "q1_x"]),
                               min_size=1, max_size=len(names) + 2))
    rows = draw(st.integers(0, 6))
    t = sorted(draw(st.lists(st.floats(0, 10), min_size=rows, max_size=rows)))
    lines = [",".join(header)]
    for k in range(rows):
        width = len(header) + draw(st.sampled_from([0, 0, 0, -1, 1]))
        row = [draw(cells) if draw(st.integers(0, 9)) == 0 else f"{draw(st.floats(-20, 20))!r}"
               for _ in range(max(width, 0))]
        if "t" in header and header.index("t") < len(row) and draw(st.booleans()):
            row[header.index("t")] = repr(t[k])
        lines.append(",".join(row))
    separator = draw(st.sampled_from(["\n", "\r\n", "\n\n"]))
    text = separator.join(lines) + draw(st.sampled_from(["", "\n"]))
    if draw(st.integers(0, 9)) == 0:
        text = draw(st.sampled_from(["\ufeff", ";", "\x00", '"'])) + text
    return text


def read_or_refuse(read, text):
    try:
        result = read(io.StringIO(text))
    except RecordingError:
        return None
    assert np.all(np.diff(result.t) > 0) and np.isfinite(result.t).all()
    return result


@given(tables(COLUMNS), st.sampled_from(["error", "skip"]))
def test_recordings_read_or_are_refused_with_a_recording_error(text, missing):
    recording = read_or_refuse(lambda f: load_recording(f, MODEL, missing=missing), text)
    if recording is not None:
        assert recording.columns == list(MODEL.measurement_columns())
        ok = np.isfinite(recording.z) | (np.isnan(recording.z) if missing == "skip" else False)
        assert ok.all()


@given(tables(STATES))
def test_estimates_and_truths_read_or_are_refused_with_a_recording_error(text):
    estimate = read_or_refuse(lambda f: load_estimate(f, MODEL), text)
    if estimate is not None:
        assert np.isfinite(estimate.mean).all() and np.isfinite(estimate.std).all()
    read_or_refuse(load_truth, text)


@pytest.fixture(scope="module")
def short_recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("fuzz") / "rec.csv"
    assert main(["simulate", "--duration", "0.3", "-o", str(path)]) == 0
    return str(path)


values = st.one_of(
    st.sampled_from(["0", "-1", "1e-3", "nan", "inf", "", "1,2", "a", "0.5", "1e400", "3",
                     "q=0.1,dq=1,ddq=5", "forearm.acc=0.5", "upperarm_mag", "ukf", "skip"]),
    st.floats(allow_nan=True).map(repr),
    st.text(max_size=5),
)
OPTIONS = ["--algorithm", "--schedule", "--reapply", "--init", "--init-window", "--init-state",
           "--init-std", "--process-noise", "--gyr-noise", "--acc-noise", "--mag-noise",
           "--noise", "--ignore", "--missing", "--gate", "--gyr-bias-walk", "--latency",
           "--suffix", "--jobs"]
FLAGS = ["--no-acc", "--no-mag", "--strict"]


@settings(max_examples=40)
@given(st.lists(st.tuples(st.sampled_from(OPTIONS), values), max_size=3),
       st.lists(st.sampled_from(FLAGS), max_size=2))
def test_track_options_give_a_result_or_a_clean_error(short_recording, tmp_path_factory,
                                                      options, flags):
    out = tmp_path_factory.mktemp("out")
    argv = ["track", short_recording, "-o", str(out / "est.csv"), *flags]
    for name, value in options:
        argv += [name, value]
    try:
        status = main(argv)
    except SystemExit as e:  # pragma: no cover - main returns, it does not exit
        pytest.fail(f"main exited with {e.code}")
    assert status in (0, 2)
