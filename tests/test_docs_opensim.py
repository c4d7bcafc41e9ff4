"""docs/opensim.md as written: its commands, then its Python sessions (their outputs compared
as doctest does) and snippets, in one folder, in order."""

import doctest
import os
import re
import shlex
from pathlib import Path

import pytest

from limbtrack.cli import main

PAGE = Path(__file__).resolve().parent.parent / "docs" / "opensim.md"
BLOCKS = re.findall(r"^```(sh|pycon|python)\n(.*?)^```", PAGE.read_text(), flags=re.S | re.M)


@pytest.fixture(scope="module")
def worked(tmp_path_factory):
    """The folder after the page's commands."""
    folder = tmp_path_factory.mktemp("opensim-docs")
    before = os.getcwd()
    os.chdir(folder)
    try:
        for kind, text in BLOCKS:
            if kind != "sh":
                continue
            for line in text.splitlines():
                assert line.startswith("limbtrack "), line
                assert main(shlex.split(line)[1:]) == 0, line
    finally:
        os.chdir(before)
    return folder


def test_the_commands_run(worked):
    assert sum(kind == "sh" for kind, _ in BLOCKS) == 1
    for name in ("rec.csv", "truth.csv", "est.csv", "est.mot", "est.isb.csv", "truth.isb.csv"):
        assert (worked / name).stat().st_size > 0


def test_the_python_sessions_and_snippets_run(worked, monkeypatch):
    opensim = pytest.importorskip("opensim", reason="the page reads its files with opensim")
    opensim.Logger.removeFileSink()
    opensim.Logger.setLevelString("warn")
    monkeypatch.chdir(worked)
    namespace: dict = {}
    runner = doctest.DocTestRunner(optionflags=doctest.NORMALIZE_WHITESPACE)
    parser = doctest.DocTestParser()
    for k, (kind, text) in enumerate(BLOCKS):
        if kind == "pycon":
            test = parser.get_doctest(text, namespace, f"block {k}", str(PAGE), 0)
            result = runner.run(test, clear_globs=False)
            assert result.failed == 0, f"docs/opensim.md block {k} differs from its output"
        elif kind == "python":
            exec(compile(text, str(PAGE), "exec"), namespace)
    assert (worked / "est.sto").exists()
    assert namespace["solved"].getNumRows() == 101
