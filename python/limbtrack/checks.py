"""Physical checks of a recording, once, before tracking.

A channel that cannot be what the model says it is gives joint errors of tens of degrees
and no error: the tracker trusts every reading it is given. The checks here find such
channels from the readings alone:

- an accelerometer or magnetometer whose norm is far from the model's gravity or field on
  nearly every sample (all zeros: a dead sensor; a factor of 10 or 50: other units);
- a channel whose every reading is the same while another channel of its sensor moves (a
  stuck sensor; a gyroscope that reads exactly 0 on a moving segment);
- a channel clipped at its range: several samples, in runs, at exactly its largest |value|.

Each finding says which channel and which samples; :func:`leave_out` sets those readings
to NaN, which a tracker with ``missing="skip"`` leaves out of the update (all three axes of
the channel together, as for a gap). A reading beyond any physical range (``1e300``) is a
broken value, and an error naming its line and column, as a non-finite value is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model
from limbtrack.io import AXES, Recording, RecordingError
from limbtrack.spec import model_spec

__all__ = ["Finding", "InputWarning", "check_readings", "leave_out"]


class InputWarning(UserWarning):
    """A channel of a recording that is physically implausible and was left out."""


@dataclass
class Finding:
    """One implausible channel.

    Attributes:
        channel: ``<sensor>_<gyr|acc|mag>``.
        problem: what the readings show, with the samples' lines where they are known.
        rows: the samples whose readings of the channel are left out (boolean, one per sample).
    """

    channel: str
    problem: str
    rows: np.ndarray

    @property
    def message(self) -> str:
        n = int(self.rows.sum())
        done = (
            "the channel is left out of the tracking" if self.rows.all()
            else f"its readings at those {n} samples are left out of the tracking"
        )
        return f"{self.channel} {self.problem}; {done}"


#: A norm this many times above or below the model's gravity or field is another unit, not
#: motion: a moving arm's accelerometer stays within a few g of gravity.
_NORM_FACTOR = 4.0
#: Share of the samples whose norm must be that far off: a swing may be briefly.
_NORM_SHARE = 0.95
#: Samples in runs at exactly a channel's largest |value| that say it was clipped. A smooth
#: motion peaks once and, even quantized, rarely stays on its peak value for two samples.
_CLIP_SAMPLES = 6
#: Fewer samples than this say nothing about a channel being stuck or clipped.
_MIN_SAMPLES = 20
#: Times the scale of a channel (1 rad/s, gravity, the field) beyond which a reading is
#: broken rather than implausible: no gyroscope reads 1000 rad/s (57,000 deg/s), no
#: accelerometer 10,000 g. A magnetometer's bound is wider: a field in nT on a unit-free
#: model reads 50,000 times the field, which is wrong units, for the norm check to name.
_BROKEN = {"gyr": 1e3, "acc": 1e4, "mag": 1e6}


def check_readings(model: Model, recording: Recording) -> list[Finding]:
    """The implausible channels of ``recording`` (columns in the model's order, as
    :func:`limbtrack.load_recording` gives them), each once. Raises
    :class:`~limbtrack.io.RecordingError` for a reading beyond any physical range."""
    spec = model_spec(model)
    scale = {
        "gyr": 1.0,
        "acc": float(np.linalg.norm(spec["gravity"])),
        "mag": float(np.linalg.norm(spec["field"])),
    }
    columns = recording.columns
    findings: list[Finding] = []
    for sensor in model.sensor_names:
        blocks = {
            channel: recording.z[:, columns.index(f"{sensor}_{channel}_x") + np.arange(3)]
            for channel in model.channels(sensor)
        }
        moving = [c for c, block in blocks.items() if not _constant(block)]
        for channel, block in blocks.items():
            name = f"{sensor}_{channel}"
            _check_broken(recording, name, block, _BROKEN[channel] * scale[channel])
            finding = (
                _off_norm(name, block, scale[channel], channel)
                if channel in ("acc", "mag") else None
            )
            if finding is None and len(recording) >= _MIN_SAMPLES:
                finding = _stuck(name, block, [c for c in moving if c != channel])
            if finding is None and len(recording) >= _MIN_SAMPLES and channel in moving:
                finding = _clipped(recording, name, block)
            if finding is not None:
                findings.append(finding)
    return findings


def leave_out(recording: Recording, findings: list[Finding]) -> Recording:
    """A copy of ``recording`` with the readings of each finding set to NaN."""
    z = recording.z.copy()
    for finding in findings:
        first = recording.columns.index(f"{finding.channel}_x")
        z[finding.rows, first : first + 3] = np.nan
    return Recording(recording.t, z, recording.columns, recording.source, recording.lines)


def _valid(block: np.ndarray) -> np.ndarray:
    return np.isfinite(block).all(axis=1)


def _constant(block: np.ndarray) -> bool:
    values = block[_valid(block)]
    return len(values) > 0 and bool((values == values[0]).all())


def _check_broken(recording: Recording, name: str, block: np.ndarray, bound: float) -> None:
    bad = np.abs(block) > bound
    if not bad.any():
        return
    row, axis = (int(i) for i in np.argwhere(bad)[0])
    unit = {"gyr": " rad/s", "acc": " m/s^2"}.get(name.rsplit("_", 1)[1], "")
    line = int(recording.lines[row]) if recording.lines is not None else None
    raise RecordingError(
        recording.source or "<recording>",
        f"value {block[row, axis]:g} is beyond any physical reading (over {bound:g}"
        f"{unit})" + ("" if line is not None else f" at sample {row}"),
        line=line,
        column=f"{name}_{AXES[axis]}",
        fix="fix the cell, or empty it and track with --missing skip (missing='skip')",
    )


def _off_norm(name: str, block: np.ndarray, expected: float, channel: str) -> Finding | None:
    valid = _valid(block)
    norms = np.linalg.norm(block[valid], axis=1)
    if not len(norms):
        return None
    what = "gravity" if channel == "acc" else "field"
    if (norms == 0).all():
        problem = "reads zero on every sample (a dead or unconnected sensor?)"
    else:
        ratio = norms / expected
        off = (ratio > _NORM_FACTOR) | (ratio < 1 / _NORM_FACTOR)
        if off.mean() < _NORM_SHARE:
            return None
        hint = (
            "readings in g rather than m/s^2?" if channel == "acc"
            else "an uncalibrated magnetometer, or another unit: limbtrack calibrate mag "
            "--normalize scales it"
        )
        problem = (
            f"has a norm of {np.median(norms):.3g} (median), not near the model's {what} "
            f"{expected:.3g}, on {off.mean():.0%} of the samples ({hint})"
        )
    return Finding(name, problem, np.ones(len(block), dtype=bool))


def _stuck(name: str, block: np.ndarray, moving: list[str]) -> Finding | None:
    if not moving or not _constant(block):
        return None
    value = ", ".join(f"{v:g}" for v in block[_valid(block)][0])
    problem = (
        f"reads the same value [{value}] on every sample while its sensor's "
        f"{' and '.join(moving)} change (a stuck sensor?)"
    )
    return Finding(name, problem, np.ones(len(block), dtype=bool))


def _clipped(recording: Recording, name: str, block: np.ndarray) -> Finding | None:
    rows = np.zeros(len(block), dtype=bool)
    described = []
    for axis in range(3):
        magnitude = np.abs(block[:, axis])
        finite = np.isfinite(magnitude)
        if not finite.any():
            continue
        top = magnitude[finite].max()
        at_top = magnitude == top
        # Samples next to another at the top: runs of two or more.
        in_runs = at_top & (np.r_[False, at_top[:-1]] | np.r_[at_top[1:], False])
        if top == 0 or in_runs.sum() < _CLIP_SAMPLES:
            continue
        rows |= at_top
        first = int(np.flatnonzero(in_runs)[0])
        described.append(
            f"{AXES[axis]} at +-{top:g} on {int(at_top.sum())} samples, from "
            f"{recording.where(first)} on"
        )
    if not described:
        return None
    problem = (
        f"sits at exactly its largest |value| for runs of samples ({'; '.join(described)}): "
        "clipped at the sensor's range?"
    )
    return Finding(name, problem, rows)
