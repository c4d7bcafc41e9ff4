"""Fixtures the test modules share."""

import pytest

from limbtrack import Model, simulate
from limbtrack.io.recording import save_recording

#: The seeds of the good recordings of :func:`recordings`.
SEEDS = (1, 2, 3)


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    """A folder of short recordings, one with a cell that is not a number on line 6."""
    folder = tmp_path_factory.mktemp("recordings")
    arm5 = Model.builtin("arm5")
    for seed in SEEDS:
        recording, _ = simulate(arm5, "paper", duration=2.0, seed=seed)
        save_recording(folder / f"walk{seed}.csv", recording)
    lines = (folder / "walk2.csv").read_text().splitlines()
    fields = lines[5].split(",")
    fields[3] = "oops"
    lines[5] = ",".join(fields)
    (folder / "broken.csv").write_text("\n".join(lines) + "\n")
    (folder / "notes.txt").write_text("not a recording\n")
    return folder


@pytest.fixture(scope="module")
def arm5():
    return Model.builtin("arm5")
