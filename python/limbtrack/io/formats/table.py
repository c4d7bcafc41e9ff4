"""What every table format shares: the error it raises, the header it validates, and the
checks of the values it reads.

A format module has ``read_blocks(path_or_file, example_header, select, missing_ok,
missing_fix)``, which yields, a block of rows at a time in file order, the :class:`Header`, the
columns ``select`` picks (``t`` first) of the block's rows as floats and the file line of each
row (None where rows have no lines); ``table_writer(path_or_file, header)``, a context in which
``write(t, *blocks)`` appends ``t`` and the columns of the blocks as rows, the file complete
only once the context ends without an error.
"""

from __future__ import annotations

import functools
import itertools
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import IO

import numpy as np

__all__ = ["BLOCK_ROWS", "MAX_LINE", "Header", "RecordingError", "abbreviated", "bad_value",
           "bounded_lines", "check_names", "first_out_of_order", "float_arrays", "from_arrow",
           "is_number", "line_too_long", "row_blocks", "to_arrow", "whole"]

#: Rows converted or written at a time: a long recording never sits in memory as text or as
#: Python floats (an hour's estimate, 360,000 rows, would take some 360 MB as floats).
BLOCK_ROWS = 8192

#: The longest line of a text table read, its end included, in characters (bytes where read
#: as bytes): a file without line ends (a binary file, a damaged export) would otherwise be
#: read whole into memory as one line before anything could be said about it.
MAX_LINE = 1 << 20


class RecordingError(ValueError):
    """A file that cannot be read as a recording, estimate or truth.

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

    def __reduce__(self):  # type: ignore[no-untyped-def]
        # Pickled whole, as a worker of a cluster sends it back: Exception's own pickling
        # would call __init__ with the message alone.
        where = {"line": self.line, "column": self.column, "column_number": self.column_number,
                 "fix": self.fix}
        return functools.partial(RecordingError, **where), (self.source, self.problem)


@dataclass
class Header:
    """A table's column names, with where they are (``line`` is None in a file without lines),
    and, where the reader knows it before the rows, how many rows there are at most."""

    source: str
    names: list[str]
    line: int | None
    rows: int | None = None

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


def check_names(header: Header) -> None:
    """Refuse an empty or a repeated column name."""
    for i, name in enumerate(header.names):
        if not name:
            raise header.error(
                "empty column name", col=i, fix="every column needs a name in the header"
            )
    first: dict[str, int] = {}
    for i, name in enumerate(header.names):
        if name in first:
            raise header.error(
                f"column {name!r} appears twice (columns {first[name] + 1} and {i + 1})",
                fix="each column must appear once; remove or rename one of them",
            )
        first[name] = i


def bounded_lines(text: IO[str], source: str) -> Iterator[str]:
    """The lines of the text stream ``text`` as a ``csv.reader`` takes them, each of at most
    :data:`MAX_LINE` characters; a longer one is a :class:`RecordingError`."""
    for number, line in enumerate(iter(lambda: text.readline(MAX_LINE + 1), ""), 1):
        if len(line) > MAX_LINE:
            raise line_too_long(source, number)
        yield line


def line_too_long(source: str, line: int) -> RecordingError:
    return RecordingError(
        source, f"longer than {MAX_LINE:,} characters", line=line,
        fix="a header or a row is far shorter: a file without line ends (a binary or "
        "damaged file) is no text table",
    )


def abbreviated(names: Sequence[str], limit: int = 8, quoted: bool = False) -> str:
    """``names`` joined by commas, with ``...`` for those between the first ``limit - 2`` and
    the last where there are more than ``limit``: a message stays one short line whatever
    the header (one of a million columns would make it megabytes)."""
    shown = list(names) if len(names) <= limit else [*names[: limit - 2], names[-1]]
    if quoted:
        shown = [repr(name) for name in shown]
    if len(names) > limit:
        shown.insert(limit - 2, "...")
    return ", ".join(shown)


def first_out_of_order(values: np.ndarray) -> int | None:
    """The index of the first value that is not above the one before it, or None. Compared,
    not subtracted: the difference of two large values overflows (1e308 after -1e308, in
    floats; times 2^63 apart, in integers), with a warning or silently."""
    bad = np.flatnonzero(values[1:] <= values[:-1])
    return int(bad[0]) + 1 if bad.size else None


def is_number(text: str) -> bool:
    """Whether a cell's text reads as a float."""
    try:
        float(text)
    except ValueError:
        return False
    return True


