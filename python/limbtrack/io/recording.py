"""Reading and writing recordings, estimates and ground-truth trajectories as CSV, or as
Parquet for a path ending in ``.parquet`` (:mod:`limbtrack.io.formats`, by extension); estimates
and truths are also written for OpenSim (``.mot``, ``.sto``).

A recording has one header line and one row per sample::

    t,upperarm_gyr_x,upperarm_gyr_y,...,forearm_mag_z

with measurement columns named ``<sensor>_<gyr|acc|mag>_<x|y|z>``. An estimate or a ground
truth has ``t`` followed by the model's state columns (``q1..qn, dq1..dqn, ddq1..ddqn``), then,
for a free base, its state's columns :data:`BASE_COLUMNS`; an estimate adds one ``<col>_std``
column per state column, the base's last.

Every path argument also accepts ``"-"`` (standard input or output) or an open text file,
read and written as CSV.

An orientation reference (:class:`Reference`, e.g. from optical motion capture) is a quaternion
per sample; :mod:`limbtrack.io.reference` reads and writes it.
"""

from __future__ import annotations

import contextlib
import os
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from limbtrack._core import BASE_COLUMNS as _BASE_COLUMNS
from limbtrack.io.formats import format_of, write_table
from limbtrack.io.formats.table import (
    Header,
    RecordingError,
    abbreviated,
    first_out_of_order,
    whole,
)
from limbtrack.io.streams import (
    PathOrFile,
    Terminated,
    file_identity,
    open_output,
    same_file,
    signals_raise,
    stdout_stream,
)

if TYPE_CHECKING:
    import pandas

    from limbtrack._core import Model

__all__ = [
    "PathOrFile",
    "RecordingError",
    "IgnoredColumnsWarning",
    "Recording",
    "Estimate",
    "BASE_COLUMNS",
    "load_recording",
    "recording_blocks",
    "save_recording",
    "load_estimate",
    "load_trajectory",
    "save_estimate",
    "estimate_writer",
    "load_truth",
    "save_truth",
    "joints_of",
    "fitting_models",
    "fit_note",
    "model_of",
    "table_columns",
    "open_output",
    "file_identity",
    "same_file",
    "stdout_stream",
    "Terminated",
    "signals_raise",
]

CHANNELS = ("gyr", "acc", "mag")
AXES = ("x", "y", "z")
STD_SUFFIX = "_std"
#: The columns of a free base's state (:attr:`Estimate.base`), named as a joint's are: its
#: position ``base_x, base_y, base_z`` along the base axes [m], then its velocity
#: ``dbase_x..`` [m/s], then its acceleration ``ddbase_x..`` [m/s^2]. A model refuses a
#: joint whose columns would be among them, so a file's base columns are never a joint's.
BASE_COLUMNS: tuple[str, ...] = tuple(_BASE_COLUMNS)


class IgnoredColumnsWarning(UserWarning):
    """A recording has measurement columns of the model's sensors that the model does not use
    (a channel left out of the model on purpose, e.g. a magnetometer near steel)."""


