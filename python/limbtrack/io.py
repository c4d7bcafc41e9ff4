"""Reading and writing recordings, estimates and ground-truth trajectories as CSV.

A recording has one header line and one row per sample::

    t,upperarm_gyr_x,upperarm_gyr_y,...,forearm_mag_z

with measurement columns named ``<sensor>_<gyr|acc|mag>_<x|y|z>``. An estimate or a ground
truth has ``t`` followed by the model's state columns (``q1..qn, dq1..dqn, ddq1..ddqn``); an
estimate adds one ``<col>_std`` column per state column.

Every path argument also accepts ``"-"`` (standard input or output) or an open text file.
"""

from __future__ import annotations

import contextlib
import csv
import errno
import io as _io
import math
import operator
import os
import signal
import stat
import sys
import tempfile
import threading
import warnings
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import IO, TYPE_CHECKING, Literal, Union

import numpy as np

if TYPE_CHECKING:
    import pandas

    from limbtrack._core import Model

__all__ = [
    "PathOrFile",
    "RecordingError",
    "IgnoredColumnsWarning",
    "Recording",
    "Estimate",
    "load_recording",
    "save_recording",
    "load_estimate",
    "save_estimate",
    "load_truth",
    "save_truth",
    "open_output",
    "file_identity",
    "same_file",
    "stdout_stream",
    "Terminated",
    "signals_raise",
]

PathOrFile = Union[str, "os.PathLike[str]", IO[str]]

CHANNELS = ("gyr", "acc", "mag")
AXES = ("x", "y", "z")
STD_SUFFIX = "_std"


