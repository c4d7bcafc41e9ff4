"""BROAD (Laidig et al. 2021) HDF5 trials: one IMU (``imu_gyr``, ``imu_acc``, ``imu_mag``) with
an optical reference orientation (``opt_quat``, NaN where the markers were lost) and the
``movement`` phases the dataset scores. Needs h5py (``pip install 'limbtrack[data]'``).

A trial reads as limbtrack's own types: a :class:`~limbtrack.io.recording.Recording` whose
columns are ``<sensor>_<channel>_<axis>`` and a :class:`~limbtrack.io.recording.Reference`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from limbtrack.io.formats.table import RecordingError, check_finite, require_module
from limbtrack.io.recording import AXES, Recording, Reference

__all__ = ["BroadTrial", "load_broad"]


@dataclass
class BroadTrial:
    """One BROAD trial: the IMU recording, the optical reference and the trial's description."""

    name: str
    recording: Recording
    reference: Reference
    rate_hz: float
    description: str

    @property
    def disturbed(self) -> bool:
        return "_disturbed_" in f"_{self.name}_"

def _dataset(source: str, h5, name: str, columns: int | None) -> np.ndarray:  # type: ignore[no-untyped-def]
    if name not in h5:
        raise RecordingError(
            source,
            f"no dataset {name!r} (it has {', '.join(sorted(h5.keys())) or 'none'})",
            column=name,
            fix="a BROAD trial has imu_gyr, imu_acc, imu_mag, opt_quat and movement",
        )
    data = np.asarray(h5[name][()])
    ok = data.ndim == 2 and data.shape[1] == columns if columns else data.ndim == 1
    if not ok:
        want = f"(N, {columns})" if columns else "(N,)"
        raise RecordingError(
            source,
            f"shape {data.shape}, expected {want}",
            column=name,
            fix="the file is not a BROAD trial or is damaged",
        )
    return data

def load_broad(path: str | os.PathLike[str], sensor: str = "imu") -> BroadTrial:
    """Read a BROAD trial (``.hdf5``) as a recording of one sensor named ``sensor`` (columns
    ``<sensor>_gyr_x``, ..., ``<sensor>_mag_z``: rad/s, m/s^2, uT) plus its reference.

    The sample times are ``k / sampling_rate`` (the file's root attribute). The reference is
    ``opt_quat`` (sensor to ENU earth frame, NaN rows where markers were lost) with the
    ``movement`` phases.
    """
    h5py = require_module("h5py", "data", "BROAD files")
    source = os.fspath(path)
    try:
        h5 = h5py.File(source, "r")
    except OSError as e:
        if not os.path.exists(source):
            raise FileNotFoundError(2, "No such file or directory", source) from None
        raise RecordingError(
            source, f"not an HDF5 file ({e})", fix="BROAD trials are the data_hdf5/*.hdf5 files"
        ) from None
    with h5:
        rate = h5.attrs.get("sampling_rate")
        if rate is None or not np.isfinite(float(rate)) or float(rate) <= 0:
            raise RecordingError(
                source,
                "no positive root attribute 'sampling_rate'",
                column="sampling_rate",
                fix="a BROAD trial stores its sampling rate in Hz as a root attribute",
            )
        rate = float(rate)
        imu = [_dataset(source, h5, f"imu_{c}", 3) for c in ("gyr", "acc", "mag")]
        quat = _dataset(source, h5, "opt_quat", 4).astype(np.float64)
        movement = _dataset(source, h5, "movement", None).astype(bool)
        info = h5.attrs.get("info", "")
    n = len(imu[0])
    for name, values in [
        ("imu_acc", imu[1]),
        ("imu_mag", imu[2]),
        ("opt_quat", quat),
        ("movement", movement),
    ]:
        if len(values) != n:
            raise RecordingError(
                source,
                f"{len(values)} rows, but imu_gyr has {n}",
                column=name,
                fix="every dataset of a trial holds one row per sample",
            )
    for c, values in zip(("gyr", "acc", "mag"), imu, strict=True):
        check_finite(source, f"imu_{c}", values, "IMU readings must be finite in every sample")
    t = np.arange(n) / rate
    columns = [f"{sensor}_{c}_{a}" for c in ("gyr", "acc", "mag") for a in AXES]
    recording = Recording(t, np.hstack(imu), columns, source)
    name = os.path.splitext(os.path.basename(source))[0]
    description = info.decode() if isinstance(info, bytes) else str(info)
    lines = [line for line in description.splitlines() if line.strip()]
    summary = lines[2] if len(lines) > 2 and lines[1].startswith("Trial:") else ""
    reference = Reference(t, quat, movement, source)
    return BroadTrial(name, recording, reference, rate, summary)