@dataclass
class Recording:
    """Sensor readings of one session.

    Attributes:
        t: sample times [s], shape (N,), strictly increasing.
        z: readings, shape (N, m), one column per entry of ``columns``.
        columns: measurement column names, ``<sensor>_<gyr|acc|mag>_<x|y|z>``; after
            :func:`load_recording` they follow ``model.measurement_columns()``.
        source: where the recording came from (a file name, ``"<stdin>"``, ``"simulate"``).
        lines: for a recording read from a file, the line of each sample (the header is
            line 1), so that a problem found later can be pointed at; else None.
    """

    t: np.ndarray
    z: np.ndarray
    columns: list[str]
    source: str | None = None
    lines: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.t = np.ascontiguousarray(self.t, dtype=np.float64)
        self.z = np.ascontiguousarray(self.z, dtype=np.float64)
        self.columns = list(self.columns)
        if self.t.ndim != 1:
            raise ValueError(f"Recording.t must be one-dimensional, got shape {self.t.shape}")
        if self.z.ndim != 2 or self.z.shape != (len(self.t), len(self.columns)):
            raise ValueError(
                f"Recording.z must have shape (len(t), len(columns)) = "
                f"({len(self.t)}, {len(self.columns)}), got {self.z.shape}"
            )

    def __len__(self) -> int:
        return len(self.t)

    def column(self, name: str) -> np.ndarray:
        """The readings of one column, e.g. ``rec.column("forearm_gyr_z")``."""
        try:
            return self.z[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r}; columns are {', '.join(self.columns)}") from None

    def select(self, columns: Sequence[str]) -> Recording:
        """The same recording with its columns in the given order (e.g. a model's)."""
        missing = [c for c in columns if c not in self.columns]
        if missing:
            raise ValueError(
                f"recording{_from(self.source)} lacks the columns {', '.join(missing)}"
            )
        index = [self.columns.index(c) for c in columns]
        return Recording(self.t, self.z[:, index], list(columns), self.source, self.lines)

    def where(self, index: int) -> str:
        """Where sample ``index`` (0-based) is, for a message: its file line if known."""
        if self.lines is not None:
            return f"line {int(self.lines[index])}"
        return f"sample {index}"

    def missing_counts(self) -> dict[str, int]:
        """For each channel ``<sensor>_<gyr|acc|mag>`` with a gap, the number of samples at
        which any of its axes is NaN: the readings a tracker with ``missing="skip"`` leaves
        out, since it leaves out a channel's three axes together."""
        gaps: dict[str, np.ndarray] = {}
        for k, name in enumerate(self.columns):
            channel = name.rsplit("_", 1)[0]
            gaps[channel] = gaps.get(channel, False) | np.isnan(self.z[:, k])
        return {c: int(g.sum()) for c, g in gaps.items() if g.any()}

    def to_pandas(self) -> pandas.DataFrame:
        """A DataFrame indexed by ``t`` with one column per measurement (needs pandas)."""
        pd = _import_pandas()
        return pd.DataFrame(self.z, index=pd.Index(self.t, name="t"), columns=self.columns)


