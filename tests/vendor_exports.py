"""Files in other tools' formats, written from their published descriptions, for the tests of
``limbtrack convert``: no licensed vendor sample is shipped.

- Xsens MT Manager text export: the MTw Awinda user manual (its table of exported
  quantities and units: Acc m/s^2, Gyr rad/s, Mag in arbitrary units where the field at Xsens
  is 1, a counter wrapping at 65535), SampleTimeFine in 100 µs ticks as the MT low-level
  communication protocol documents it, and the layout OpenSim's XsensDataReader reads
  (tab-separated, '//' comment lines, ``// Update Rate: 100.0Hz``, the ``Mat[r][c]``
  rotation matrix columns).
- Xsens DOT CSV export: the Xsens DOT user manual (Xsens document XD0502P, sections "Data
  outputs" and "Timestamp and packet counter": angular velocity in deg/s, magnetic field in
  arbitrary units, SampleTimeFine in µs wrapping at 2^32) and the DOT app's preamble
  (``sep=,``, ``DeviceTag:,<tag>``, ...).
- APDM Opal HDF5: APDM's HDF5 file format description, version 5 (``/Sensors/<id>/
  Accelerometer``, ``Gyroscope``, ``Magnetometer``, ``Time`` in µs since 1970, and the
  ``Configuration`` attribute ``Label 0``).
"""

from __future__ import annotations

import numpy as np


def cell(value: float) -> str:
    """A value as the shortest text that reads back to the same double."""
    return repr(float(value))


def write_xsens_mt(path, counter, clock, acc, gyr, mag, rate_hz=100.0, device_id="00B421E6",
                   gyr_deg=False, matrix=False, text=cell):
    """An MT Manager export of one sensor; ``clock`` is SampleTimeFine (ticks, wrapped by the
    caller) or None for an export without it (empty cells); ``matrix`` adds identity
    rotation matrices, which OpenSim's reader needs."""
    columns = ["PacketCounter", "SampleTimeFine", "Acc_X", "Acc_Y", "Acc_Z",
               "Gyr_X", "Gyr_Y", "Gyr_Z", "Mag_X", "Mag_Y", "Mag_Z"]
    mats = [f"Mat[{r}][{c}]" for c in (1, 2, 3) for r in (1, 2, 3)]
    if matrix:
        columns += mats
    lines = [
        "// General information:",
        "//  MT Manager version: 2022.2.0",
        "// Device information:",
        f"//  DeviceId: {device_id}",
        f"// Update Rate: {rate_hz:.1f}Hz",
        "// Filter Profile: human (46.1)",
        "// Coordinate system: ENU",
        "\t".join(columns),
    ]
    gyr = np.degrees(gyr) if gyr_deg else gyr
    for k in range(len(counter)):
        row = [f"{int(counter[k]):05d}", "" if clock is None else str(int(clock[k]))]
        row += [text(v) for v in (*acc[k], *gyr[k], *mag[k])]
        if matrix:
            row += [text(v) for v in np.eye(3).T.ravel()]
        lines.append("\t".join(row))
    path.write_text("\n".join(lines) + "\n")


def write_xsens_dot(path, tag, clock, acc, gyr_deg, mag=None, text=cell, free_acc=False):
    """A DOT app CSV export of one sensor; ``clock`` is SampleTimeFine in µs (wrapped by the
    caller), ``gyr_deg`` in deg/s."""
    header = ["PacketCounter", "SampleTimeFine", "Quat_W", "Quat_X", "Quat_Y", "Quat_Z"]
    header += ["FreeAcc_X", "FreeAcc_Y", "FreeAcc_Z"] if free_acc else ["Acc_X", "Acc_Y", "Acc_Z"]
    header += ["Gyr_X", "Gyr_Y", "Gyr_Z"]
    if mag is not None:
        header += ["Mag_X", "Mag_Y", "Mag_Z"]
    lines = ["sep=,", f"DeviceTag:,{tag}", "FirmwareVersion:,2.4.0", "AppVersion:,2022.0",
             "StartTime: ,2024-05-02_10:15:00_000 GMT+2", "© Xsens Technologies B. V. 2005-2024",
             "", ",".join(header)]
    for k in range(len(clock)):
        row = [str(k), str(int(clock[k])), "1.0", "0.0", "0.0", "0.0"]
        row += [text(v) for v in (*acc[k], *gyr_deg[k])]
        if mag is not None:
            row += [text(v) for v in mag[k]]
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_apdm(path, sensors):
    """An APDM file: ``sensors`` maps a sensor id to (label, time_us, acc, gyr, mag)."""
    import h5py

    with h5py.File(path, "w") as h5:
        h5.attrs["FileFormatVersion"] = 5
        group = h5.create_group("Sensors")
        for sid, (label, time_us, acc, gyr, mag) in sensors.items():
            sensor = group.create_group(sid)
            sensor.create_dataset("Time", data=np.asarray(time_us, dtype=np.uint64))
            sensor.create_dataset("Accelerometer", data=np.asarray(acc, dtype=np.float64))
            sensor.create_dataset("Gyroscope", data=np.asarray(gyr, dtype=np.float64))
            sensor.create_dataset("Magnetometer", data=np.asarray(mag, dtype=np.float64))
            config = sensor.create_group("Configuration")
            config.attrs["Label 0"] = np.bytes_(label)
            config.attrs["Sample Rate"] = np.uint16(128)


