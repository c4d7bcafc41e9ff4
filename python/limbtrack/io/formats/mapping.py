"""Any delimited text table, read through a column mapping in TOML.

A mapping says which source column is which reading, in which unit, and where the time is::

    delimiter = ","          # one character; "\\t" for tabs (default ",")
    comment = "#"            # lines starting with it are skipped (optional)
    skip_lines = 0           # lines before the header, blank ones not counted (optional)

    [time]
    column = "timestamp"     # leave out for samples 1 / rate_hz apart
    unit = "ms"              # s, ms, us, ns, or ticks (a counter at rate_hz)
    rate_hz = 100.0          # with unit = "ticks", or without a column
    wrap = 4294967296        # optional: the column starts again from 0 at this value

    [units]                  # of every column of a channel (default: rad/s, m/s^2, uT)
    gyr = "deg/s"            # rad/s, deg/s
    acc = "g"                # m/s^2, g (standard gravity)
    mag = "uT"               # uT, nT, mT, T, Gauss, mGauss, normalized
    field_strength = "48uT"  # optional: the local field (default: each sensor's median norm)

    [columns]                # source column = limbtrack column
    GyroX = "upperarm_gyr_x"
    "Acc X" = { to = "upperarm_acc_x", unit = "m/s^2" }

A limbtrack column is ``<sensor>_<gyr|acc|mag>_<x|y|z>``, or ``<gyr|acc|mag>_<x|y|z>`` for a
file of one sensor named on the command line (``forearm=fa.csv``). Files read with one
mapping are matched by time, to the nearest sample; with ``unit = "ticks"``, by counter.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from limbtrack.io.formats.sources import ReadOptions, SensorStream, in_si, unwrapped
from limbtrack.io.formats.table import Header, abbreviated
from limbtrack.io.formats.text import read_text_table
from limbtrack.io.formats.units import (
    ACC_UNITS,
    GYR_UNITS,
    MAG_UNITS,
    TIME_UNITS,
    parse_field_strength,
)

if sys.version_info >= (3, 11):
    import tomllib
else:
    import tomli as tomllib

__all__ = ["NAME", "ColumnMapping", "detect", "load_mapping", "read"]

NAME = "mapping"
DESCRIPTION = "any delimited text table, through a column mapping (--mapping MAP.toml)"
DEFAULT_UNITS = {"gyr": "rad/s", "acc": "m/s^2", "mag": "uT"}
_UNIT_CHOICES = {"gyr": list(GYR_UNITS), "acc": list(ACC_UNITS), "mag": MAG_UNITS}
_KEYS = {"": {"delimiter", "comment", "skip_lines", "time", "units", "columns"},
         "time": {"column", "unit", "rate_hz", "wrap"},
         "units": {"gyr", "acc", "mag", "field_strength"}}


@dataclass
class ColumnMapping:
    """A parsed mapping file: see the module's description for the keys."""

    source: str
    delimiter: str = ","
    comment: str | None = None
    skip_lines: int = 0
    time_column: str | None = None
    time_unit: str = "s"
    rate_hz: float | None = None
    wrap: float | None = None
    field_strength: tuple[float, str | None] | None = None
    #: source column -> (sensor or "", channel, axis index)
    columns: dict[str, tuple[str, str, int]] = field(default_factory=dict)
    #: (sensor or "", channel) -> unit
    units: dict[tuple[str, str], str] = field(default_factory=dict)


def detect(path: str, head: str) -> bool:
    # A mapping is chosen on the command line, never guessed.
    return False


def load_mapping(path: str | os.PathLike[str]) -> ColumnMapping:
    """Read and check a mapping file; ``ValueError`` naming the file and the key otherwise."""
    source = os.fspath(path)
    with open(source, "rb") as f:
        try:
            data = tomllib.load(f)
        except tomllib.TOMLDecodeError as e:
            raise ValueError(f"{source}: not valid TOML ({e})") from None
        except UnicodeDecodeError as e:
            raise ValueError(f"{source}: not a UTF-8 text file (undecodable byte at offset "
                             f"{e.start}); a mapping is a TOML file") from None
    return _parse(source, data)