@dataclass
class Estimate:
    """A joint-state trajectory: a tracker's estimate, or a ground truth when ``std`` is None.

    Attributes:
        t: sample times [s], shape (N,).
        mean: state, shape (N, 3n), columns ``q1..qn, dq1..dqn, ddq1..ddqn`` in rad, rad/s,
            rad/s^2.
        std: marginal standard deviation of each state column, same shape and units as
            ``mean``, or None for a ground truth.
        columns: state column names, in the order of ``mean``'s columns.
        source: where the trajectory came from.
        base: a free base's state, shape (N, 9), columns :data:`BASE_COLUMNS`: its position
            along the base axes about its mean [m], its velocity [m/s] and acceleration
            [m/s^2]; None without one (a base that stays put).
        base_std: their marginal standard deviations, same shape; None for a ground truth
            and without ``base``.
        mountings: for a simulated truth whose sensors sat off the model's mounting
            (``simulate(..., mounting_error=...)``), where each really sat, as
            :attr:`Model.mountings` gives them: ``{sensor: (position [m], rotation
            frame_from_sensor [w, x, y, z])}``, what ``model.with_mountings`` takes to build
            the true model; None otherwise.
    """

    t: np.ndarray
    mean: np.ndarray
    std: np.ndarray | None
    columns: list[str]
    source: str | None = None
    base: np.ndarray | None = None
    base_std: np.ndarray | None = None
    mountings: dict[str, tuple[list[float], list[float]]] | None = None

    def __post_init__(self) -> None:
        self.t = np.ascontiguousarray(self.t, dtype=np.float64)
        self.mean = np.ascontiguousarray(self.mean, dtype=np.float64)
        if self.std is not None:
            self.std = np.ascontiguousarray(self.std, dtype=np.float64)
        self.columns = list(self.columns)
        if len(self.columns) % 3:
            raise ValueError(
                f"an estimate needs 3 state columns per joint (q, dq, ddq), "
                f"got {len(self.columns)}"
            )
        shape = (len(self.t), len(self.columns))
        if self.mean.shape != shape:
            raise ValueError(f"Estimate.mean must have shape {shape}, got {self.mean.shape}")
        if self.std is not None and self.std.shape != shape:
            raise ValueError(f"Estimate.std must have shape {shape}, got {self.std.shape}")
        base_shape = (len(self.t), len(BASE_COLUMNS))
        for name in ("base", "base_std"):
            value = getattr(self, name)
            if value is not None:
                value = np.ascontiguousarray(value, dtype=np.float64)
                setattr(self, name, value)
                if value.shape != base_shape:
                    raise ValueError(
                        f"Estimate.{name} must have shape {base_shape}, got {value.shape}"
                    )
        if self.base is not None and (self.std is None) != (self.base_std is None):
            raise ValueError(
                "Estimate.base_std must be given with base exactly when std is (an estimate's "
                "standard deviations cover the base too; a truth has none)"
            )
        if self.base is None and self.base_std is not None:
            raise ValueError("Estimate.base_std is given without base")

    def __len__(self) -> int:
        return len(self.t)

    @property
    def n_joints(self) -> int:
        return len(self.columns) // 3

    @property
    def joint_names(self) -> list[str]:
        return self.columns[: self.n_joints]

    @property
    def q(self) -> np.ndarray:
        """Joint angles [rad], shape (N, n); a view of ``mean``."""
        return self.mean[:, : self.n_joints]

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities [rad/s], shape (N, n); a view of ``mean``."""
        n = self.n_joints
        return self.mean[:, n : 2 * n]

    @property
    def ddq(self) -> np.ndarray:
        """Joint accelerations [rad/s^2], shape (N, n); a view of ``mean``."""
        return self.mean[:, 2 * self.n_joints :]

    @property
    def base_position(self) -> np.ndarray | None:
        """A free base's position [m], shape (N, 3), along the base axes; a view of ``base``,
        None without one."""
        return None if self.base is None else self.base[:, :3]

    @property
    def state_columns(self) -> list[str]:
        """The names of every state column: ``columns``, then :data:`BASE_COLUMNS` with a
        free base; what an estimate file holds after ``t``, each then with its ``_std``."""
        return [*self.columns, *(BASE_COLUMNS if self.base is not None else ())]

    def state_blocks(self) -> list[np.ndarray]:
        """The arrays of the :attr:`state_columns`' values and, for an estimate, their
        standard deviations, in the order of an estimate file's columns after ``t``."""
        blocks = [self.mean, self.base, self.std, self.base_std]
        return [block for block in blocks if block is not None]

    def column(self, name: str) -> np.ndarray:
        """One state column by name, e.g. ``est.column("dq2")`` or ``est.column("base_x")``."""
        if name in self.columns:
            return self.mean[:, self.columns.index(name)]
        if self.base is not None and name in BASE_COLUMNS:
            return self.base[:, BASE_COLUMNS.index(name)]
        raise KeyError(f"no column {name!r}; columns are {', '.join(self.state_columns)}")

    def to_pandas(self) -> pandas.DataFrame:
        """A DataFrame indexed by ``t``: the state columns, then ``<col>_std`` (needs pandas)."""
        pd = _import_pandas()
        columns = self.state_columns
        if self.std is not None:
            columns += [c + STD_SUFFIX for c in columns]
        return pd.DataFrame(np.hstack(self.state_blocks()), index=pd.Index(self.t, name="t"),
                            columns=columns)


#: The quaternion columns of an orientation reference file, in order.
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


def _import_pandas():  # type: ignore[no-untyped-def]
    try:
        import pandas
    except ImportError:
        raise ImportError(
            "to_pandas() needs pandas: pip install 'limbtrack[pandas]'"
        ) from None
    return pandas


def _from(source: str | None) -> str:
    return f" from {source}" if source else ""


# ---------------------------------------------------------------------------------------------
# Reading


#: What to do about a missing value when the reader does not accept gaps.
_MISSING_FIX = "fill in or drop the samples with missing values"


