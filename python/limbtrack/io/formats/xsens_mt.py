"""Xsens MT Manager text exports (MTw Awinda, MTi): one file per sensor.

The layout, as MT Manager exports it and OpenSim's ``XsensDataReader`` reads it: comment
lines starting with ``//``, some of them ``// key: value`` (``Update Rate: 100.0Hz``,
``DeviceId: 00B42D4F``); a tab-separated header (``PacketCounter``, ``SampleTimeFine``, ...,
``Acc_X``, ``Acc_Y``, ``Acc_Z``, ``Gyr_X``, ..., ``Mag_X``, ...); one tab-separated row per
packet, with empty or ``NaN`` cells for what a packet lacks.

Units, from the MTw Awinda user manual's table of exported data: ``Acc`` m/s^2, ``Gyr``
rad/s (deg/s where the export settings say so: ``--unit gyr=deg/s``), ``Mag`` arbitrary units
where the field at Xsens' calibration site is 1. ``PacketCounter`` wraps at 65536;
``SampleTimeFine`` counts a 10 kHz clock (100 µs ticks) and wraps at 2^32.

The sensors of one Awinda recording share the station's packet counter, so their files are
matched packet by packet. Times are ``SampleTimeFine``'s where every packet has one, else the
packet counter over the update rate (the ``Update Rate`` comment, or ``--rate``).
"""

from __future__ import annotations

import os
import re

import numpy as np

from limbtrack.io.formats.sources import ReadOptions, SensorStream, in_si, unwrapped, xsens_channels
from limbtrack.io.formats.table import Header, RecordingError
from limbtrack.io.formats.text import read_text_table
from limbtrack.io.formats.units import check_mag_unit

__all__ = ["NAME", "detect", "read"]

NAME = "xsens-mt"
DESCRIPTION = "Xsens MT Manager text export (.txt, tab-separated, '//' comments)"
COUNTER_WRAP = 65536.0
TICKS_PER_SECOND = 10_000.0
CLOCK_WRAP = 2.0**32
UNITS = {"gyr": "rad/s", "acc": "m/s^2", "mag": "normalized"}
_EXPECTED = ("an MT Manager export: '//' comment lines, then a tab-separated header with "
             "PacketCounter, SampleTimeFine, Acc_X, ..., Gyr_X, ..., Mag_X, ...")


def detect(path: str, head: str) -> bool:
    first = next((line for line in head.splitlines() if line.strip()), "")
    return first.startswith("//") or "PacketCounter" in first.split("\t")


def read(path: str, options: ReadOptions) -> list[SensorStream]:
    channels: dict[str, list[int]] = {}
    time_columns: list[int] = []

    def select(header: Header) -> list[int]:
        channels.update(xsens_channels(header, "export the calibrated inertial data: Acc, "
                                       "Gyr (and Mag) in the sensor frame"))
        time_columns.extend(header.names.index(n) for n in ("PacketCounter", "SampleTimeFine")
                            if n in header.names)
        if not time_columns:
            raise header.error("no PacketCounter or SampleTimeFine column",
                               fix="export the packet counter or the sample time")
        return time_columns + [i for c in channels.values() for i in c]

    table = read_text_table(path, "\t", lambda row: not row[0].startswith("//"), select,
                            _EXPECTED)
    header = table.header
    comments = dict(_comment(row) for row in table.preamble)
    counter = _column(table, "PacketCounter")
    clock = _column(table, "SampleTimeFine")
    lines = table.lines
    key: np.ndarray
    if clock is not None and not np.isnan(clock).any():
        ticks = unwrapped(header, clock, lines, header.names.index("SampleTimeFine"), CLOCK_WRAP)
        t = (ticks - ticks[0]) / TICKS_PER_SECOND
    elif counter is None:
        raise header.error(
            "SampleTimeFine has empty cells and there is no PacketCounter",
            col=header.names.index("SampleTimeFine"),
            fix="export the packet counter, or the sample time of every packet",
        )
    else:
        t = None
    if counter is not None:
        key = unwrapped(header, counter, lines, header.names.index("PacketCounter"),
                        COUNTER_WRAP)
        exact, wrap = True, COUNTER_WRAP
        if t is None:
            t = (key - key[0]) / _rate(path, comments, options)
    else:
        key, exact, wrap = ticks, False, CLOCK_WRAP
    assert t is not None
    units = {**UNITS, **options.units}
    return [SensorStream(
        label=_label(path, comments), source=header.source, key=key, exact=exact, t=t,
        wrap=wrap, readings=in_si(table.blocks(channels), units),
        mag_unit=check_mag_unit(units["mag"]),
    )]


def _column(table, name: str) -> np.ndarray | None:  # type: ignore[no-untyped-def]
    return table.column(name) if name in table.header.names else None


def _comment(row: list[str]) -> tuple[str, str]:
    key, _, value = "\t".join(row).lstrip("/").partition(":")
    return key.strip(), value.strip()


_RATE = re.compile(r"^\s*([0-9.]+)\s*(Hz)?\s*$", re.I)


def _rate(path: str, comments: dict[str, str], options: ReadOptions) -> float:
    if options.rate is not None:
        return options.rate
    match = _RATE.match(comments.get("Update Rate", ""))
    if match and float(match[1]) > 0:
        return float(match[1])
    raise RecordingError(
        path, "SampleTimeFine is not exported, and no '// Update Rate: ...Hz' comment gives "
        "the rate of the packet counter", fix="give the rate with --rate HZ",
    )


_DEVICE_ID = re.compile(r"_([0-9A-Fa-f]{8})$")


def _label(path: str, comments: dict[str, str]) -> str:
    """The sensor's device id: from the comments, else from MT Manager's file name
    ``<log>_<DeviceId>.txt``, else the file name."""
    if comments.get("DeviceId"):
        return comments["DeviceId"]
    stem = os.path.splitext(os.path.basename(path))[0]
    match = _DEVICE_ID.search(stem)
    return match[1] if match else stem