def _parse(source: str, data: dict[str, Any]) -> ColumnMapping:
    def fail(key: str, problem: str) -> ValueError:
        return ValueError(f"{source}: {key}: {problem}")

    for table, allowed in _KEYS.items():
        entries = data if not table else data.get(table, {})
        if not isinstance(entries, dict):
            raise fail(f"[{table}]", "must be a table")
        for key in entries:
            if key not in allowed:
                where = f"[{table}] {key}" if table else key
                raise fail(where, f"unknown key; known: {', '.join(sorted(allowed))}")
    out = ColumnMapping(source)
    delimiter = data.get("delimiter", ",")
    if not isinstance(delimiter, str) or len(delimiter) != 1:
        raise fail("delimiter", f"{delimiter!r} is not one character (\"\\t\" for a tab)")
    out.delimiter = delimiter
    comment = data.get("comment")
    if comment is not None and (not isinstance(comment, str) or not comment):
        raise fail("comment", "must be the text comment lines start with")
    out.comment = comment
    skip = data.get("skip_lines", 0)
    if not isinstance(skip, int) or skip < 0:
        raise fail("skip_lines", f"{skip!r} is not a number of lines")
    out.skip_lines = skip
    _parse_time(out, data.get("time", {}), fail)
    units = data.get("units", {})
    defaults = dict(DEFAULT_UNITS)
    for channel in ("gyr", "acc", "mag"):
        if channel in units:
            defaults[channel] = _unit(units[channel], channel, f"[units] {channel}", fail)
    if "field_strength" in units:
        try:
            out.field_strength = parse_field_strength(units["field_strength"])
        except ValueError as e:
            raise fail("[units] field_strength", str(e)) from None
    columns = data.get("columns")
    if not isinstance(columns, dict) or not columns:
        raise fail("[columns]", "the mapping needs a table [columns] of source column = "
                   "limbtrack column, e.g. GyroX = \"forearm_gyr_x\"")
    for name, target in columns.items():
        where = f"[columns] {name!r}"
        unit = None
        if isinstance(target, dict):
            extra = set(target) - {"to", "unit"}
            if extra or "to" not in target:
                raise fail(where, "a table here has the keys to and unit, e.g. "
                           "{ to = \"forearm_gyr_x\", unit = \"deg/s\" }")
            target, unit = target["to"], target.get("unit")
        if not isinstance(target, str):
            raise fail(where, "must name a limbtrack column such as \"forearm_gyr_x\"")
        sensor, channel, axis = _target(target, where, fail)
        if (sensor, channel, axis) in out.columns.values():
            raise fail(where, f"{target!r} is the target of another column too")
        out.columns[name] = (sensor, channel, axis)
        chosen = _unit(unit, channel, where, fail) if unit is not None else defaults[channel]
        if out.units.setdefault((sensor, channel), chosen) != chosen:
            raise fail(where, f"the axes of {sensor + '_' if sensor else ''}{channel} need one "
                       f"unit, not {out.units[(sensor, channel)]} and {chosen}")
    for sensor, channel in out.units:
        axes = {a for s, c, a in out.columns.values() if (s, c) == (sensor, channel)}
        if axes != {0, 1, 2}:
            lacking = ", ".join("xyz"[a] for a in range(3) if a not in axes)
            raise fail("[columns]", f"{sensor + '_' if sensor else ''}{channel} has no source "
                       f"column for the axis {lacking}: map all three")
    return out


def _parse_time(out: ColumnMapping, time: dict[str, Any], fail) -> None:  # type: ignore[no-untyped-def]
    column = time.get("column")
    if column is not None and not isinstance(column, str):
        raise fail("[time] column", "must be the name of the time column")
    out.time_column = column
    unit = time.get("unit", "s")
    if unit not in (*TIME_UNITS, "ticks"):
        raise fail("[time] unit", f"{unit!r}; known: {', '.join([*TIME_UNITS, 'ticks'])}")
    out.time_unit = unit
    rate = time.get("rate_hz")
    if rate is not None and (not isinstance(rate, (int, float)) or not rate > 0):
        raise fail("[time] rate_hz", f"{rate!r} is not a positive rate")
    out.rate_hz = None if rate is None else float(rate)
    if (unit == "ticks" or column is None) and out.rate_hz is None:
        raise fail("[time]", "rate_hz is needed " + (
            "with unit = \"ticks\"" if column is not None else "without a time column"))
    wrap = time.get("wrap")
    if wrap is not None and (not isinstance(wrap, (int, float)) or not wrap > 0):
        raise fail("[time] wrap", f"{wrap!r} is not a positive value")
    out.wrap = None if wrap is None else float(wrap)