# Recordings of the arm5 sensors in these formats.

#: The MT device id of each arm5 sensor.
SENSORS = {"upperarm": "00B421E6", "forearm": "00B421ED"}
#: The DOT tag and Bluetooth address of each arm5 sensor.
DOT_TAGS = {"upperarm": ("ua", "D4CA6EF17860"), "forearm": ("fa", "D4CA6EF177E4")}


def block(recording, sensor, channel):
    return recording.z[:, [recording.columns.index(f"{sensor}_{channel}_{a}") for a in "xyz"]]


def mt_files(folder, recording, start=65400, clock0=2**32 - 5000, drop=(), **options):
    """The two sensors as MT Manager exports sharing the Awinda counter, which wraps during
    the recording, as does SampleTimeFine; ``drop`` are samples the forearm lost."""
    n = len(recording)
    counter = (start + np.arange(n)) % 65536
    # 100 ticks of 100 µs: the 100 Hz of the simulation, whose t is k / 100.
    clock = None if clock0 is None else (clock0 + 100 * np.arange(n)) % 2**32
    paths = {}
    for sensor, device in SENSORS.items():
        keep = np.ones(n, dtype=bool)
        if sensor == "forearm":
            keep[list(drop)] = False
        path = folder / f"MT_012005D6_009-001_{device}.txt"
        write_xsens_mt(path, counter[keep], None if clock is None else clock[keep],
                       block(recording, sensor, "acc")[keep], block(recording, sensor, "gyr")[keep],
                       1.2 * block(recording, sensor, "mag")[keep], device_id=device, **options)
        paths[sensor] = path
    return paths


def dot_files(folder, recording, offset_us=(0, 3), jitter_us=2, mag=True):
    """The two sensors as DOT app exports at 100 Hz whose clocks the DOT sync set alike (a
    few µs apart) and which wrap at 2^32 µs during the recording; the forearm starts 5
    samples later."""
    rng = np.random.default_rng(7)
    paths = {}
    for (sensor, (tag, address)), offset in zip(DOT_TAGS.items(), offset_us, strict=True):
        start = 5 if sensor == "forearm" else 0
        k = np.arange(start, len(recording))
        clock = (2**32 - 1_000_000 + 10_000 * k + offset
                 + rng.integers(-jitter_us, jitter_us + 1, len(k))) % 2**32
        path = folder / f"{tag}_{address}_20240502_101500.csv"
        write_xsens_dot(path, tag, clock, block(recording, sensor, "acc")[k],
                        np.degrees(block(recording, sensor, "gyr")[k]),
                        0.8 * block(recording, sensor, "mag")[k] if mag else None)
        paths[sensor] = path
    return paths


def apdm_file(path, recording, labels=("Right Upper Arm", "Right Wrist"), field_ut=48.0):
    """The two sensors, and a lumbar one the model has not, in one APDM file at 100 Hz:
    Time in µs since 1970, Magnetometer in µT."""
    start = 1_714_640_100_000_000
    time = start + 10_000 * np.arange(len(recording))
    sensors = {}
    for sid, (sensor, label) in zip(("SI-000646", "SI-000650"), zip(SENSORS, labels,
                                                                    strict=True), strict=True):
        sensors[sid] = (label, time, block(recording, sensor, "acc"),
                        block(recording, sensor, "gyr"), field_ut * block(recording, sensor, "mag"))
    zeros = np.zeros((len(recording), 3))
    sensors["SI-000700"] = ("Lumbar", time, zeros + [0, 0, 9.81], zeros, zeros + [0, 0, 48.0])
    write_apdm(path, sensors)