def _check_required(
    header: Header, required: Sequence[str], what: str, other_fix: str = ""
) -> list[int]:
    missing = [c for c in required if c not in header.names]
    if missing:
        raise header.error(
            f"missing {'column' if len(missing) == 1 else f'{len(missing)} columns'}: "
            f"{', '.join(missing)}",
            fix=f"{what} needs the columns {abbreviated(required)}{other_fix}",
        )
    return [header.names.index(c) for c in required]


def _check_time(header: Header, t: np.ndarray, lines: np.ndarray | None, t_col: int) -> None:
    error = _time_error(header, t, lines, t_col)
    if error is not None:
        raise error


def _time_error(
    header: Header, t: np.ndarray, lines: np.ndarray | None, t_col: int, first_row: int = 0
) -> RecordingError | None:
    """The error for the first sample of ``t`` out of time order, or None; ``first_row``
    is the row of ``t[0]`` in the file, counted from 0."""
    r = first_out_of_order(t)
    if r is None:
        return None
    relation = "repeats" if t[r] == t[r - 1] else "comes before"
    now, before = float(t[r]), float(t[r - 1])
    # Rows of a file without lines (Parquet) are counted from 1.
    row = first_row + r
    here, previous = (f" in row {row + 1}", f"row {row}") if lines is None else (
        "", f"line {lines[r - 1]}")
    return header.error(
        f"time t = {now!r}{here} {relation} the previous sample's t = {before!r} "
        f"({previous})",
        line=None if lines is None else int(lines[r]), col=t_col,
        fix="samples must be in strictly increasing time order (sort the rows or drop "
        "repeated samples)",
    )


#: Values of ``missing``: refuse gaps, or read them as NaN.
_MISSING = ("error", "skip")


def load_recording(
    path_or_file: PathOrFile, model: Model, missing: Literal["error", "skip"] = "error"
) -> Recording:
    """Read a recording (CSV; Parquet for a ``.parquet`` path) for ``model``.

    The columns may come in any order; the returned recording's columns follow
    ``model.measurement_columns()``. Columns of the model's sensors in channels the model
    does not use (``forearm_mag_x`` for a model whose forearm sensor has no ``"mag"``) are
    left out with an :class:`IgnoredColumnsWarning` naming them. With ``missing="skip"`` an
    empty or NaN reading is read as NaN, which ``track`` with ``missing="skip"`` leaves out;
    by default it is an error. Raises :class:`RecordingError` for a file that is not a valid
    recording of this model (the message says where and how to fix it), and ``OSError`` for
    a file that cannot be opened.
    """
    header, values, lines = whole(_measurement_blocks(path_or_file, model, missing))
    return Recording(values[:, 0], values[:, 1:], list(model.measurement_columns()),
                     header.source, lines)


def recording_blocks(
    path_or_file: PathOrFile, model: Model, missing: Literal["error", "skip"] = "error",
    warn: bool = True, length: Callable[[int], None] | None = None,
) -> Iterator[Recording]:
    """The recording :func:`load_recording` reads, a block of samples at a time, so that a
    recording longer than memory can be gone through; each block is a :class:`Recording`
    of its own. The checks are those of :func:`load_recording`, with the same errors; the
    first sample out of time order is an error after the last block, so that a bad cell
    further on is named first, as there. ``warn=False`` leaves out the
    :class:`IgnoredColumnsWarning`, for a second pass over a file. ``length`` is told, before
    the first block, how many samples there are at most, where the format knows it before
    the rows (a CSV file's lines, a Parquet file's metadata)."""
    for header, values, lines in _measurement_blocks(path_or_file, model, missing, warn):
        if length is not None and header.rows is not None:
            length(header.rows)
        length = None
        yield Recording(values[:, 0], values[:, 1:], list(model.measurement_columns()),
                        header.source, lines)