def bad_value(
    values: np.ndarray, missing_ok: bool, missing_fix: str
) -> tuple[int, int, str] | None:
    """The first value in row order that is not allowed (not finite; with ``missing_ok`` a NaN
    outside ``t``, column 0, is a gap and allowed): its row, its column and the fix to give."""
    bad = ~np.isfinite(values)
    if missing_ok:
        bad[:, 1:] &= ~np.isnan(values[:, 1:])
    if not bad.any():
        return None
    r, k = (int(i) for i in np.argwhere(bad)[0])
    if k == 0:
        fix = "every sample needs a time t; drop the rows without one"
    elif missing_ok:
        fix = "a gap is an empty or NaN cell, an infinity is a broken value: fix the cell"
    else:
        fix = missing_fix
    return r, k, fix


def whole(
    blocks: Iterable[tuple[Header, np.ndarray, np.ndarray | None]],
) -> tuple[Header, np.ndarray, np.ndarray | None]:
    """The blocks a format's ``read_blocks`` yields as one table: into an array of the first
    header's ``rows`` as they come, so that the table is never in memory twice, or joined at
    the end where the reader could not say how many rows there are."""
    blocks = iter(blocks)
    first = next(blocks)
    header, part, part_lines = first
    if header.rows is None:
        parts = [(part, part_lines), *((p, ls) for _, p, ls in blocks)]
        values = np.concatenate([p for p, _ in parts])
        lines = None if part_lines is None else np.concatenate([ls for _, ls in parts])
        return header, values, lines
    values = np.empty((header.rows, part.shape[1]))
    lines = None if part_lines is None else np.empty(header.rows, dtype=part_lines.dtype)
    row = 0
    # A reader that hands over to another mid-file (CSV's) gives blocks under a header of
    # its own, without the count: the first header's holds for them.
    for _, block, block_lines in itertools.chain([first], blocks):
        values[row : row + len(block)] = block
        if lines is not None:
            lines[row : row + len(block)] = block_lines
        row += len(block)
    return header, values[:row], None if lines is None else lines[:row]


def row_blocks(t: np.ndarray, blocks: tuple[np.ndarray, ...], size: int) -> Iterator[np.ndarray]:
    """``t`` and the columns of ``blocks`` side by side, ``size`` rows at a time."""
    t = np.asarray(t, dtype=np.float64)
    for start in range(0, len(t), size):
        rows = slice(start, start + size)
        yield np.column_stack([t[rows], *(b[rows] for b in blocks)])


# pyarrow's own conversions from and to numpy (pa.array, to_numpy) import pandas where it is
# installed, most of a second of every command; these go through the buffers instead.


def float_arrays(block: np.ndarray) -> list:  # type: ignore[type-arg]
    """The columns of a float block as pyarrow arrays."""
    import pyarrow as pa

    columns = [np.ascontiguousarray(block[:, j], dtype=np.float64) for j in range(block.shape[1])]
    return [pa.Array.from_buffers(pa.float64(), len(c), [None, pa.py_buffer(c)]) for c in columns]


def to_arrow(block: np.ndarray, names: Sequence[str]):  # type: ignore[no-untyped-def]
    """The columns of a float block as a pyarrow table."""
    import pyarrow as pa

    return pa.Table.from_arrays(float_arrays(block), names=list(names))


def from_arrow(columns: Sequence) -> np.ndarray:  # type: ignore[type-arg]
    """Float64 pyarrow columns (arrays or chunked arrays) side by side as a numpy array, a
    null read as NaN."""
    values = np.empty((len(columns[0]) if columns else 0, len(columns)))
    for j, column in enumerate(columns):
        start = 0
        for chunk in getattr(column, "chunks", [column]):
            n = len(chunk)
            validity, data = chunk.buffers()
            part = values[start : start + n, j]
            part[:] = np.frombuffer(data, np.float64, count=n, offset=chunk.offset * 8)
            if chunk.null_count:
                valid = np.unpackbits(np.frombuffer(validity, np.uint8), bitorder="little")
                part[valid[chunk.offset : chunk.offset + n] == 0] = np.nan
            start += n
    return values


def require_module(module: str, extra: str, what: str):  # type: ignore[no-untyped-def]
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"reading {what} needs {module}: pip install 'limbtrack[{extra}]'"
        ) from None

def check_finite(source: str, name: str, values: np.ndarray, fix: str) -> None:
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = np.argwhere(bad)[0] if values.ndim == 2 else (np.flatnonzero(bad)[0], None)
        where = f"row {row}" + (f", component {col}" if col is not None else "")
        raise RecordingError(
            source, f"{where} is {values[bad][0]!r}, not a finite number", column=name, fix=fix
        )


def check_increasing(source: str, name: str, t: np.ndarray) -> None:
    check_finite(source, name, t, "every sample needs a finite time stamp")
    k = first_out_of_order(t)
    if k is not None:
        raise RecordingError(
            source,
            f"time at row {k} ({t[k]!r}) does not come after row {k - 1} ({t[k - 1]!r})",
            column=name,
            fix="time stamps must increase strictly (drop repeated samples, sort the rows)",
        )
