"""Delimited text exports of other tools: lines before a header (comments, a preamble), the
header, and rows of numbers, some of them empty.

Only the columns a reader asks for are converted, a block of rows at a time; an empty cell
or ``NaN`` is a missing value, anything else that is not a finite number an error naming the
file, line and column.
"""

from __future__ import annotations

import csv
import math
import operator
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from limbtrack.io.formats.table import (
    BLOCK_ROWS,
    Header,
    RecordingError,
    bounded_lines,
    check_names,
    is_number,
)

__all__ = ["TextTable", "read_text_table"]


@dataclass
class TextTable:
    """The columns a reader asked for, with where they came from.

    Attributes:
        header: the header's names and line.
        preamble: the lines before the header, split at the delimiter, blank ones left out.
        columns: the header indices of ``values``' columns.
        values: one row per data line, NaN where a cell was empty or ``NaN``.
        lines: the file line of each row.
    """

    header: Header
    preamble: list[list[str]]
    columns: list[int]
    values: np.ndarray
    lines: np.ndarray

    def column(self, name: str) -> np.ndarray:
        return self.values[:, self.columns.index(self.header.names.index(name))]

    def blocks(self, columns: dict[str, list[int]]) -> dict[str, np.ndarray]:
        """For each key, the values of its header columns side by side."""
        return {key: self.values[:, [self.columns.index(i) for i in cols]]
                for key, cols in columns.items()}


def read_text_table(
    path: str | os.PathLike[str],
    delimiter: str,
    is_header: Callable[[list[str]], bool],
    select: Callable[[Header], list[int]],
    expected: str,
    comment: str | None = None,
) -> TextTable:
    """Read ``path``: the lines before the first that ``is_header`` accepts are the preamble;
    ``select`` validates the header and names the columns to convert. ``expected`` says what
    the file should look like, for the error where no header is found. Lines starting with
    ``comment`` after the header are skipped."""
    source = os.fspath(path)
    # Exports carry a vendor's sign or a device name in a code page of its own; only numbers
    # are read from them, and a broken character in a number is reported as not a number.
    with open(source, newline="", encoding="utf-8-sig", errors="replace") as f:
        reader = csv.reader(bounded_lines(f, source), delimiter=delimiter)
        preamble: list[list[str]] = []
        header: Header | None = None
        try:
            for row in reader:
                if not any(cell.strip() for cell in row):
                    continue
                if is_header(row):
                    header = Header(source, [cell.strip() for cell in row], reader.line_num)
                    break
                preamble.append(row)
            if header is None:
                raise RecordingError(source, "no header line found", fix=expected)
            check_names(header)
            columns = select(header)
            return _rows(reader, header, preamble, columns, comment)
        except csv.Error as e:
            raise RecordingError(source, f"not a delimited text file ({e})",
                                 line=reader.line_num or None, fix=expected) from None


class _Reader(Protocol):
    """What :func:`_rows` takes of a ``csv.reader``: its rows and the line it is at."""

    line_num: int

    def __iter__(self) -> Iterator[list[str]]: ...

    def __next__(self) -> list[str]: ...


def _rows(
    reader: _Reader, header: Header, preamble: list[list[str]], columns: list[int],
    comment: str | None,
) -> TextTable:
    width = max(columns) + 1
    pick: Callable[[list[str]], Sequence[str]] = (
        (lambda row: (row[columns[0]],)) if len(columns) == 1
        else operator.itemgetter(*columns)  # type: ignore[assignment]
    )
    blocks: list[np.ndarray] = []
    lines: list[int] = []
    block: list[Sequence[str]] = []
    block_lines: list[int] = []

    def convert() -> None:
        blocks.append(_convert(header, columns, block, block_lines))
        lines.extend(block_lines)
        block.clear()
        block_lines.clear()

    for row in reader:
        if not any(cell.strip() for cell in row) or (comment and row[0].startswith(comment)):
            continue
        if len(row) < width:
            raise header.error(
                f"{len(row)} field{'s' if len(row) != 1 else ''}, but column "
                f"{width} {header.names[width - 1]!r} is read", line=reader.line_num,
                fix="every row needs a value (or an empty cell) for each column of the header",
            )
        block.append(pick(row))
        block_lines.append(reader.line_num)
        if len(block) == BLOCK_ROWS:
            convert()
    if block:
        convert()
    if not lines:
        raise header.error("the file has a header but no data rows",
                           fix="export at least one sample")
    return TextTable(header, preamble, columns, np.concatenate(blocks), np.asarray(lines))


def _convert(
    header: Header, columns: list[int], block: list[Sequence[str]], lines: list[int]
) -> np.ndarray:
    try:
        values = np.array(block, dtype=np.float64).reshape(len(block), len(columns))
    except ValueError:
        # Empty cells, or a cell that is not a number: cell by cell, to say which.
        values = np.array([[_cell(header, text, line, columns[k]) for k, text in enumerate(row)]
                           for row, line in zip(block, lines, strict=True)])
    infinite = np.isinf(values)
    if infinite.any():
        r, k = (int(i) for i in np.argwhere(infinite)[0])
        raise header.error(f"value {block[r][k].strip()!r} is not finite", line=lines[r],
                           col=columns[k], fix="fix the cell, or empty it to mark a gap")
    return values


def _cell(header: Header, text: str, line: int, col: int) -> float:
    text = text.strip()
    if not text:
        return math.nan
    try:
        return float(text)
    except ValueError:
        decimal_comma = "," in text and is_number(text.replace(",", "."))
        fix = ("the decimal separator must be '.'; export with a '.' decimal point"
               if decimal_comma else "every cell read must be a number, empty, or NaN")
        raise header.error(f"{text!r} is not a number", line=line, col=col, fix=fix) from None