def _measurement_blocks(
    path_or_file: PathOrFile, model: Model, missing: str, warn: bool = True
) -> Iterator[tuple[Header, np.ndarray, np.ndarray | None]]:
    """The blocks of ``t`` and the model's measurement columns of the format's reader, the
    time order checked across blocks; the first sample out of order is an error after the
    last block, so that a bad cell anywhere is named first, as in a whole file."""
    _check_missing(missing)
    wanted = list(model.measurement_columns())
    example = ",".join(["t", *wanted[:2], "..."])
    unused: list[str] = []
    header = None
    disorder: RecordingError | None = None
    last: tuple[np.ndarray, np.ndarray | None] | None = None
    rows = 0
    for header, values, lines in format_of(path_or_file).read_blocks(
        path_or_file, example, lambda h: _check_measurement_header(h, model, wanted, unused),
        missing_ok=missing == "skip",
        missing_fix=f"{_MISSING_FIX}, or leave them out of the tracking with --missing skip "
        "(missing='skip' in Python)",
    ):
        t = values[:, 0]
        if disorder is None:
            # With the block before's last sample, for the step across the two.
            if last is None:
                disorder = _time_error(header, t, lines, header.names.index("t"))
            else:
                joined = None if lines is None else np.r_[last[1], lines]
                disorder = _time_error(header, np.r_[last[0], t], joined,
                                       header.names.index("t"), rows - 1)
        last = (t[-1:], None if lines is None else lines[-1:])
        rows += len(t)
        yield header, values, lines
    if disorder is not None:
        raise disorder
    if unused and warn:
        assert header is not None
        warnings.warn(
            IgnoredColumnsWarning(
                f"{header.source}: ignoring the columns {', '.join(unused)}: model "
                f"{model.name!r} does not use them"
            ),
            stacklevel=4,
        )


def _check_missing(missing: str) -> None:
    if missing not in _MISSING:
        raise ValueError(f"missing must be one of {', '.join(_MISSING)}, not {missing!r}")


def measurement_indices(header: Header, model: Model) -> tuple[list[int], list[str]]:
    """The positions in ``header`` of ``t`` and of the model's measurement columns (in
    ``model.measurement_columns()`` order), and the columns of the model's sensors in
    channels it does not use; any other column, or one missing, is a
    :class:`RecordingError` saying which and how to fix it. For tables that are not files,
    such as the channels of a stream."""
    unused: list[str] = []
    indices = _check_measurement_header(header, model, list(model.measurement_columns()), unused)
    return indices, unused


def _check_measurement_header(
    header: Header, model: Model, wanted: list[str], unused: list[str]
) -> list[int]:
    """The indices of ``t`` and the ``wanted`` columns; columns of the model's sensors in
    channels it does not use are appended to ``unused``, anything else is an error."""
    sensors = list(model.sensor_names)
    unknown_form: list[int] = []
    unknown_sensor: dict[str, list[int]] = {}
    for i, name in enumerate(header.names):
        if name == "t" or name in wanted:
            continue
        parts = name.rsplit("_", 2)
        if len(parts) != 3 or parts[1] not in CHANNELS or parts[2] not in AXES:
            unknown_form.append(i)
        elif parts[0] not in sensors:
            unknown_sensor.setdefault(parts[0], []).append(i)
        else:
            unused.append(name)
    if unknown_form:
        i = unknown_form[0]
        others = [header.names[j] for j in unknown_form[1:]]
        more = f" (nor are {abbreviated(others, quoted=True)})" if others else ""
        raise header.error(
            f"{header.names[i]!r} is not a measurement column{more}",
            col=i,
            fix="columns are 't' and '<sensor>_<gyr|acc|mag>_<x|y|z>'; remove or rename it",
        )
    if unknown_sensor:
        sensor, cols = next(iter(unknown_sensor.items()))
        others = [s for s in unknown_sensor if s != sensor]
        also = f" (nor {abbreviated(others, quoted=True)})" if others else ""
        raise header.error(
            f"model {model.name!r} has no sensor {sensor!r}{also}; its sensors are "
            f"{', '.join(sensors)}",
            col=cols[0],
            fix="remove the columns of that sensor or use a model that has it"
            + fit_note(header.names),
        )
    absent = list(dict.fromkeys(c[:-2] for c in wanted if c not in header.names))
    other_fix = (
        f"; or track without those channels: --ignore {','.join(absent)} (without_channels "
        "in Python)"
        if absent
        else ""
    )
    return _check_required(header, ["t", *wanted], f"model {model.name!r}", other_fix)


