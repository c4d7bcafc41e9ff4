"""What every table format shares: the error it raises, the header it validates, and the
checks of the values it reads.

A format module has ``read_table(path_or_file, example_header, select, missing_ok,
missing_fix)``, which returns the :class:`Header`, the columns ``select`` picks (``t`` first) of
every row as floats and the file line of every row (None where rows have no lines), and
``write_table(path_or_file, header, t, *blocks)``, which writes ``t`` and the columns of the
blocks under ``header``, a block of rows at a time.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["BLOCK_ROWS", "Header", "RecordingError", "bad_value", "check_names", "float_arrays",
           "from_arrow", "row_blocks", "to_arrow"]

#: Rows converted or written at a time: a long recording never sits in memory as text or as
#: Python floats (an hour's estimate, 360,000 rows, would take some 360 MB as floats).
BLOCK_ROWS = 8192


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


@dataclass
class Header:
    """A table's column names, with where they are (``line`` is None in a file without lines)."""

    source: str
    names: list[str]
    line: int | None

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