class RecordingError(ValueError):
    """A CSV file that cannot be read as a recording, estimate or truth.

    The message names the file and, where they are known, the line and the column, and says
    how to fix the file. The same facts are kept as attributes for programs.
    """

    def __init__(
        self,
        source: str,
        problem: str,
        *,
        line: int | None = None,
        column: str | None = None,
        column_number: int | None = None,
        fix: str | None = None,
    ) -> None:
        self.source = source
        self.problem = problem
        self.line = line
        self.column = column
        self.column_number = column_number
        self.fix = fix
        where = [source]
        if line is not None:
            where.append(f"line {line}")
        if column is not None:
            where.append(
                f"column {column_number} {column!r}" if column_number else f"column {column!r}"
            )
        message = ", ".join(where[1:])
        message = f"{source}: {message + ': ' if message else ''}{problem}"
        if fix:
            message += f"; {fix}"
        super().__init__(message)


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
    """

    t: np.ndarray
    mean: np.ndarray
    std: np.ndarray | None
    columns: list[str]
    source: str | None = None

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

    def column(self, name: str) -> np.ndarray:
        """One state column by name, e.g. ``est.column("dq2")``."""
        try:
            return self.mean[:, self.columns.index(name)]
        except ValueError:
            raise KeyError(f"no column {name!r}; columns are {', '.join(self.columns)}") from None

    def to_pandas(self) -> pandas.DataFrame:
        """A DataFrame indexed by ``t``: the state columns, then ``<col>_std`` (needs pandas)."""
        pd = _import_pandas()
        data, columns = self.mean, list(self.columns)
        if self.std is not None:
            data = np.hstack([self.mean, self.std])
            columns += [c + STD_SUFFIX for c in self.columns]
        return pd.DataFrame(data, index=pd.Index(self.t, name="t"), columns=columns)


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


@contextlib.contextmanager
def _open_input(path_or_file: PathOrFile) -> Iterator[tuple[IO[str], str]]:
    if isinstance(path_or_file, str) and path_or_file == "-":
        yield sys.stdin, "<stdin>"
    elif isinstance(path_or_file, (str, os.PathLike)):
        path = os.fspath(path_or_file)
        # utf-8-sig drops the byte-order mark that spreadsheet programs put in front of the header.
        with open(path, newline="", encoding="utf-8-sig") as f:
            yield f, path
    else:
        stream = path_or_file
        name = getattr(stream, "name", None)
        source = name if isinstance(name, str) else "<stream>"
        if isinstance(stream, (_io.RawIOBase, _io.BufferedIOBase)):
            text = _io.TextIOWrapper(stream, encoding="utf-8-sig", newline="")
            try:
                yield text, source
            finally:
                # Hand the caller's binary stream back open.
                text.detach()
        else:
            yield stream, source


@dataclass
class _Header:
    source: str
    names: list[str]
    line: int

    def error(self, problem: str, *, line: int | None = None, col: int | None = None,
              fix: str | None = None) -> RecordingError:
        return RecordingError(
            self.source,
            problem,
            line=self.line if line is None else line,
            column=self.names[col] if col is not None else None,
            column_number=col + 1 if col is not None else None,
            fix=fix,
        )


_BLOCK_ROWS = 8192


#: What to do about a missing value when the reader does not accept gaps.
_MISSING_FIX = "fill in or drop the samples with missing values"


def _read_table(
    path_or_file: PathOrFile,
    example_header: str,
    select: Callable[[_Header], list[int]],
    missing_ok: bool = False,
    missing_fix: str = _MISSING_FIX,
) -> tuple[_Header, np.ndarray, np.ndarray]:
    """Read a CSV file whose header ``select`` validates and maps to the columns to keep,
    ``t`` first.

    Returns the header, the kept columns of every row as floats (validated to be finite;
    with ``missing_ok``, an empty or NaN cell outside ``t`` is a gap read as NaN) and the line
    number of every row. Rows are converted in blocks so that a long recording never sits in
    memory as text. ``missing_fix`` is the advice given for a gap that is not allowed.
    """
    with _open_input(path_or_file) as (f, source):
        reader = csv.reader(f)
        header: _Header | None = None
        columns: list[int] = []
        width = 0
        pick: Callable[[list[str]], Sequence[str]] = list
        block: list[Sequence[str]] = []
        block_lines: list[int] = []
        values: list[np.ndarray] = []
        lines: list[int] = []

        def convert() -> None:
            assert header is not None
            values.append(
                _convert_block(header, columns, block, block_lines, missing_ok, missing_fix)
            )
            lines.extend(block_lines)
            block.clear()
            block_lines.clear()

        try:
            for row in reader:
                if not row or all(not cell.strip() for cell in row):
                    continue
                if header is None:
                    names = [cell.strip().lstrip("\ufeff") for cell in row]
                    header = _Header(source, names, reader.line_num)
                    _check_header(header, example_header)
                    columns = select(header)
                    pick = _picker(columns)
                    width = len(names)
                    continue
                if len(row) != width:
                    raise header.error(
                        f"{len(row)} field{'s' if len(row) != 1 else ''}, but the header "
                        f"has {width} columns",
                        line=reader.line_num,
                        fix="every row needs one value per header column (look for a "
                        "missing or extra comma)",
                    )
                block.append(pick(row))
                block_lines.append(reader.line_num)
                if len(block) == _BLOCK_ROWS:
                    convert()
        except csv.Error as e:
            raise RecordingError(
                source, f"not a valid CSV file ({e})", line=reader.line_num or None
            ) from None
        except UnicodeDecodeError as e:
            raise RecordingError(
                source,
                f"not a UTF-8 text file (undecodable byte at offset {e.start})",
                fix="a recording must be a comma-separated text file",
            ) from None
        if header is None:
            raise RecordingError(
                source,
                "the file is empty",
                fix=f"expected a header line such as '{example_header}' and one row per sample",
            )
        if block:
            convert()
    if not lines:
        raise header.error(
            "the file has a header but no data rows",
            fix="add one row per sample below the header",
        )
    return header, np.concatenate(values), np.asarray(lines)


def _picker(columns: list[int]) -> Callable[[list[str]], Sequence[str]]:
    if len(columns) == 1:
        only = columns[0]
        return lambda row: (row[only],)
    return operator.itemgetter(*columns)  # type: ignore[return-value]


def _convert_block(
    header: _Header,
    columns: list[int],
    block: list[Sequence[str]],
    lines: list[int],
    missing_ok: bool,
    missing_fix: str,
) -> np.ndarray:
    try:
        values = np.array(block, dtype=np.float64)
    except ValueError:
        # numpy reads no empty cell as a gap, nor says where a bad cell is: cell by cell.
        values = np.array(
            [
                [
                    _cell(header, text, line, columns[k], k > 0 and missing_ok, missing_fix)
                    for k, text in enumerate(row)
                ]
                for row, line in zip(block, lines, strict=True)
            ]
        )
    values = values.reshape(len(block), len(columns))
    bad = ~np.isfinite(values)
    if missing_ok:
        bad[:, 1:] &= ~np.isnan(values[:, 1:])
    if bad.any():
        r, k = (int(i) for i in np.argwhere(bad)[0])
        if k == 0:
            fix = "every sample needs a time t; drop the rows without one"
        elif missing_ok:
            fix = "a gap is an empty or NaN cell, an infinity is a broken value: fix the cell"
        else:
            fix = missing_fix
        raise header.error(
            f"value {block[r][k].strip()!r} is not finite",
            line=lines[r], col=columns[k], fix=fix,
        )
    return values


def _cell(header: _Header, text: str, line: int, col: int, gap_ok: bool, gap_fix: str) -> float:
    """The value of one cell; an empty one is NaN where ``gap_ok``, else an error."""
    if not text.strip():
        if gap_ok:
            return math.nan
        fix = "every sample needs a time t" if header.names[col] == "t" else gap_fix
        raise header.error("empty cell", line=line, col=col, fix=fix)
    try:
        return float(text)
    except ValueError:
        raise header.error(
            f"{text!r} is not a number", line=line, col=col,
            fix="every cell must be a decimal number such as 0.25 or -1.5e-3",
        ) from None


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


#: Separators that spreadsheet programs write in place of commas, by their names.
_OTHER_SEPARATORS = {";": "semicolons", "\t": "tabs", "|": "'|'"}


def _check_header(header: _Header, example_header: str) -> None:
    names = header.names
    for separator, what in _OTHER_SEPARATORS.items():
        # Read with commas, such a header is a single column named after all of it.
        if any(separator in name for name in names):
            shown = names[0] if len(names[0]) <= 40 else names[0][:37] + "..."
            raise header.error(
                f"the header {shown!r} holds {what}: the separator looks wrong",
                fix=f"a recording is comma-separated: replace the {what} by commas (from a "
                "spreadsheet, save as CSV with ',' between values and '.' as the decimal "
                "point)",
            )
    if all(_is_number(cell) for cell in names):
        raise header.error(
            "the first line holds numbers, not column names",
            fix=f"the file needs a header line naming its columns, such as '{example_header}'",
        )
    for i, name in enumerate(names):
        if not name:
            raise header.error(
                "empty column name", col=i, fix="every column needs a name in the header"
            )
    first: dict[str, int] = {}
    for i, name in enumerate(names):
        if name in first:
            raise header.error(
                f"column {name!r} appears twice (columns {first[name] + 1} and {i + 1})",
                fix="each column must appear once; remove or rename one of them",
            )
        first[name] = i


def _check_required(
    header: _Header, required: Sequence[str], what: str, other_fix: str = ""
) -> list[int]:
    missing = [c for c in required if c not in header.names]
    if missing:
        raise header.error(
            f"missing {'column' if len(missing) == 1 else f'{len(missing)} columns'}: "
            f"{', '.join(missing)}",
            fix=f"{what} needs the columns {_abbreviate(required)}{other_fix}",
        )
    return [header.names.index(c) for c in required]


def _abbreviate(names: Sequence[str], limit: int = 8) -> str:
    if len(names) <= limit:
        return ", ".join(names)
    return ", ".join(names[: limit - 2]) + ", ..., " + names[-1]


def _check_time(header: _Header, t: np.ndarray, lines: np.ndarray, t_col: int) -> None:
    step = np.diff(t)
    bad = np.flatnonzero(step <= 0)
    if bad.size:
        r = int(bad[0]) + 1
        relation = "repeats" if step[r - 1] == 0 else "comes before"
        now, before = float(t[r]), float(t[r - 1])
        raise header.error(
            f"time t = {now!r} {relation} the previous sample's t = {before!r} "
            f"(line {lines[r - 1]})",
            line=int(lines[r]), col=t_col,
            fix="samples must be in strictly increasing time order (sort the rows or drop "
            "repeated samples)",
        )


#: Values of ``missing``: refuse gaps, or read them as NaN.
_MISSING = ("error", "skip")


def load_recording(
    path_or_file: PathOrFile, model: Model, missing: Literal["error", "skip"] = "error"
) -> Recording:
    """Read a recording CSV for ``model``.

    The columns may come in any order; the returned recording's columns follow
    ``model.measurement_columns()``. Columns of the model's sensors in channels the model
    does not use (``forearm_mag_x`` for a model whose forearm sensor has no ``"mag"``) are
    left out with an :class:`IgnoredColumnsWarning` naming them. With ``missing="skip"`` an
    empty or NaN reading is read as NaN, which ``track`` with ``missing="skip"`` leaves out;
    by default it is an error. Raises :class:`RecordingError` for a file that is not a valid
    recording of this model (the message says where and how to fix it), and ``OSError`` for
    a file that cannot be opened.
    """
    _check_missing(missing)
    wanted = list(model.measurement_columns())
    example = ",".join(["t", *wanted[:2], "..."])
    unused: list[str] = []
    header, values, lines = _read_table(
        path_or_file, example, lambda h: _check_measurement_header(h, model, wanted, unused),
        missing_ok=missing == "skip",
        missing_fix=f"{_MISSING_FIX}, or leave them out of the tracking with --missing skip "
        "(missing='skip' in Python)",
    )
    t = values[:, 0]
    _check_time(header, t, lines, header.names.index("t"))
    if unused:
        warnings.warn(
            IgnoredColumnsWarning(
                f"{header.source}: ignoring the columns {', '.join(unused)}: model "
                f"{model.name!r} does not use them"
            ),
            stacklevel=2,
        )
    return Recording(t, values[:, 1:], wanted, header.source, lines)


def _check_missing(missing: str) -> None:
    if missing not in _MISSING:
        raise ValueError(f"missing must be one of {', '.join(_MISSING)}, not {missing!r}")


def _check_measurement_header(
    header: _Header, model: Model, wanted: list[str], unused: list[str]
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
        others = [repr(header.names[j]) for j in unknown_form[1:]]
        more = f" (nor are {', '.join(others)})" if others else ""
        raise header.error(
            f"{header.names[i]!r} is not a measurement column{more}",
            col=i,
            fix="columns are 't' and '<sensor>_<gyr|acc|mag>_<x|y|z>'; remove or rename it",
        )
    if unknown_sensor:
        sensor, cols = next(iter(unknown_sensor.items()))
        others = [repr(s) for s in unknown_sensor if s != sensor]
        also = f" (nor {', '.join(others)})" if others else ""
        raise header.error(
            f"model {model.name!r} has no sensor {sensor!r}{also}; its sensors are "
            f"{', '.join(sensors)}",
            col=cols[0],
            fix="remove the columns of that sensor or use a model that has it",
        )
    absent = list(dict.fromkeys(c[:-2] for c in wanted if c not in header.names))
    other_fix = (
        f"; or track without those channels: --ignore {','.join(absent)} (without_channels "
        "in Python)"
        if absent
        else ""
    )
    return _check_required(header, ["t", *wanted], f"model {model.name!r}", other_fix)


def _state_columns_from_header(header: _Header) -> list[str]:
    names = set(header.names)
    joints = [
        c
        for c in header.names
        if c != "t" and not c.endswith(STD_SUFFIX) and "d" + c in names and "dd" + c in names
    ]
    if not joints:
        raise header.error(
            "no joint state columns found",
            fix="expected 't' followed by q1,...,qn, dq1,...,dqn, ddq1,...,ddqn",
        )
    return joints + ["d" + j for j in joints] + ["dd" + j for j in joints]


def _load_states(
    path_or_file: PathOrFile, model: Model | None, with_std: bool, missing: str = "error"
) -> Estimate:
    _check_missing(missing)
    what = "an estimate" if with_std else "a state trajectory"
    state: list[str] = []

    def select(header: _Header) -> list[int]:
        _check_required(header, ["t"], what)
        state.extend(
            model.state_columns() if model is not None else _state_columns_from_header(header)
        )
        required = ["t", *state]
        if with_std:
            _check_required(header, required, what)
            required += [c + STD_SUFFIX for c in state]
            if not any(c + STD_SUFFIX in header.names for c in state):
                raise header.error(
                    f"no standard deviation columns (such as {state[0] + STD_SUFFIX!r})",
                    fix="an estimate has one '<column>_std' per state column; read a ground "
                    "truth with load_truth instead",
                )
        return _check_required(header, required, what)

    if model is not None:
        example = ",".join(["t", *model.state_columns()[:2], "..."])
    else:
        example = "t,q1,q2,...,dq1,...,ddq1,..."
    header, values, lines = _read_table(path_or_file, example, select, missing == "skip")
    t = values[:, 0]
    _check_time(header, t, lines, header.names.index("t"))
    n = len(state)
    std = values[:, 1 + n :] if with_std else None
    return Estimate(t, values[:, 1 : 1 + n], std, state, header.source)


def load_estimate(path_or_file: PathOrFile, model: Model | None = None) -> Estimate:
    """Read an estimate CSV: ``t``, the state columns, then one ``<col>_std`` per state column.

    With a model, the state columns are ``model.state_columns()``; without one they are
    taken from the header (``X``, ``dX``, ``ddX`` for each joint ``X``). Other columns are
    ignored.
    """
    return _load_states(path_or_file, model, with_std=True)


def load_truth(
    path_or_file: PathOrFile,
    model: Model | None = None,
    missing: Literal["error", "skip"] = "error",
) -> Estimate:
    """Read a ground-truth CSV: ``t`` and the state columns; the result's ``std`` is None.

    Extra columns are ignored, so an estimate file can serve as the reference too. With
    ``missing="skip"`` an empty or NaN cell (a gap in an optical reference) is read as NaN,
    which :func:`limbtrack.evaluate` leaves out; by default it is an error.
    """
    return _load_states(path_or_file, model, with_std=False, missing=missing)


# ---------------------------------------------------------------------------------------------
# Writing


def _default_mode() -> int:
    # mkstemp creates files readable by the owner only; give the output the mode a plain
    # open() would have.
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def file_identity(path: str | os.PathLike[str]) -> tuple[object, ...]:
    """What tells files apart: the device and inode of a file that exists, so that a hard
    link or another path to it is the same file; else the path with links and ``..``
    resolved, which the file would get."""
    try:
        status = os.stat(path)
    except OSError:
        return ("path", os.path.realpath(path))
    return ("inode", status.st_dev, status.st_ino)


def same_file(a: str | os.PathLike[str], b: str | os.PathLike[str]) -> bool:
    """Whether two paths name one file (see :func:`file_identity`)."""
    return file_identity(a) == file_identity(b)


def stdout_stream() -> IO[str]:
    """Standard output, or an ``OSError`` saying what to do when it was closed (``>&-``),
    where Python leaves ``sys.stdout`` None."""
    if sys.stdout is None:
        raise OSError(
            errno.EBADF,
            "standard output is closed; write to a file with -o FILE, or discard the output "
            "with -o /dev/null",
            "<stdout>",
        )
    return sys.stdout


@contextlib.contextmanager
def open_output(path_or_file: PathOrFile) -> Iterator[IO[str]]:
    """A text stream for writing a CSV file.

    ``"-"`` writes to standard output and an open file is written as is. A path is written
    to a temporary file in the same directory that replaces the path only once everything
    has been written, so a failure leaves any existing file untouched and no partial file.
    A symbolic link is followed: the file it points to is replaced, and the link kept. What
    is not a regular file (``/dev/null``, a named pipe) is written in place, as a shell's
    ``>`` would: replacing it would turn a device into a plain file.
    """
    if isinstance(path_or_file, str) and path_or_file == "-":
        stream = stdout_stream()
        yield stream
        stream.flush()
        return
    if not isinstance(path_or_file, (str, os.PathLike)):
        yield path_or_file
        return
    path = os.path.realpath(path_or_file)
    directory = os.path.dirname(path)
    try:
        status = os.stat(path)
    except FileNotFoundError:
        mode = _default_mode()
    else:
        if stat.S_ISDIR(status.st_mode):
            raise IsADirectoryError(errno.EISDIR, "Is a directory", os.fspath(path_or_file))
        if not stat.S_ISREG(status.st_mode):
            with open(path, "w", newline="", encoding="utf-8") as f:
                yield f
            return
        mode = stat.S_IMODE(status.st_mode)
    try:
        fd, tmp = tempfile.mkstemp(
            dir=directory, prefix=f".{os.path.basename(path)}.", suffix=".tmp"
        )
    except OSError as e:
        raise type(e)(e.errno, e.strerror, os.fspath(path_or_file)) from None
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as f:
            yield f
        os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


class Terminated(BaseException):
    """SIGTERM or SIGHUP, raised where the program is (see :func:`signals_raise`), so that
    what Ctrl-C cleans up (an unfinished output's temporary file) is cleaned up for these
    too. Not an ``Exception``: no ``except Exception`` swallows it."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(signal.Signals(signum).name)


#: The signals that end a program and that :func:`signals_raise` turns into exceptions.
_ENDING_SIGNALS = tuple(
    getattr(signal, name) for name in ("SIGTERM", "SIGHUP") if hasattr(signal, name)
)


@contextlib.contextmanager
def signals_raise() -> Iterator[None]:
    """Inside, SIGTERM and SIGHUP raise :class:`Terminated` instead of ending the process
    where it stands. Python can install signal handlers only in the main thread; elsewhere
    this does nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: object) -> None:
        raise Terminated(signum)

    previous = {s: signal.signal(s, handler) for s in _ENDING_SIGNALS}
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


def _write_table(
    path_or_file: PathOrFile, header: Sequence[str], t: np.ndarray, *blocks: np.ndarray
) -> None:
    t = np.asarray(t, dtype=np.float64)
    with open_output(path_or_file) as f:
        # csv.writer formats floats with repr(), the shortest text that reads back to the
        # identical double.
        writer = csv.writer(f, lineterminator="\n")
        writer.writerow(header)
        # By blocks of rows: a long recording as Python floats all at once would take some
        # ten times its size in memory (an hour's estimate, 360,000 rows: 360 MB).
        for start in range(0, len(t), _BLOCK_ROWS):
            rows = slice(start, start + _BLOCK_ROWS)
            writer.writerows(np.column_stack([t[rows], *(b[rows] for b in blocks)]).tolist())


def save_recording(path_or_file: PathOrFile, recording: Recording) -> None:
    """Write a recording CSV; the values read back bit for bit."""
    _write_table(path_or_file, ["t", *recording.columns], recording.t, recording.z)


def save_estimate(path_or_file: PathOrFile, estimate: Estimate) -> None:
    """Write an estimate CSV: ``t``, the state columns, then one ``<col>_std`` each."""
    if estimate.std is None:
        raise ValueError("this trajectory has no standard deviations; write it with save_truth")
    header = ["t", *estimate.columns, *(c + STD_SUFFIX for c in estimate.columns)]
    _write_table(path_or_file, header, estimate.t, estimate.mean, estimate.std)


def save_truth(path_or_file: PathOrFile, truth: Estimate) -> None:
    """Write a state trajectory CSV: ``t`` and the state columns (any std is left out)."""
    _write_table(path_or_file, ["t", *truth.columns], truth.t, truth.mean)