def joints_of(columns: Sequence[str]) -> list[str]:
    """The joints whose state columns (``X``, ``dX``, ``ddX``) are among ``columns``, in
    their order: those a truth's or an estimate's header names."""
    present = set(columns)
    return [
        c
        for c in columns
        if c != "t" and c not in BASE_COLUMNS and not c.endswith(STD_SUFFIX)
        and "d" + c in present and "dd" + c in present
    ]


def fitting_models(columns: Sequence[str]) -> list[str]:
    """The known models (:func:`limbtrack.body.model.model_names`) that a file with these columns
    is a recording or a joint trajectory of: it holds every measurement column of the model,
    or every state column, and no sensor or joint the model lacks; the models more of whose
    columns it holds first."""
    from limbtrack.body.model import load_model, model_names

    present = set(columns)
    sensors = {
        parts[0] for parts in (c.rsplit("_", 2) for c in columns)
        if len(parts) == 3 and parts[1] in CHANNELS and parts[2] in AXES
    }
    joints = set(joints_of(columns))
    fits: list[tuple[int, str]] = []
    for name in model_names():
        model = load_model(name)
        for own, named, known in ((model.measurement_columns(), sensors, model.sensor_names),
                                  (model.state_columns(), joints, model.joint_names)):
            if present.issuperset(own) and named.issubset(known):
                fits.append((len(own), name))
                break
    return [name for _, name in sorted(fits, key=lambda fit: -fit[0])]


def model_of(trajectory: Estimate) -> Model:
    """The known model a trajectory read without one (its joints as its header names them)
    is of, the first of :func:`fitting_models`; a ``ValueError`` naming its joints when
    there is none."""
    from limbtrack.body.model import load_model

    fits = fitting_models(trajectory.columns)
    if not fits:
        raise ValueError(
            f"{trajectory.source or 'the trajectory'}: its joints "
            f"{abbreviated(trajectory.joint_names)} are those of no known model; give its "
            "model (--model FILE.toml)"
        )
    return load_model(fits[0])


class _Named(Exception):
    """Stops a reader at the header, which is all :func:`table_columns` wants."""

    def __init__(self, names: list[str]) -> None:
        self.names = names


def table_columns(path: str | os.PathLike[str]) -> list[str]:
    """The column names of a table file (CSV; Parquet for a ``.parquet`` path), from its
    header alone; a file without one is a :class:`RecordingError`."""

    def named(header: Header) -> list[int]:
        raise _Named(header.names)

    try:
        next(format_of(path).read_blocks(path, "t,...", named, False, _MISSING_FIX))
    except _Named as e:
        return e.names
    raise AssertionError("the reader gave rows before their header")


def fit_note(columns: Sequence[str]) -> str:
    """The end of a message that names the model a file with these columns fits, if one does
    (:func:`fitting_models`)."""
    fits = fitting_models(columns)
    return f"; its columns fit model {fits[0]!r} (--model {fits[0]})" if fits else ""


def _state_columns_from_header(header: Header) -> list[str]:
    joints = joints_of(header.names)
    if not joints:
        raise header.error(
            "no joint state columns found",
            fix="expected 't' followed by q1,...,qn, dq1,...,dqn, ddq1,...,ddqn",
        )
    return joints + ["d" + j for j in joints] + ["dd" + j for j in joints]


