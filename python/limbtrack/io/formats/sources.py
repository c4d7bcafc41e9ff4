"""Recordings of other tools (Xsens, APDM, any table with a column mapping) turned into
limbtrack recordings.

A source module reads one file into :class:`SensorStream` objects, one per sensor, in SI
units (the magnetometer in its own unit); :func:`assemble` names them as the model's sensors,
puts their samples side by side and scales the magnetometers for the model.

Samples of different sensors are put side by side by a key each stream carries: a packet
counter, matched exactly (Xsens MT Manager exports of one recording share the counter of the
Awinda station), or a time, matched to the nearest within half a sample period (clocks that
were synchronized: Xsens DOT after its sync, the sensors of one APDM file). Samples of one
sensor without a counterpart in every other are left out and counted.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from limbtrack._core import Model
from limbtrack.io.formats.table import Header, RecordingError, first_out_of_order
from limbtrack.io.formats.units import channel_factor, field_scale, unwrap

__all__ = ["ConvertWarning", "Input", "ReadOptions", "SensorStream", "assemble", "in_si",
           "triples", "unwrapped", "xsens_channels"]

CHANNELS = ("gyr", "acc", "mag")


class ConvertWarning(UserWarning):
    """Something a conversion left out or could not check: sensors of a file that the model
    does not have, samples without a counterpart, channels the model uses but no file has."""


@dataclass
class Input:
    """One file to convert, with the model sensor it holds where the command line names it
    (``forearm=fa.txt``)."""

    path: str
    sensor: str | None = None

    @classmethod
    def parse(cls, text: str | os.PathLike[str]) -> Input:
        """``FILE`` or ``SENSOR=FILE``; a name that is an existing file is a file, '=' or
        not, and so is a path object."""
        if not isinstance(text, str):
            return cls(os.fspath(text))
        name, eq, path = text.partition("=")
        if eq and name and path and not os.path.exists(text):
            return cls(path, name)
        return cls(text)


@dataclass
class SensorStream:
    """One sensor's samples from one file.

    Attributes:
        label: the sensor's name in its file (a device tag or id, an APDM label).
        source: the file.
        key: what matches its samples with other sensors', increasing: a counter, or a
            clock's time in any unit.
        exact: whether ``key`` is a counter, matched exactly (else a time, matched to the
            nearest sample within half the reference sensor's median period).
        t: sample times [s], any origin, strictly increasing.
        wrap: where ``key`` came from a counter or clock that wraps, the wrap period in its
            units: the files' counters are then matched in the same period.
        readings: channel -> (N, 3): gyr in rad/s, acc in m/s^2, mag in ``mag_unit``.
        mag_unit: the magnetometer's unit (:data:`limbtrack.io.formats.units.MAG_UNITS`).
        sensor: the model sensor the command line named for it, if any.
        aliases: per model name, the model sensor the format knows it as (a vendor example's
            segments as a built-in body's sensors); the command line's names come first.
    """

    label: str
    source: str
    key: np.ndarray
    exact: bool
    t: np.ndarray
    wrap: float | None
    readings: dict[str, np.ndarray]
    mag_unit: str | None = None
    sensor: str | None = None
    aliases: dict[str, str] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)

    @property
    def name(self) -> str:
        return self.sensor or self.label

    def where(self) -> str:
        return f"{self.label!r} of {self.source}" if self.label != self.source else self.source


@dataclass
class ReadOptions:
    """What the command line says of every input: units in place of a format's own
    (channel -> unit), the sample rate where a file has no clock, and the column mapping."""

    units: dict[str, str] = field(default_factory=dict)
    rate: float | None = None
    mapping: object | None = None


def in_si(readings: dict[str, np.ndarray], units: Mapping[str, str]) -> dict[str, np.ndarray]:
    """Gyroscope and accelerometer readings in ``units`` turned into rad/s and m/s^2; the
    magnetometer's stay in their unit, for :func:`assemble` to scale."""
    # A broken reading too large for a double once converted (1e308 g) is an infinity, which
    # the recording's checks name as no physical reading.
    with np.errstate(over="ignore"):
        return {channel: values if channel == "mag"
                else values * channel_factor(channel, units[channel])
                for channel, values in readings.items()}


def triples(header: Header, names: Mapping[str, str]) -> dict[str, list[int]]:
    """The columns of each channel whose three names ``names[channel]`` formats with X, Y and
    Z are in the header (all three, or none: an error)."""
    found = {}
    for channel, pattern in names.items():
        wanted = [pattern.format(axis) for axis in "XYZ"]
        have = [n for n in wanted if n in header.names]
        if have and len(have) < 3:
            lacking = [n for n in wanted if n not in header.names]
            raise header.error(f"has {', '.join(have)} but not {', '.join(lacking)}",
                               fix="export the three axes of each quantity")
        if have:
            found[channel] = [header.names.index(n) for n in wanted]
    return found


def xsens_channels(header: Header, fix: str) -> dict[str, list[int]]:
    """The Acc, Gyr and Mag columns of an Xsens export, which are in the sensor frame;
    ``FreeAcc`` without ``Acc`` is refused: it is the earth frame's acceleration with gravity
    taken out, which no accelerometer reads."""
    channels = triples(header, {"gyr": "Gyr_{}", "acc": "Acc_{}", "mag": "Mag_{}"})
    if "acc" not in channels and "FreeAcc_X" in header.names:
        raise header.error(
            "has FreeAcc but no Acc columns: free acceleration is in the earth frame with "
            "gravity taken out, not what the accelerometer reads", col=header.names.index(
                "FreeAcc_X"), fix=fix)
    if not channels:
        raise header.error("no Acc_X, Gyr_X or Mag_X columns", fix=fix)
    return channels


def unwrapped(
    header: Header, values: np.ndarray, lines: np.ndarray | None, col: int, modulus: float | None
) -> np.ndarray:
    """A counter or clock column as one that increases throughout (unwrapped at
    ``modulus``), or an error naming the line where it is missing or does not increase."""
    missing = np.flatnonzero(np.isnan(values))
    if missing.size:
        raise header.error("empty cell", line=_line(lines, missing[0]), col=col,
                           fix=f"every sample needs its {header.names[col]}")
    if modulus is None:
        out, first_bad = values, first_out_of_order(values)
    else:
        out, first_bad = unwrap(values, modulus)
    if first_bad is not None:
        now, before = values[first_bad], values[first_bad - 1]
        raise header.error(
            f"{now:.17g} does not come after the previous sample's {before:.17g}"
            + ("" if lines is not None else f" (row {first_bad + 1})"),
            line=_line(lines, first_bad), col=col,
            fix="samples must be in time order, each once (drop repeated samples)",
        )
    return out


def _line(lines: np.ndarray | None, row: int) -> int | None:
    return None if lines is None else int(lines[row])


def assemble(
    streams: Sequence[SensorStream],
    model: Model,
    names: Mapping[str, str] | None = None,
    field_strength: tuple[float, str | None] | None = None,
) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """The samples of ``streams`` as a recording of ``model``: its times (from 0 at the first
    sample every sensor has), readings and column names.

    ``names`` maps a model sensor to the label of a stream (``--sensor forearm=00B421E6``);
    a stream named on the command line keeps its name; any other is known by its label.
    Streams whose name is not one of the model's sensors are left out with a
    :class:`ConvertWarning`; a model sensor that no stream gives is a ``ValueError``.
    ``field_strength`` is the local field strength (value, unit or None for the readings'
    own unit); without it each magnetometer is scaled by its own median norm.
    """
    by_sensor = _name(streams, model, dict(names or {}))
    ordered = [by_sensor[s] for s in model.sensor_names]
    rows = _match(ordered)
    reference = ordered[0]
    t0 = reference.t[rows[0][0]]
    t = reference.t[rows[0]] - t0
    norm = _field_norm(model)
    blocks, columns = [], []
    # Per channel, the model's sensors whose input has none: one line each, not one a sensor.
    lacking: dict[str, list[tuple[str, SensorStream]]] = {}
    for sensor, stream, index in zip(model.sensor_names, ordered, rows, strict=True):
        for channel in CHANNELS:
            if channel not in stream.readings:
                if channel in model.channels(sensor):
                    lacking.setdefault(channel, []).append((sensor, stream))
                continue
            values = stream.readings[channel][index]
            if channel == "mag":
                try:
                    values = values * field_scale(stream.mag_unit or "normalized", field_strength,
                                                  values, norm)
                except ValueError as e:
                    raise RecordingError(stream.source, f"sensor {stream.label!r}: {e}") from None
            blocks.append(values)
            columns += [f"{sensor}_{channel}_{axis}" for axis in "xyz"]
        left_out = len(stream) - len(index)
        if left_out:
            warnings.warn(ConvertWarning(
                f"{stream.where()}: {left_out} of {len(stream)} samples have no counterpart in "
                "every other sensor and are left out"
            ), stacklevel=2)
    for channel, missing in lacking.items():
        if len(missing) == 1:
            (sensor, stream), = missing
            what = f"{stream.where()} has"
            fix = f"--ignore {sensor}_{channel}"
        else:
            what = f"{len(missing)} sensors ({', '.join(s for s, _ in missing)}) have"
            every = len(missing) == sum(channel in model.channels(s) for s in model.sensor_names)
            fix = (f"--no-{channel}" if every and channel != "gyr"
                   else "--ignore " + ",".join(f"{s}_{channel}" for s, _ in missing))
        warnings.warn(ConvertWarning(
            f"{what} no {channel} readings, which model {model.name!r} uses: track it with "
            f"{fix}"
        ), stacklevel=2)
    return t, np.hstack(blocks), columns


def _name(
    streams: Sequence[SensorStream], model: Model, names: dict[str, str]
) -> dict[str, SensorStream]:
    sensors = list(model.sensor_names)
    labels = [s.label for s in streams]
    for sensor, label in names.items():
        if sensor not in sensors:
            raise ValueError(f"--sensor {sensor}={label}: model {model.name!r} has no sensor "
                             f"{sensor!r}; its sensors are {', '.join(sensors)}")
        if label not in labels:
            raise ValueError(f"--sensor {sensor}={label}: no input has a sensor labelled "
                             f"{label!r}; the labels are {', '.join(map(repr, labels))}")
    by_label = {label: sensor for sensor, label in names.items()}
    found: dict[str, SensorStream] = {}
    ignored = []
    for stream in streams:
        if stream.sensor is None and stream.label in by_label:
            stream.sensor = by_label[stream.label]
        elif stream.sensor is None and model.name in stream.aliases:
            named = stream.aliases[model.name]
            # A sensor the command line gave another stream keeps that one.
            stream.sensor = named if named not in names else None
        if stream.sensor is not None and stream.sensor not in sensors:
            raise ValueError(f"{stream.sensor}={stream.source}: model {model.name!r} has no "
                             f"sensor {stream.sensor!r}; its sensors are {', '.join(sensors)}")
        if stream.name not in sensors:
            ignored.append(stream)
            continue
        if stream.name in found:
            raise ValueError(f"both {found[stream.name].where()} and {stream.where()} would be "
                             f"sensor {stream.name!r}; name each input once")
        found[stream.name] = stream
    missing = [s for s in sensors if s not in found]
    if missing:
        unnamed = [repr(s.label) for s in ignored]
        raise ValueError(
            f"model {model.name!r} has the sensor{'s' if len(missing) > 1 else ''} "
            f"{', '.join(missing)}, which no input gives"
            + (f"; the inputs' sensors are labelled {', '.join(unnamed)}" if unnamed else "")
            + f": name them, e.g. {missing[0]}=FILE or --sensor {missing[0]}=LABEL"
        )
    if ignored:
        warnings.warn(ConvertWarning(
            f"left out the sensors {', '.join(s.where() for s in ignored)}: model "
            f"{model.name!r} has no sensor of that name (name one with --sensor SENSOR=LABEL)"
        ), stacklevel=3)
    return found


def _match(streams: list[SensorStream]) -> list[np.ndarray]:
    """For each stream, the indices of its samples that have a counterpart in every other
    stream, in the same order for all."""
    if len(streams) == 1:
        return [np.arange(len(streams[0]))]
    exact = all(s.exact for s in streams)
    reference = streams[0]
    if not exact and any(s.exact for s in streams):
        by = {True: [], False: []}  # type: dict[bool, list[str]]
        for s in streams:
            by[s.exact].append(s.where())
        raise ValueError(f"{', '.join(by[True])} match samples by packet counter, "
                         f"{', '.join(by[False])} by time: convert inputs of one kind together")
    # Keys in the wrap period of the reference's first sample: files that start on either
    # side of a wrap are unwrapped from different first values.
    keys = [s.key if s.wrap is None else
            s.key + np.round((reference.key[0] - s.key[0]) / s.wrap) * s.wrap for s in streams]
    if exact:
        common = keys[0]
        for key in keys[1:]:
            common = np.intersect1d(common, key, assume_unique=True)
        if not len(common):
            raise ValueError(_no_overlap(streams, "packet counters"))
        return [np.searchsorted(key, common) for key in keys]
    ref = keys[0]
    keep = np.ones(len(reference), dtype=bool)
    matches = []
    tolerance = float(np.median(np.diff(ref))) / 2 if len(ref) > 1 else np.inf
    for key in keys[1:]:
        j = np.clip(np.searchsorted(key, ref), 1, max(len(key) - 1, 1))
        j = np.where(np.abs(key[j - 1] - ref) <= np.abs(key[j] - ref), j - 1, j)
        j = np.minimum(j, len(key) - 1)
        distance = np.abs(key[j] - ref)
        # A sensor at a lower rate would serve one sample twice: the nearest keeps it.
        keep &= (distance <= tolerance) & _nearest_only(j, distance)
        matches.append(j)
    if not keep.any():
        raise ValueError(_no_overlap(streams, "times (are the sensors' clocks synchronized?)"))
    return [np.flatnonzero(keep), *(j[keep] for j in matches)]


def _nearest_only(j: np.ndarray, distance: np.ndarray) -> np.ndarray:
    order = np.lexsort((distance, j))
    first = np.ones(len(j), dtype=bool)
    first[order[1:]] = j[order[1:]] != j[order[:-1]]
    return first


def _no_overlap(streams: list[SensorStream], what: str) -> str:
    return (f"the inputs share no sample: their {what} do not meet "
            f"({', '.join(s.where() for s in streams)})")


def _field_norm(model: Model) -> float:
    from limbtrack.body.spec import model_spec

    return float(np.linalg.norm(model_spec(model)["field"]))
