"""Readers of recordings from other tools, and orientation references.

- BROAD (Laidig et al. 2021) HDF5 trials: one IMU (``imu_gyr``, ``imu_acc``, ``imu_mag``)
  with an optical reference orientation (``opt_quat``, NaN where the markers were lost) and the
  ``movement`` phases the dataset scores. Needs h5py (``pip install 'limbtrack[data]'``).
- qmt example ``.mat`` files: one struct per body segment with ``gyr`` and ``acc`` and a time
  vector ``t``. Needs scipy.
- Orientation references as CSV: ``t,qw,qx,qy,qz`` and optionally ``movement``.

Every reader returns limbtrack's own types: a :class:`~limbtrack.io.Recording` whose columns
are ``<sensor>_<channel>_<axis>`` and a :class:`Reference`. Time stamps may come at any rate
and need not be evenly spaced; they must increase strictly.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from limbtrack.formats.table import bounded_lines, first_out_of_order
from limbtrack.io import AXES, PathOrFile, Recording, RecordingError, open_output
from limbtrack.streams import open_input

__all__ = [
    "BroadTrial",
    "Reference",
    "load_broad",
    "load_qmt",
    "load_reference",
    "save_reference",
]

QUAT_COLUMNS = ("qw", "qx", "qy", "qz")


@dataclass
class Reference:
    """A reference orientation per sample, e.g. from optical motion capture.

    Attributes:
        t: sample times [s], shape (N,), strictly increasing.
        quat: ``earth_from_sensor`` quaternions [w, x, y, z], shape (N, 4), earth frame ENU
            (x east, y north, z up); rows of NaN where the reference is missing.
        movement: samples to score (e.g. BROAD's movement phases), shape (N,), or None to
            score every sample.
        source: where it came from.
    """

    t: np.ndarray
    quat: np.ndarray
    movement: np.ndarray | None = None
    source: str | None = None

    def __post_init__(self) -> None:
        self.t = np.ascontiguousarray(self.t, dtype=np.float64)
        self.quat = np.ascontiguousarray(self.quat, dtype=np.float64)
        if self.quat.shape != (len(self.t), 4):
            raise ValueError(
                f"Reference.quat must have shape ({len(self.t)}, 4), got {self.quat.shape}"
            )
        if self.movement is not None:
            self.movement = np.ascontiguousarray(self.movement, dtype=bool)
            if self.movement.shape != self.t.shape:
                raise ValueError(
                    f"Reference.movement must have shape {self.t.shape}, got {self.movement.shape}"
                )

    def __len__(self) -> int:
        return len(self.t)

    @property
    def valid(self) -> np.ndarray:
        """Samples with a reference orientation (finite and of non-zero norm)."""
        finite = np.isfinite(self.quat).all(axis=1)
        norm = np.linalg.norm(np.where(finite[:, None], self.quat, 0.0), axis=1)
        return finite & (norm > 0.5)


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


def _require(module: str, extra: str, what: str):  # type: ignore[no-untyped-def]
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"reading {what} needs {module}: pip install 'limbtrack[{extra}]'"
        ) from None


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


def _check_finite(source: str, name: str, values: np.ndarray, fix: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0] if values.ndim == 2 else (np.flatnonzero(bad)[0], None)
        where = f"row {row}" + (f", component {col}" if col is not None else "")
        raise RecordingError(
            source, f"{where} is {values[bad][0]!r}, not a finite number", column=name, fix=fix
        )


def _check_increasing(source: str, name: str, t: np.ndarray) -> None:
    _check_finite(source, name, t, "every sample needs a finite time stamp")
    k = first_out_of_order(t)
    if k is not None:
        raise RecordingError(
            source,
            f"time at row {k} ({t[k]!r}) does not come after row {k - 1} ({t[k - 1]!r})",
            column=name,
            fix="time stamps must increase strictly (drop repeated samples, sort the rows)",
        )


def load_broad(path: str | os.PathLike[str], sensor: str = "imu") -> BroadTrial:
    """Read a BROAD trial (``.hdf5``) as a recording of one sensor named ``sensor`` (columns
    ``<sensor>_gyr_x``, ..., ``<sensor>_mag_z``: rad/s, m/s^2, uT) plus its reference.

    The sample times are ``k / sampling_rate`` (the file's root attribute). The reference is
    ``opt_quat`` (sensor to ENU earth frame, NaN rows where markers were lost) with the
    ``movement`` phases.
    """
    h5py = _require("h5py", "data", "BROAD files")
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
        _check_finite(source, f"imu_{c}", values, "IMU readings must be finite in every sample")
    t = np.arange(n) / rate
    columns = [f"{sensor}_{c}_{a}" for c in ("gyr", "acc", "mag") for a in AXES]
    recording = Recording(t, np.hstack(imu), columns, source)
    name = os.path.splitext(os.path.basename(source))[0]
    description = info.decode() if isinstance(info, bytes) else str(info)
    lines = [line for line in description.splitlines() if line.strip()]
    summary = lines[2] if len(lines) > 2 and lines[1].startswith("Trial:") else ""
    reference = Reference(t, quat, movement, source)
    return BroadTrial(name, recording, reference, rate, summary)


#: The left arm of the qmt full-body example, as the arm5-left model's sensors.
QMT_LEFT_ARM = {"upperarm": "upper_arm_left", "forearm": "forearm_left"}
#: Its right arm, as the arm5 model's sensors.
QMT_RIGHT_ARM = {"upperarm": "upper_arm_right", "forearm": "forearm_right"}


def load_qmt(path: str | os.PathLike[str], segments: Mapping[str, str] | None = None) -> Recording:
    """Read segments of a qmt-style ``.mat`` file (a time vector ``t`` and one struct per
    segment with ``gyr`` and ``acc``, N x 3) as a recording.

    ``segments`` maps limbtrack sensor names to struct names (default: the left arm,
    :data:`QMT_LEFT_ARM`, for arm5-left; :data:`QMT_RIGHT_ARM` is the right arm, for arm5).
    Columns are ``<sensor>_gyr_<axis>`` and ``<sensor>_acc_<axis>``; a struct's ``mag``, when present, is
    read too.
    """
    scipy_io = _require("scipy.io", "data", ".mat files")
    source = os.fspath(path)
    segments = dict(QMT_LEFT_ARM if segments is None else segments)
    if not segments:
        raise ValueError("load_qmt: name at least one segment")
    try:
        data = scipy_io.loadmat(source, squeeze_me=True, struct_as_record=False)
    except FileNotFoundError:
        raise FileNotFoundError(2, "No such file or directory", source) from None
    except (ValueError, TypeError, OSError) as e:
        raise RecordingError(source, f"not a MATLAB .mat file ({e})") from None
    structs = sorted(k for k in data if not k.startswith("__") and k != "t")
    if "t" not in data:
        raise RecordingError(
            source,
            "no time vector 't'",
            column="t",
            fix="the file needs 't' (s), one entry per sample",
        )
    t = np.atleast_1d(np.asarray(data["t"], dtype=np.float64)).ravel()
    _check_increasing(source, "t", t)
    columns: list[str] = []
    blocks: list[np.ndarray] = []
    for sensor, struct in segments.items():
        if struct not in data:
            raise RecordingError(
                source,
                f"no segment {struct!r}; the file has {', '.join(structs)}",
                column=struct,
                fix="choose segments among those the file has",
            )
        entry = data[struct]
        for channel in ("gyr", "acc", "mag"):
            if not hasattr(entry, channel):
                if channel == "mag":
                    continue
                raise RecordingError(
                    source, f"segment {struct!r} has no {channel!r}", column=f"{struct}.{channel}"
                )
            values = np.asarray(getattr(entry, channel), dtype=np.float64)
            field = f"{struct}.{channel}"
            if values.shape != (len(t), 3):
                raise RecordingError(
                    source,
                    f"shape {values.shape}, expected ({len(t)}, 3) like 't'",
                    column=field,
                    fix="one row of x, y, z per time stamp",
                )
            _check_finite(source, field, values, "readings must be finite in every sample")
            blocks.append(values)
            columns += [f"{sensor}_{channel}_{a}" for a in AXES]
    return Recording(t, np.hstack(blocks), columns, source)


def load_reference(path: PathOrFile) -> Reference:
    """An orientation reference: a BROAD trial (``.hdf5``/``.h5``) or a CSV file with
    ``t,qw,qx,qy,qz`` (``earth_from_sensor``, ENU; empty or NaN where missing) and an optional
    ``movement`` column of 0/1.
    """
    if isinstance(path, (str, os.PathLike)) and os.fspath(path).lower().endswith((".hdf5", ".h5")):
        return load_broad(path).reference
    import csv

    with open_input(path) as (f, source):
        reader = csv.reader(bounded_lines(f, source))
        try:
            rows = [(reader.line_num, row) for row in reader
                    if row and any(c.strip() for c in row)]
        except csv.Error as e:
            raise RecordingError(source, f"not a valid CSV file ({e})",
                                 line=reader.line_num or None) from None
    if not rows:
        raise RecordingError(
            source,
            "the file is empty",
            fix="expected a header 't,qw,qx,qy,qz' and one row per sample",
        )
    header_line, header = rows[0]
    names = [c.strip().lstrip("\ufeff") for c in header]
    missing = [c for c in ("t", *QUAT_COLUMNS) if c not in names]
    if missing:
        raise RecordingError(
            source,
            f"no column {', '.join(map(repr, missing))}",
            line=header_line,
            fix="an orientation reference has the columns t,qw,qx,qy,qz[,movement]",
        )
    wanted = ["t", *QUAT_COLUMNS] + (["movement"] if "movement" in names else [])
    index = [names.index(c) for c in wanted]
    values = np.empty((len(rows) - 1, len(wanted)))
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(names):
            raise RecordingError(
                source,
                f"{len(row)} fields, but the header has {len(names)} columns",
                line=line,
                fix="every row needs one value per header column",
            )
        for j, i in enumerate(index):
            cell = row[i].strip()
            try:
                values[k, j] = float(cell) if cell else np.nan
            except ValueError:
                raise RecordingError(
                    source,
                    f"{cell!r} is not a number",
                    line=line,
                    column=names[i],
                    column_number=i + 1,
                    fix="write numbers; leave a quaternion empty if missing",
                ) from None
    if not len(values):
        raise RecordingError(source, "the file has a header but no data rows")
    t = values[:, 0]
    _check_increasing(source, "t", t)
    movement = values[:, 5] != 0 if "movement" in names else None
    return Reference(t, values[:, 1:5], movement, source)


def save_reference(path: PathOrFile, reference: Reference) -> None:
    """Write an orientation reference CSV (``t,qw,qx,qy,qz[,movement]``)."""
    import csv

    with open_output(path) as f:
        writer = csv.writer(f, lineterminator="\n")
        header: Sequence[str] = ["t", *QUAT_COLUMNS] + (
            ["movement"] if reference.movement is not None else []
        )
        writer.writerow(header)
        for k in range(len(reference)):
            quat = ["" if not np.isfinite(v) else repr(float(v)) for v in reference.quat[k]]
            extra = [str(int(reference.movement[k]))] if reference.movement is not None else []
            writer.writerow([repr(float(reference.t[k])), *quat, *extra])
