"""Xsens DOT (Movella DOT) CSV exports: one file per sensor.

The layout, as the DOT app exports a recording: a preamble (``sep=,``, ``DeviceTag:,<tag>``,
``FirmwareVersion:,...``, ``StartTime:,...``, a copyright line, a blank line), then a
comma-separated header such as ``PacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z,Acc_X,
Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z`` (``Quat_W..Quat_Z`` in place of Euler, ``Mag_X..Mag_Z``
where exported) and one row per sample.

Units, from the Xsens DOT user manual (sections "Calibrated inertial data and magnetic field
data" and "Timestamp and packet counter"): acceleration m/s^2, angular velocity deg/s,
magnetic field in arbitrary units normalized to the field strength at Xsens' calibration;
``SampleTimeFine`` in µs of the sensor's clock, wrapping at 2^32 (about 72 minutes).
Orientation columns are not read: limbtrack estimates its own. ``FreeAcc`` (the earth
frame's acceleration without gravity) is not a reading of the sensor and is refused.

Each DOT counts its own packets; the DOT app's synchronization sets their clocks alike, so
the files of one recording are matched by ``SampleTimeFine``, to the nearest sample.
"""

from __future__ import annotations

import os

from limbtrack.io.formats.sources import ReadOptions, SensorStream, in_si, unwrapped, xsens_channels
from limbtrack.io.formats.table import Header
from limbtrack.io.formats.text import read_text_table
from limbtrack.io.formats.units import check_mag_unit

__all__ = ["NAME", "detect", "read"]

NAME = "xsens-dot"
DESCRIPTION = "Xsens DOT CSV export (sep=, preamble, PacketCounter,SampleTimeFine,...)"
CLOCK_WRAP = 2.0**32
TICKS_PER_SECOND = 1e6
UNITS = {"gyr": "deg/s", "acc": "m/s^2", "mag": "normalized"}
_EXPECTED = ("an Xsens DOT export: a preamble, then a comma-separated header with "
             "PacketCounter,SampleTimeFine and Acc_X..., Gyr_X... (Mag_X...)")


def detect(path: str, head: str) -> bool:
    lines = [line for line in head.splitlines() if line.strip()]
    return bool(lines) and (lines[0].strip().lower() == "sep=," or any(
        "SampleTimeFine" in line.split(",") for line in lines[:20]))


def read(path: str, options: ReadOptions) -> list[SensorStream]:
    channels: dict[str, list[int]] = {}

    def select(header: Header) -> list[int]:
        channels.update(xsens_channels(header, "export the calibrated inertial data (Acc, "
                                       "Gyr and Mag) in the DOT app"))
        return [header.names.index("SampleTimeFine"), *(i for c in channels.values() for i in c)]

    table = read_text_table(path, ",", lambda row: "SampleTimeFine" in (c.strip() for c in row),
                            select, _EXPECTED)
    header = table.header
    ticks = unwrapped(header, table.column("SampleTimeFine"), table.lines,
                      header.names.index("SampleTimeFine"), CLOCK_WRAP)
    units = {**UNITS, **options.units}
    return [SensorStream(
        label=_label(path, table.preamble), source=header.source, key=ticks, exact=False,
        t=(ticks - ticks[0]) / TICKS_PER_SECOND, wrap=CLOCK_WRAP,
        readings=in_si(table.blocks(channels), units), mag_unit=check_mag_unit(units["mag"]),
    )]


def _label(path: str, preamble: list[list[str]]) -> str:
    """The DeviceTag the DOT app wrote, else the first part of its file name
    ``<tag>_<address>_<date>_<time>.csv``."""
    for row in preamble:
        if row and row[0].strip().rstrip(":") == "DeviceTag" and len(row) > 1 and row[1].strip():
            return row[1].strip()
    return os.path.splitext(os.path.basename(path))[0].split("_")[0]