def _load_states(
    path_or_file: PathOrFile, model: Model | None, with_std: bool | None, missing: str = "error"
) -> Estimate:
    """The trajectory in the file, with its standard deviations if ``with_std``, without
    them if False, and with them if the file has any when None."""
    _check_missing(missing)
    what = {True: "an estimate", False: "a state trajectory", None: "an estimate or a truth"}[
        with_std]
    state: list[str] = []
    has_std = [bool(with_std)]
    has_base = [False]

    def select(header: Header) -> list[int]:
        _check_required(header, ["t"], what)
        state.extend(
            model.state_columns() if model is not None else _state_columns_from_header(header)
        )
        # A free base's columns come all together or not at all (a fixed base, older files).
        has_base[0] = any(c in header.names for c in BASE_COLUMNS)
        if has_base[0]:
            _check_required(header, BASE_COLUMNS, "a free base's state")
            state.extend(BASE_COLUMNS)
        required = ["t", *state]
        fit = "" if set(state).issubset(header.names) else fit_note(header.names)
        if with_std is None:
            has_std[0] = any(c + STD_SUFFIX in header.names for c in state)
        if has_std[0]:
            _check_required(header, required, what, fit)
            required += [c + STD_SUFFIX for c in state]
            if not any(c + STD_SUFFIX in header.names for c in state):
                raise header.error(
                    f"no standard deviation columns (such as {state[0] + STD_SUFFIX!r})",
                    fix="an estimate has one '<column>_std' per state column; read a ground "
                    "truth with load_truth instead",
                )
        return _check_required(header, required, what, fit)

    if model is not None:
        example = ",".join(["t", *model.state_columns()[:2], "..."])
    else:
        example = "t,q1,q2,...,dq1,...,ddq1,..."
    header, values, lines = whole(format_of(path_or_file).read_blocks(
        path_or_file, example, select, missing == "skip", _MISSING_FIX
    ))
    t = values[:, 0]
    _check_time(header, t, lines, header.names.index("t"))
    n = len(state)
    joints = n - len(BASE_COLUMNS) * has_base[0]
    mean = values[:, 1 : 1 + n]
    std = values[:, 1 + n :] if has_std[0] else None

    def base(block: np.ndarray | None) -> np.ndarray | None:
        return block[:, joints:] if has_base[0] and block is not None else None

    return Estimate(t, mean[:, :joints], None if std is None else std[:, :joints],
                    state[:joints], header.source, base(mean), base(std))


def load_estimate(path_or_file: PathOrFile, model: Model | None = None) -> Estimate:
    """Read an estimate: ``t``, the state columns, then one ``<col>_std`` per state column.

    With a model, the state columns are ``model.state_columns()``; without one they are
    taken from the header (``X``, ``dX``, ``ddX`` for each joint ``X``). A free base's
    columns (:data:`BASE_COLUMNS`), where the file has any, must all be there, each with its
    ``_std``; they fill ``base`` and ``base_std``. Other columns are ignored.
    """
    return _load_states(path_or_file, model, with_std=True)


def load_trajectory(path_or_file: PathOrFile, model: Model | None = None) -> Estimate:
    """Read an estimate or a ground truth: as :func:`load_estimate` when the file has
    ``<col>_std`` columns (then it needs one per state column), else as :func:`load_truth`
    (``std`` None)."""
    return _load_states(path_or_file, model, with_std=None)


def load_truth(
    path_or_file: PathOrFile,
    model: Model | None = None,
    missing: Literal["error", "skip"] = "error",
) -> Estimate:
    """Read a ground truth: ``t`` and the state columns, and a free base's
    (:data:`BASE_COLUMNS`) where the file has them; the result's ``std`` is None.

    Extra columns are ignored, so an estimate file can serve as the reference too. With
    ``missing="skip"`` an empty or NaN cell (a gap in an optical reference) is read as NaN,
    which :func:`limbtrack.evaluate` leaves out; by default it is an error.
    """
    return _load_states(path_or_file, model, with_std=False, missing=missing)


# ---------------------------------------------------------------------------------------------
# Writing