def _unit(unit: Any, channel: str, where: str, fail) -> str:  # type: ignore[no-untyped-def]
    if unit not in _UNIT_CHOICES[channel]:
        raise fail(where, f"unknown {channel} unit {unit!r}; known: "
                   f"{', '.join(_UNIT_CHOICES[channel])}")
    return str(unit)


def _target(target: str, where: str, fail) -> tuple[str, str, int]:  # type: ignore[no-untyped-def]
    parts = target.rsplit("_", 2)
    if len(parts) == 2:
        parts = ["", *parts]
    if len(parts) != 3 or parts[1] not in DEFAULT_UNITS or parts[2] not in ("x", "y", "z"):
        raise fail(where, f"{target!r} is not a limbtrack column: <sensor>_<gyr|acc|mag>_<x|y|z>"
                   ", or <gyr|acc|mag>_<x|y|z> for a file of one sensor")
    if "," in parts[0]:
        raise fail(where, f"sensor name {parts[0]!r} has a ','")
    return parts[0], parts[1], "xyz".index(parts[2])


def read(path: str, options: ReadOptions) -> list[SensorStream]:
    mapping = options.mapping
    if not isinstance(mapping, ColumnMapping):
        raise ValueError(f"{path}: the mapping format needs --mapping MAP.toml")
    skipped = [0]

    def is_header(row: list[str]) -> bool:
        skipped[0] += 1
        return skipped[0] > mapping.skip_lines and not (
            mapping.comment and row[0].startswith(mapping.comment))

    def select(header: Header) -> list[int]:
        wanted = ([mapping.time_column] if mapping.time_column else []) + list(mapping.columns)
        lacking = [n for n in wanted if n not in header.names]
        if lacking:
            raise header.error(
                f"no column {', '.join(map(repr, lacking))} (mapping {mapping.source})",
                fix=f"the header has {abbreviated(header.names, quoted=True)}; correct the "
                "mapping",
            )
        return [header.names.index(n) for n in wanted]

    table = read_text_table(
        path, mapping.delimiter, is_header, select,
        f"a header line naming the columns of the mapping {mapping.source}", mapping.comment,
    )
    key, t, exact = _time(table.header, table, mapping)
    sensors: dict[str, dict[str, list[int]]] = {}
    for name, (sensor, channel, axis) in mapping.columns.items():
        cols = sensors.setdefault(sensor, {}).setdefault(channel, [0, 0, 0])
        cols[axis] = table.header.names.index(name)
    streams = []
    for sensor, channels in sensors.items():
        units = {**{c: mapping.units[(sensor, c)] for c in channels}, **options.units}
        streams.append(SensorStream(
            label=sensor or os.path.splitext(os.path.basename(path))[0], source=path,
            key=key, exact=exact, t=t, wrap=mapping.wrap,
            readings=in_si(table.blocks(channels), units), mag_unit=units.get("mag"),
        ))
    return streams


def _time(header: Header, table, mapping: ColumnMapping) -> tuple[np.ndarray, np.ndarray, bool]:  # type: ignore[no-untyped-def]
    if mapping.time_column is None:
        assert mapping.rate_hz is not None
        t = np.arange(len(table.lines)) / mapping.rate_hz
        return t, t, False
    col = header.names.index(mapping.time_column)
    key = unwrapped(header, table.column(mapping.time_column), table.lines, col, mapping.wrap)
    if mapping.time_unit == "ticks":
        assert mapping.rate_hz is not None
        return key, (key - key[0]) / mapping.rate_hz, True
    return key, (key - key[0]) * TIME_UNITS[mapping.time_unit], False
