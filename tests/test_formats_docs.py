"""docs/formats.md works as written: each `$ limbtrack` line runs on files in the formats it
names, written from a simulated recording, and gives that recording back."""

import math
import re
import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import limbtrack
from limbtrack.io.formats.sources import ConvertWarning
from limbtrack.io.formats.units import FIELD_UNITS, STANDARD_GRAVITY
from vendor_exports import apdm_file, block, cell, dot_files, mt_files

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

DOCS = Path(__file__).resolve().parent.parent / "docs" / "formats.md"
ARM5 = limbtrack.Model.builtin("arm5")
_TO_UNIT = {"rad/s": 1.0, "deg/s": 180.0 / math.pi, "m/s^2": 1.0, "g": 1 / STANDARD_GRAVITY}


def logger_file(path, mapping_text, recording, field_ut=48.0):
    """The table the documented mapping reads, written from the mapping itself: each source
    column holds its reading in its unit, the field of ``field_ut`` µT."""
    mapping = tomllib.loads(mapping_text)
    units = mapping["units"]
    columns = [mapping["time"]["column"]]
    values = [1000.0 * recording.t]
    for source, target in mapping["columns"].items():
        unit = target.get("unit") if isinstance(target, dict) else None
        target = target["to"] if isinstance(target, dict) else target
        channel = target.split("_")[1]
        unit = unit or units[channel]
        scale = field_ut / FIELD_UNITS[unit] if channel == "mag" else _TO_UNIT[unit]
        columns.append(source)
        values.append(recording.column(target) * scale)
    lines = ["# exported by the logger", mapping["delimiter"].join(columns)]
    lines += [mapping["delimiter"].join(map(cell, row)) for row in np.column_stack(values)]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    pytest.importorskip("h5py", reason="the page converts an APDM file, read with h5py")
    here = tmp_path_factory.mktemp("formats_docs")
    recording, _ = limbtrack.simulate(ARM5, "paper", duration=3.0, seed=2)
    mt_files(here, recording)
    dot_files(here, recording)
    apdm_file(here / "opal.h5", recording)
    toml = re.search(r"```toml\n(.*?)```", DOCS.read_text(), flags=re.S)[1]
    (here / "logger.toml").write_text(toml)
    logger_file(here / "logger.csv", toml, recording)
    return here, recording


def test_every_command_of_the_page_runs_and_gives_the_recording_back(folder):
    here, recording = folder
    commands = re.findall(r"^\$ (limbtrack .*)$", DOCS.read_text(), flags=re.M)
    assert len(commands) >= 6
    for command in commands:
        args = shlex.split(command)
        result = subprocess.run([sys.executable, "-m", *args], cwd=here, capture_output=True,
                                text=True, timeout=300)
        assert result.returncode == 0, f"{command}\n{result.stderr}"
        assert "error" not in result.stderr
        if args[1] != "convert":
            continue
        again = limbtrack.load_recording(here / args[args.index("-o") + 1], ARM5)
        # The DOT forearm starts 5 samples late; its clock is a few µs off.
        start = len(recording) - len(again)
        assert start in (0, 5), command
        np.testing.assert_allclose(again.t, recording.t[start:] - recording.t[start], atol=5e-6)
        for sensor in ("upperarm", "forearm"):
            for channel in ("gyr", "acc"):
                np.testing.assert_allclose(block(again, sensor, channel),
                                           block(recording, sensor, channel)[start:],
                                           rtol=1e-14, atol=1e-14)
            # The field's direction, in the model's unit-free field.
            np.testing.assert_allclose(
                block(again, sensor, "mag") / np.linalg.norm(block(again, sensor, "mag"), axis=1,
                                                             keepdims=True),
                block(recording, sensor, "mag")[start:] / np.linalg.norm(
                    block(recording, sensor, "mag")[start:], axis=1, keepdims=True),
                rtol=1e-13, atol=1e-14)


def test_the_python_example_of_the_page_runs(folder, monkeypatch):
    here, recording = folder
    monkeypatch.chdir(here)
    block_text = re.search(r"```python\n(.*?)```", DOCS.read_text(), flags=re.S)[1]
    with pytest.warns(ConvertWarning, match="'Lumbar'"):
        exec(compile(block_text, str(DOCS), "exec"), {})
    again = limbtrack.load_recording(here / "rec.csv", ARM5)
    np.testing.assert_allclose(again.z, recording.z, rtol=1e-13, atol=1e-15)
