"""APDM Opal recordings (``.h5``, as Mobility Lab and Moveo Explorer write them).

The layout, as APDM's HDF5 file format documentation (format version 5) describes it: one
group per sensor, ``/Sensors/<id>/``, with the datasets ``Accelerometer`` (N x 3, m/s^2),
``Gyroscope`` (N x 3, rad/s), ``Magnetometer`` (N x 3, µT) and ``Time`` (N, µs since
1970, unsigned 64-bit), and a ``Configuration`` group whose attribute ``Label 0`` names where
the sensor was worn ("Right Wrist"). The sensors of one file share one clock and are matched
by ``Time``, to the nearest sample. Needs h5py (``pip install 'limbtrack[data]'``).
"""

from __future__ import annotations

import numpy as np

from limbtrack.io.formats.sources import ReadOptions, SensorStream, in_si
from limbtrack.io.formats.table import RecordingError, first_out_of_order
from limbtrack.io.formats.units import check_mag_unit

__all__ = ["NAME", "detect", "read"]

NAME = "apdm"
DESCRIPTION = "APDM Opal HDF5 (.h5: /Sensors/<id>/Accelerometer, Gyroscope, Magnetometer, Time)"
UNITS = {"gyr": "rad/s", "acc": "m/s^2", "mag": "uT"}
DATASETS = {"gyr": "Gyroscope", "acc": "Accelerometer", "mag": "Magnetometer"}
#: The 8 bytes every HDF5 file starts with.
SIGNATURE = b"\x89HDF\r\n\x1a\n"


def detect(path: str, head: str) -> bool:
    with open(path, "rb") as f:
        return f.read(len(SIGNATURE)) == SIGNATURE


def read(path: str, options: ReadOptions) -> list[SensorStream]:
    try:
        import h5py
    except ImportError:
        raise ValueError(f"{path}: reading APDM files needs h5py: pip install "
                         "'limbtrack[data]'") from None
    try:
        h5 = h5py.File(path, "r")
    except OSError as e:
        raise RecordingError(path, f"not an HDF5 file ({e})",
                             fix="an APDM recording is the .h5 file Mobility Lab exports") from None
    units = {**UNITS, **options.units}
    with h5:
        sensors = h5.get("Sensors")
        if not isinstance(sensors, h5py.Group) or not len(sensors):
            found = ", ".join(sorted(h5.keys())) or "nothing"
            raise RecordingError(
                path, f"no group /Sensors with one group per sensor (the file has {found})",
                fix="APDM files of format version 5 (Mobility Lab 2, Moveo) are read; export "
                "the recording again as .h5 from a current APDM program",
            )
        return [_sensor(path, sensors[sid], sid, units) for sid in sensors]


def _sensor(path: str, group, sid: str, units: dict[str, str]) -> SensorStream:  # type: ignore[no-untyped-def]
    where = f"/Sensors/{sid}"
    time = _dataset(path, group, where, "Time", None)
    if not np.issubdtype(time.dtype, np.integer):
        raise RecordingError(path, f"{where}/Time holds {time.dtype} values, not integer µs",
                             column=f"{where}/Time")
    if not time.size:
        raise RecordingError(path, "no samples", column=f"{where}/Time",
                             fix="the sensor recorded nothing: leave it out of the export")
    # µs since 1970 stay far below 2^63 (some 292,000 years); past it, a time would not fit
    # the int64 in which the times are counted from the first.
    beyond = np.flatnonzero(time > np.iinfo(np.int64).max)
    if beyond.size:
        k = int(beyond[0])
        raise RecordingError(
            path, f"row {k} ({int(time[k])} µs) is past 2^63 µs, no time since 1970",
            column=f"{where}/Time", fix="the file is damaged or not APDM's",
        )
    k = first_out_of_order(time)
    if k is not None:
        raise RecordingError(
            path, f"row {k} ({int(time[k])} µs) does not come after row {k - 1} "
            f"({int(time[k - 1])} µs)", column=f"{where}/Time",
            fix="samples must be in time order, each once",
        )
    readings = {}
    for channel, name in DATASETS.items():
        if name not in group:
            continue
        values = _dataset(path, group, where, name, len(time))
        if not (np.issubdtype(values.dtype, np.integer)
                or np.issubdtype(values.dtype, np.floating)):
            raise RecordingError(path, f"holds {values.dtype} values, not numbers",
                                 column=f"{where}/{name}",
                                 fix="the file is damaged or not APDM's")
        values = values.astype(np.float64)
        if np.isinf(values).any():
            row = int(np.flatnonzero(np.isinf(values).any(axis=1))[0])
            raise RecordingError(path, f"row {row} is not finite", column=f"{where}/{name}",
                                 fix="a NaN marks a gap; an infinity is a broken value")
        readings[channel] = values
    if not readings:
        raise RecordingError(path, f"{where} has none of {', '.join(DATASETS.values())}",
                             column=where)
    # Integer µs from the first sample: exact, where seconds since 1970 in a double would
    # keep only some 0.2 µs.
    micros = (time.astype(np.int64) - int(time[0])).astype(np.float64)
    return SensorStream(
        label=_label(group, sid), source=path, key=time.astype(np.float64), exact=False,
        t=micros / 1e6, wrap=None, readings=in_si(readings, units),
        mag_unit=check_mag_unit(units["mag"]),
    )


def _dataset(path: str, group, where: str, name: str, rows: int | None) -> np.ndarray:  # type: ignore[no-untyped-def]
    if name not in group:
        raise RecordingError(path, f"{where} has no dataset {name!r}", column=f"{where}/{name}",
                             fix="an APDM sensor group holds Time and its sensors' datasets")
    data = np.asarray(group[name][()])
    want = (rows, 3) if rows is not None else None
    if (want is None and data.ndim != 1) or (want is not None and data.shape != want):
        shape = f"({rows}, 3) like Time" if rows is not None else "(N,)"
        raise RecordingError(path, f"shape {data.shape}, expected {shape}",
                             column=f"{where}/{name}", fix="the file is damaged or not APDM's")
    return data


def _label(group, sid: str) -> str:  # type: ignore[no-untyped-def]
    configuration = group.get("Configuration")
    label = configuration.attrs.get("Label 0") if configuration is not None else None
    if isinstance(label, np.ndarray):
        label = label.item() if label.size == 1 else None
    if isinstance(label, bytes):
        label = label.decode("utf-8", errors="replace")
    label = (label or "").replace("\x00", "").strip()
    return label or sid
