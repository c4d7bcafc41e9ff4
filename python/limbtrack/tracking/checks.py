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

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model
from limbtrack.body.spec import model_spec
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.formats.units import STANDARD_GRAVITY
from limbtrack.io.recording import AXES, Recording

__all__ = ["Finding", "InputWarning", "ReadingChecks", "check_readings", "leave_out"]


class InputWarning(UserWarning):
    """A channel of a recording that is physically implausible and was left out."""


@dataclass
class Finding:
    """One implausible channel.

    Attributes:
        channel: ``<sensor>_<gyr|acc|mag>``.
        problem: what the readings show, with the samples' lines where they are known.
        samples: the number of samples whose readings of the channel are left out.
        of: the number of samples in the recording.
        tops: for a clipped channel, the clipped axes (0, 1, 2 for x, y, z) and the
            |value| at which each is clipped: the readings left out are those at it; None
            when every reading of the channel is left out.
    """

    channel: str
    problem: str
    samples: int
    of: int
    tops: dict[int, float] | None = None

    def rows(self, readings: np.ndarray) -> np.ndarray:
        """Which of the channel's ``readings`` (its three axes, shape (N, 3)) are left out."""
        if self.tops is None:
            return np.ones(len(readings), dtype=bool)
        return np.any([np.abs(readings[:, axis]) == top for axis, top in self.tops.items()],
                      axis=0)

    @property
    def message(self) -> str:
        done = (
            "the channel is left out of the tracking" if self.samples == self.of
            else f"its readings at those {self.samples} samples are left out of the tracking"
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
#: What an accelerometer found far off may read in instead of m/s^2, by the size of one unit
#: in m/s^2: gravity reads the model's gravity over it (1 in g, 981 in cm/s^2). The last is
#: m/s^2 multiplied by g once too often (convert --unit acc=g). Not ft/s^2: gravity reads
#: 32.2 in it, 3.3 times its m/s^2, which the norm check's factor lets pass.
_ACC_UNITS = {
    "g": STANDARD_GRAVITY,
    "cm/s^2": 0.01,
    "mm/s^2": 0.001,
    "m/s^2 read as g": 1 / STANDARD_GRAVITY,
}
#: How near gravity in a unit a median norm must be for the unit to be named: a moving arm's
#: median norm stays within a few percent of gravity.
_UNIT_FIT = 0.1


def check_readings(model: Model, recording: Recording) -> list[Finding]:
    """The implausible channels of ``recording`` (columns in the model's order, as
    :func:`limbtrack.load_recording` gives them), each once. Raises
    :class:`~limbtrack.io.formats.table.RecordingError` for a reading beyond any physical range."""
    checks = ReadingChecks(model)
    checks.add(recording)
    return checks.findings(lambda: [recording])


class ReadingChecks:
    """What the checks of :func:`check_readings` need to know of each channel, gathered a
    block of samples at a time (:meth:`add`, in order), so that a recording is checked
    without ever being whole in memory. A channel's statistics are a few numbers: its first
    valid reading and whether all others equal it, the counts of norms far off, the first
    reading beyond any physical range, and per axis the largest |value|, the samples at it
    and in runs at it.
    """

    def __init__(self, model: Model) -> None:
        spec = model_spec(model)
        scale = {
            "gyr": 1.0,
            "acc": float(np.linalg.norm(spec["gravity"])),
            "mag": float(np.linalg.norm(spec["field"])),
        }
        self.samples = 0
        self._source: str | None = None
        #: Per sensor, its channels: name and statistics.
        self._sensors = [
            [(f"{sensor}_{channel}", _ChannelStats(channel, scale[channel]))
             for channel in model.channels(sensor)]
            for sensor in model.sensor_names
        ]

    def add(self, block: Recording) -> None:
        """The next samples of the recording (any columns besides the model's are ignored)."""
        self._source = block.source
        for channels in self._sensors:
            for name, stats in channels:
                stats.add(_readings(block, name), self.samples, block.lines)
        self.samples += len(block)

    def findings(self, again: Callable[[], Iterable[Recording]]) -> list[Finding]:
        """The implausible channels of the samples added. ``again`` gives the recording's
        blocks once more, for what only an implausible channel needs (its median norm, the
        samples at its clipping), gone through only when there is one. Raises
        :class:`~limbtrack.io.formats.table.RecordingError` for a reading beyond any physical
        range."""
        n = self.samples
        findings: list[Finding] = []
        #: The findings whose problem or count waits for the second pass.
        norms: list[tuple[Finding, _ChannelStats, list[np.ndarray]]] = []
        clipped: list[Finding] = []
        for channels in self._sensors:
            moving = [stats.channel for _, stats in channels if not stats.constant]
            for name, stats in channels:
                stats.raise_broken(self._source, name)
                others = [c for c in moving if c != stats.channel]
                kind = stats.off_norm()
                finding = Finding(name, "", n, n)
                if kind == "zero":
                    finding.problem = "reads zero on every sample (a dead or unconnected sensor?)"
                elif kind == "norm":
                    norms.append((finding, stats, []))
                elif n >= _MIN_SAMPLES and stats.constant and others:
                    finding.problem = stats.stuck_problem(others)
                elif n >= _MIN_SAMPLES and not stats.constant and stats.clipped_axes():
                    finding = Finding(name, stats.clipped_problem(), 0, n,
                                      {a: stats.tops[a] for a in stats.clipped_axes()})
                    clipped.append(finding)
                else:
                    continue
                findings.append(finding)
        if norms or clipped:
            for block in again():
                for finding, _, parts in norms:
                    readings = _readings(block, finding.channel)
                    parts.append(np.linalg.norm(readings[_valid(readings)], axis=1))
                for finding in clipped:
                    finding.samples += int(finding.rows(_readings(block, finding.channel)).sum())
        for finding, stats, parts in norms:
            finding.problem = stats.norm_problem(float(np.median(np.concatenate(parts))))
        return findings


def leave_out(recording: Recording, findings: list[Finding]) -> Recording:
    """A copy of ``recording`` (or of a block of its samples) with the readings of each
    finding set to NaN."""
    z = recording.z.copy()
    for finding in findings:
        first = recording.columns.index(f"{finding.channel}_x")
        z[finding.rows(z[:, first : first + 3]), first : first + 3] = np.nan
    return Recording(recording.t, z, recording.columns, recording.source, recording.lines)


def _readings(block: Recording, channel: str) -> np.ndarray:
    """The three axes of one channel's readings."""
    first = block.columns.index(f"{channel}_x")
    return block.z[:, first : first + 3]


def _valid(block: np.ndarray) -> np.ndarray:
    return np.isfinite(block).all(axis=1)


class _ChannelStats:
    """One channel's statistics for :class:`ReadingChecks`, block by block."""

    def __init__(self, channel: str, scale: float) -> None:
        self.channel = channel
        self.scale = scale
        self.bound = _BROKEN[channel] * scale
        #: The first valid reading (all three axes finite), and whether every valid reading
        #: since is the same.
        self.first: np.ndarray | None = None
        self.same = True
        #: The first reading beyond any physical range: (sample, axis, value, line).
        self.broken: tuple[int, int, float, int | None] | None = None
        #: Valid readings, those of norm 0, those of a norm far from the model's.
        self.valid = self.zero = self.off = 0
        #: Per axis: the largest finite |value| so far, the samples at it, the samples in
        #: runs of two or more at it (each counted once its successor is known), and where
        #: the first of those is.
        self.tops = [-np.inf] * 3
        self.at_top = [0] * 3
        self.in_runs = [0] * 3
        self.first_in_run: list[str | None] = [None] * 3
        #: The last two samples' |value| and where they are, for the runs across blocks.
        self.tail = np.empty((0, 3))
        self.tail_where: list[str] = []

    @property
    def constant(self) -> bool:
        return self.first is not None and self.same

    def add(self, block: np.ndarray, start: int, lines: np.ndarray | None) -> None:
        valid = _valid(block)
        values = block[valid]
        if len(values):
            if self.first is None:
                self.first = values[0].copy()
            self.same = self.same and bool((values == self.first).all())
        if self.broken is None:
            bad = np.abs(block) > self.bound
            if bad.any():
                row, axis = (int(i) for i in np.argwhere(bad)[0])
                self.broken = (start + row, axis, float(block[row, axis]),
                               None if lines is None else int(lines[row]))
        if self.channel != "gyr":
            # A broken reading (1e300) overflows its norm; it is an error once the
            # recording's end is reached, the norms of no use then.
            with np.errstate(over="ignore"):
                norms = np.linalg.norm(values, axis=1)
            ratio = norms / self.scale
            self.valid += len(norms)
            self.zero += int((norms == 0).sum())
            self.off += int(((ratio > _NORM_FACTOR) | (ratio < 1 / _NORM_FACTOR)).sum())
        self._add_runs(np.abs(block), start, lines)

    def _add_runs(self, magnitude: np.ndarray, start: int, lines: np.ndarray | None) -> None:
        joined = np.concatenate([self.tail, magnitude])
        k = len(self.tail)

        def where(p: int) -> str:
            if p < k:
                return self.tail_where[p]
            return f"line {int(lines[p - k])}" if lines is not None else f"sample {start + p - k}"

        for axis in range(3):
            column = magnitude[:, axis]
            finite = column[np.isfinite(column)]
            if len(finite) and finite.max() > self.tops[axis]:
                # Every sample before is below the new largest value.
                self.tops[axis] = float(finite.max())
                self.at_top[axis] = self.in_runs[axis] = 0
                self.first_in_run[axis] = None
            at = joined[:, axis] == self.tops[axis]
            self.at_top[axis] += int(at[k:].sum())
            # Settled here: from the last sample of the block before to the last but one of
            # this block, each between two known neighbours.
            first = max(k - 1, 0)
            beside = np.zeros_like(at)
            beside[1:] = at[:-1]
            beside[:-1] |= at[1:]
            runs = first + np.flatnonzero((at & beside)[first:-1])
            self.in_runs[axis] += len(runs)
            if len(runs) and self.first_in_run[axis] is None:
                self.first_in_run[axis] = where(int(runs[0]))
        self.tail_where = [where(p) for p in range(max(len(joined) - 2, 0), len(joined))]
        self.tail = joined[-2:]

    def _runs(self, axis: int) -> tuple[int, str | None]:
        """The samples in runs at the axis's top, with the last sample of the recording
        settled (it has no successor), and where the first of them is."""
        at = self.tail[:, axis] == self.tops[axis]
        last = bool(len(at) >= 2 and at[-1] and at[-2])
        first = self.first_in_run[axis]
        if last and first is None:
            first = self.tail_where[-1]
        return self.in_runs[axis] + last, first

    def raise_broken(self, source: str | None, name: str) -> None:
        if self.broken is None:
            return
        row, axis, value, line = self.broken
        unit = {"gyr": " rad/s", "acc": " m/s^2"}.get(self.channel, "")
        raise RecordingError(
            source or "<recording>",
            f"value {value:g} is beyond any physical reading (over {self.bound:g}"
            f"{unit})" + ("" if line is not None else f" at sample {row}"),
            line=line,
            column=f"{name}_{AXES[axis]}",
            fix="fix the cell, or empty it and track with --missing skip (missing='skip')",
        )

    def off_norm(self) -> str | None:
        """``"zero"`` for a channel reading zeros, ``"norm"`` for one whose norm is far
        from the model's gravity or field nearly everywhere, else None."""
        if self.channel == "gyr" or not self.valid:
            return None
        if self.zero == self.valid:
            return "zero"
        return "norm" if self.off / self.valid >= _NORM_SHARE else None

    def norm_problem(self, median: float) -> str:
        what = "gravity" if self.channel == "acc" else "field"
        hint = (
            _acc_unit(median, self.scale) if self.channel == "acc"
            else "an uncalibrated magnetometer, or another unit: limbtrack calibrate mag "
            "--normalize scales it"
        )
        return (
            f"has a norm of {median:.3g} (median), not near the model's {what} "
            f"{self.scale:.3g}, on {self.off / self.valid:.0%} of the samples ({hint})"
        )

    def stuck_problem(self, moving: list[str]) -> str:
        assert self.first is not None
        value = ", ".join(f"{v:g}" for v in self.first)
        return (
            f"reads the same value [{value}] on every sample while its sensor's "
            f"{' and '.join(moving)} change (a stuck sensor?)"
        )

    def clipped_axes(self) -> list[int]:
        """The axes clipped at their range: several samples, in runs, at exactly the
        largest |value|. A smooth motion peaks once and, even quantized, rarely stays on its
        peak value for two samples."""
        return [axis for axis in range(3) if self.tops[axis] > 0
                and self._runs(axis)[0] >= _CLIP_SAMPLES]

    def clipped_problem(self) -> str:
        described = [
            f"{AXES[axis]} at +-{self.tops[axis]:g} on {self.at_top[axis]} samples, from "
            f"{self._runs(axis)[1]} on"
            for axis in self.clipped_axes()
        ]
        return (
            f"sits at exactly its largest |value| for runs of samples ({'; '.join(described)}): "
            "clipped at the sensor's range?"
        )


def _acc_unit(median: float, gravity: float) -> str:
    """What an accelerometer's median norm says of its readings' unit: the unit in which
    ``gravity`` reads that norm, where one does; else that none does, with the numbers."""
    at_rest = {unit: gravity / size for unit, size in _ACC_UNITS.items()}
    for unit, norm in at_rest.items():
        if abs(median / norm - 1) <= _UNIT_FIT:
            return f"readings in {unit}? gravity reads {norm:.3g} in it"
    listed = ", ".join(f"{norm:.3g} in {unit}" for unit, norm in at_rest.items())
    return f"no unit explains the norm: gravity reads {listed}; a miscalibrated or broken sensor?"