def _write_states(
    path_or_file: PathOrFile, trajectory: Estimate, model: Model | None,
    header: Sequence[str], *blocks: np.ndarray,
) -> None:
    """A joint-state trajectory as a table, or its joint angles (and a free base's position)
    in a format written from them and the model (OpenSim's ``.mot`` and ``.sto``)."""
    form = format_of(path_or_file)
    if not hasattr(form, "write_angles"):
        write_table(path_or_file, header, trajectory.t, *blocks)
        return
    if model is None:
        raise ValueError(
            f"{path_or_file}: a {os.path.splitext(str(path_or_file))[1]} file is written "
            "from the model's joints and sensors: pass the model (model=...)"
        )
    q = angles_of(trajectory, model.joint_names, "trajectory", f"model {model.name!r}")
    form.write_angles(path_or_file, trajectory.t, q, model, trajectory.base_position)


def angles_of(trajectory: Estimate, joints: Sequence[str], what: str, whose: str) -> np.ndarray:
    """The angles of ``joints`` in ``trajectory``, (N, len(joints)); a ``ValueError`` naming
    the ``what`` and ``whose`` joints are missing."""
    missing = [j for j in joints if j not in trajectory.joint_names]
    if missing:
        source = f" ({trajectory.source})" if trajectory.source else ""
        raise ValueError(f"the {what}{source} lacks the joints {', '.join(missing)} of {whose}")
    return trajectory.q[:, [trajectory.joint_names.index(j) for j in joints]]


def save_recording(path_or_file: PathOrFile, recording: Recording) -> None:
    """Write a recording (CSV; Parquet for a ``.parquet`` path); the values read back bit
    for bit."""
    write_table(path_or_file, ["t", *recording.columns], recording.t, recording.z)


def save_estimate(
    path_or_file: PathOrFile, estimate: Estimate, model: Model | None = None
) -> None:
    """Write an estimate: ``t``, the state columns (a free base's last), then one
    ``<col>_std`` each (CSV; Parquet for a ``.parquet`` path).

    A ``.mot`` path gets the joint angles of ``model`` in degrees (OpenSim's motion file) and
    a free base's position as ``pelvis_tx``, ``pelvis_ty``, ``pelvis_tz`` in OpenSim's
    ground, a ``.sto`` path the orientations of its sensors (OpenSense's quaternion table);
    both need the model, and keep neither the rates nor the standard deviations.
    """
    if estimate.std is None:
        raise ValueError("this trajectory has no standard deviations; write it with save_truth")
    _write_states(path_or_file, estimate, model, _estimate_header(estimate.state_columns),
                  *estimate.state_blocks())


def _estimate_header(columns: Sequence[str]) -> list[str]:
    return ["t", *columns, *(c + STD_SUFFIX for c in columns)]


def writes_rows(path_or_file: PathOrFile) -> bool:
    """Whether an estimate can be written to ``path_or_file`` a block of rows at a time by
    :func:`estimate_writer`: a CSV or Parquet path. An OpenSim file's header counts its
    rows, and standard output cannot take back a part written before an error."""
    return (isinstance(path_or_file, (str, os.PathLike)) and path_or_file != "-"
            and not hasattr(format_of(path_or_file), "write_angles"))


@contextlib.contextmanager
def estimate_writer(
    path_or_file: PathOrFile, columns: Sequence[str]
) -> Iterator[Callable[[np.ndarray, np.ndarray, np.ndarray], None]]:
    """``write(t, mean, std)`` appending rows of an estimate of the state ``columns`` (a free
    base's last, :attr:`Estimate.state_columns`), the file what :func:`save_estimate` writes
    of the whole estimate, byte for byte in CSV; the
    path is replaced only once the context ends without an error (see
    :func:`limbtrack.io.streams.output_path`), and on an error nothing is left there."""
    with format_of(path_or_file).table_writer(path_or_file, _estimate_header(columns)) as write:
        yield write


def save_truth(path_or_file: PathOrFile, truth: Estimate, model: Model | None = None) -> None:
    """Write a state trajectory: ``t`` and the state columns, a free base's last (any std is
    left out); to a ``.mot`` or ``.sto`` path as :func:`save_estimate` does, with the model."""
    _write_states(path_or_file, truth, model, ["t", *truth.state_columns],
                  *(b for b in (truth.mean, truth.base) if b is not None))

