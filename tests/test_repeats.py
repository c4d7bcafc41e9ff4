"""Notes that repeat (`limbtrack.tracking.repeats`): the first few in full, the rest counted, in a
file's tracking and in a live stream's."""

from limbtrack.tracking.repeats import IN_FULL, Repeats


def test_a_file_s_notes_are_said_a_few_times_then_counted_once():
    said = []
    notes = Repeats(said.append)
    for k in range(10):
        notes("rec.csv: posture re-fitted", f"re-fitted at line {k}", f"line {k}")
    notes("rec.csv: other", "another kind, in full", "line 3")
    assert said == [f"re-fitted at line {k}" for k in range(IN_FULL)] + ["another kind, in full"]
    notes.close()
    assert said[-1] == "rec.csv: posture re-fitted 7 more times, from line 3 to line 9"
    assert notes.count("rec.csv: posture re-fitted") == 10
    notes("one", "a", "line 1")
    for k in range(IN_FULL):
        notes("one", "a", f"line {k + 2}")
    notes.close()
    assert said[-1] == f"one 1 more time, at line {IN_FULL + 1}"


def test_a_stream_s_count_is_said_every_interval_and_a_quiet_kind_starts_over():
    said = []
    now = [0.0]
    notes = Repeats(said.append, interval=1.0, clock=lambda: now[0])

    def note(t):
        now[0] = t
        notes("gap", f"gap at {t}", f"t = {t}")

    for t in (0.0, 0.1, 0.2, 0.3, 0.4, 0.9):
        note(t)
    assert said == ["gap at 0.0", "gap at 0.1", "gap at 0.2"]
    note(1.3)
    assert said[-1] == "gap 4 more times, from t = 0.3 to t = 1.3"
    note(1.5)
    # Quiet for the interval: what was counted is said, then the note in full.
    note(5.0)
    assert said[-2:] == ["gap 1 more time, at t = 1.5", "gap at 5.0"]
    notes.close()
    assert said[-1] == "gap at 5.0"
