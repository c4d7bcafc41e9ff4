"""Other tools' recordings as limbtrack recordings: Xsens MT Manager and Xsens DOT exports,
APDM Opal files, and any delimited table through a column mapping (:mod:`limbtrack.io.formats`).

    import limbtrack
    from limbtrack.io.convert import convert

    model = limbtrack.load_model("arm5")
    recording = convert(["upperarm=MT_0120_00B421E6.txt", "forearm=MT_0120_00B421ED.txt"], model)
    limbtrack.save_recording("rec.csv", recording)
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Mapping, Sequence

import numpy as np

from limbtrack._core import Model
from limbtrack.io.formats import SOURCES, source_format_of
from limbtrack.io.formats import mapping as mapping_format
from limbtrack.io.formats.qmt import QMT_LEFT_ARM, read_segments
from limbtrack.io.formats.sources import ConvertWarning, Input, ReadOptions, SensorStream, assemble
from limbtrack.io.formats.units import (
    MAG_UNITS,
    channel_factor,
    check_mag_unit,
    parse_field_strength,
)
from limbtrack.io.recording import AXES, Recording
from limbtrack.io.streams import same_file

__all__ = ["ConvertWarning", "Input", "convert", "load_qmt", "read_sensors"]


def read_sensors(
    inputs: Sequence[str | os.PathLike[str] | Input],
    format: str | None = None,
    mapping: str | os.PathLike[str] | mapping_format.ColumnMapping | None = None,
    units: Mapping[str, str] | None = None,
    rate: float | None = None,
) -> list[SensorStream]:
    """The sensors of every input, each file read in ``format`` (a name of
    :data:`limbtrack.io.formats.SOURCES`; default: the mapping's where one is given, else what
    the file's first bytes show). ``units`` (channel -> unit) replaces the formats' own
    units; ``rate`` is the sample rate of files whose packets carry no time."""
    if format is not None and format not in SOURCES:
        raise ValueError(f"unknown format {format!r}; known: {', '.join(SOURCES)}")
    if mapping is not None and format not in (None, mapping_format.NAME):
        raise ValueError(f"--mapping reads files in the {mapping_format.NAME} format, not {format}")
    if format == mapping_format.NAME and mapping is None:
        raise ValueError("the mapping format needs a mapping file: --mapping MAP.toml")
    if isinstance(mapping, (str, os.PathLike)):
        mapping = mapping_format.load_mapping(mapping)
    options = ReadOptions(units=_checked_units(units or {}), rate=rate, mapping=mapping)
    streams = []
    for given in inputs:
        entry = given if isinstance(given, Input) else Input.parse(given)
        if format is not None:
            module = SOURCES[format]
        elif mapping is not None:
            module = mapping_format
        else:
            module = source_format_of(entry.path)
        found = module.read(entry.path, options)
        if entry.sensor is not None:
            if len(found) != 1:
                raise ValueError(
                    f"{entry.sensor}={entry.path}: the file holds {len(found)} sensors "
                    f"({', '.join(repr(s.label) for s in found)}); name each with "
                    "--sensor SENSOR=LABEL instead"
                )
            found[0].sensor = entry.sensor
        streams += found
    return streams


def convert(
    inputs: Sequence[str | os.PathLike[str] | Input],
    model: Model,
    format: str | None = None,
    mapping: str | os.PathLike[str] | mapping_format.ColumnMapping | None = None,
    names: Mapping[str, str] | None = None,
    units: Mapping[str, str] | None = None,
    field_strength: str | float | None = None,
    rate: float | None = None,
) -> Recording:
    """A recording of ``model`` from other tools' files.

    ``inputs`` are paths, ``SENSOR=PATH`` for a file of one sensor, or :class:`Input`;
    ``names`` maps model sensors to the labels of the files' sensors (APDM's ``Label 0``,
    the DOT's tag, an MT's device id) where those are not the model's names. Readings come
    out in rad/s and m/s^2, magnetometers divided by the local field strength
    (``field_strength``, e.g. ``"48uT"`` or a number in the readings' unit; default: each
    sensor's median norm) and multiplied by the norm of the model's field. Samples are
    matched between sensors as :mod:`limbtrack.io.formats.sources` describes; what is left out
    is said in a :class:`ConvertWarning`. Errors are ``ValueError`` (a
    :class:`~limbtrack.io.formats.table.RecordingError` naming the file, line and column where a
    file is at fault; two sensors with the same readings, one file named for both or a copy,
    which would move as one) and ``OSError``.
    """
    if isinstance(mapping, (str, os.PathLike)):
        mapping = mapping_format.load_mapping(mapping)
    streams = read_sensors(inputs, format, mapping, units, rate)
    _refuse_twins(streams)
    strength: tuple[float, str | None] | None
    if field_strength is not None:
        strength = parse_field_strength(field_strength)
    elif isinstance(mapping, mapping_format.ColumnMapping):
        strength = mapping.field_strength
    else:
        strength = None
    t, z, columns = assemble(streams, model, names, strength)
    sources = list(dict.fromkeys(s.source for s in streams))
    return Recording(t, z, columns, ", ".join(sources))


def _refuse_twins(streams: Sequence[SensorStream]) -> None:
    """A ``ValueError`` naming two sensors whose readings are the same, sample for sample:
    no two sensors on a moving body read alike, so one file was given for both, or a copy."""
    for a, b in itertools.combinations(streams, 2):
        # Two of one name are the naming's error (assemble's).
        if a.name == b.name or a.readings.keys() != b.readings.keys() or not all(
            np.array_equal(a.readings[c], b.readings[c], equal_nan=True) for c in a.readings
        ):
            continue
        if a.source == b.source:
            where = f"both from {a.source}"
        elif same_file(a.source, b.source):
            where = f"from {a.source} and {b.source}, which are the same file"
        else:
            where = f"from {a.source} and {b.source} (a copy?)"
        raise ValueError(
            f"sensors {a.name!r} and {b.name!r} have the same readings, {where}: the recording "
            "would have them move as one; give each sensor its own file"
        )


def _checked_units(units: Mapping[str, str]) -> dict[str, str]:
    for channel, unit in units.items():
        if channel == "mag":
            check_mag_unit(unit)
        elif channel in ("gyr", "acc"):
            channel_factor(channel, unit)
        else:
            raise ValueError(f"unknown channel {channel!r} for a unit; channels: gyr, acc, mag "
                             f"(mag units: {', '.join(MAG_UNITS)})")
    return dict(units)


def load_qmt(path: str | os.PathLike[str], segments: Mapping[str, str] | None = None) -> Recording:
    """Read segments of a qmt-style ``.mat`` file (a time vector ``t`` and one struct per
    segment with ``gyr`` and ``acc``, N x 3) as a recording, for a model whose sensors are
    the segments' (:mod:`limbtrack.io.formats.qmt`; ``limbtrack convert`` reads any of them
    for any model).

    ``segments`` maps limbtrack sensor names to struct names (default: the left arm,
    ``QMT_LEFT_ARM``, for arm5-left; ``QMT_RIGHT_ARM`` is the right arm, for arm5). Columns
    are ``<sensor>_gyr_<axis>`` and ``<sensor>_acc_<axis>``; a struct's ``mag``, when present, is
    read too.
    """
    segments = dict(QMT_LEFT_ARM if segments is None else segments)
    if not segments:
        raise ValueError("load_qmt: name at least one segment")
    source, t, readings = read_segments(path, list(segments.values()))
    columns: list[str] = []
    blocks: list[np.ndarray] = []
    for sensor, struct in segments.items():
        for channel, values in readings[struct].items():
            blocks.append(values)
            columns += [f"{sensor}_{channel}_{a}" for a in AXES]
    return Recording(t, np.hstack(blocks), columns, source)
