"""CSV tables: one header line and one row per sample, read and written through pyarrow's CSV
reader and writer.

pyarrow reads a well-formed file at a few µs per row, a block at a time; from the first block
it refuses or that holds a value that is not allowed, the slow reader here reads on, row by
row, to say which line and column are wrong and how to fix them, in the same words whichever
reader met it (or to read what pyarrow would not, such as blank lines).
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import operator
import os
from collections.abc import Callable, Generator, Iterator, Sequence
from typing import IO

import numpy as np

from limbtrack.io.formats.table import (
    BLOCK_ROWS,
    MAX_LINE,
    Header,
    RecordingError,
    bad_value,
    bounded_lines,
    check_names,
    from_arrow,
    is_number,
    line_too_long,
)
from limbtrack.io.streams import PathOrFile, open_output, open_seekable_input

__all__ = ["read_blocks", "table_writer"]


def read_blocks(
    path_or_file: PathOrFile,
    example_header: str,
    select: Callable[[Header], list[int]],
    missing_ok: bool,
    missing_fix: str,
) -> Iterator[tuple[Header, np.ndarray, np.ndarray]]:
    """Read a CSV file whose header ``select`` validates and maps to the columns to keep,
    ``t`` first, a block of rows at a time.

    Yields the header, the kept columns of the block's rows as floats (validated to be
    finite; with ``missing_ok``, an empty or NaN cell outside ``t`` is a gap read as NaN) and
    the line number of each row. ``missing_fix`` is the advice given for a gap that is not
    allowed.
    """
    with open_seekable_input(path_or_file) as (f, source):
        delivered = yield from _read_fast(f, source, example_header, select, missing_ok)
        if delivered is None:
            return
        # The rows pyarrow gave are the file's first rows, read alike by either reader: the
        # slow one goes on from there, or says where the problem pyarrow met is.
        f.seek(0)
        text = io.TextIOWrapper(f, encoding="utf-8-sig", newline="")
        try:
            yield from _read_slow(bounded_lines(text, source), source, example_header, select,
                                  missing_ok, missing_fix, delivered)
        finally:
            text.detach()


def _header(
    row: list[str], source: str, line: int, example_header: str,
    select: Callable[[Header], list[int]],
) -> tuple[Header, list[int]]:
    names = [cell.strip().lstrip("\ufeff") for cell in row]
    header = Header(source, names, line)
    _check_header(header, example_header)
    return header, select(header)


def _read_fast(
    f: IO[bytes], source: str, example_header: str,
    select: Callable[[Header], list[int]], missing_ok: bool,
) -> Generator[tuple[Header, np.ndarray, np.ndarray], None, int | None]:
    """The table as pyarrow reads it, a batch at a time, until a batch it refuses or with a
    value not allowed, or a file that is not one plain header line over rows with one line
    each: then the number of rows given so far, for the slow reader to take over; None once
    the whole table is given. A header that is wrong is an error here already."""
    first_bytes = f.readline(MAX_LINE + 1)
    if len(first_bytes) > MAX_LINE:
        raise line_too_long(source, 1)
    try:
        first = first_bytes.decode("utf-8-sig")
        row = next(csv.reader([first]), [])
    except (UnicodeDecodeError, csv.Error):
        return 0
    # A quoted header may span lines, and blank lines may come before it: lines would not
    # count rows.
    if '"' in first or len(row) < 2 or not all(cell.strip() for cell in row):
        return 0
    header, columns = _header(row, source, 1, example_header, select)
    # pyarrow is imported here, not with limbtrack: it takes longer than the rest together.
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    keys = [str(i) for i in range(len(row))]
    kept = [keys[i] for i in columns]
    # Counted first, for load_recording to fill an array of that size (limbtrack.io.formats.
    # table.whole) without ever holding the rows twice.
    header.rows = sum(chunk.count(b"\n") for chunk in iter(lambda: f.read(1 << 20), b"")) + 1
    # pyarrow's reader reads blocks ahead on threads of its own, and may still be reading
    # once the loop below is left and even at the interpreter's exit. Its own handle on the
    # file, reading by offset (pread), leaves f where the slow reader puts it, and holds no
    # Python object that a thread of pyarrow's would release without the interpreter (a
    # Python file's buffers do: apache/arrow#34314, an abort at exit).
    pool = pa.system_memory_pool()
    stream = pa.OSFile(os.dup(f.fileno()), memory_pool=pool).get_stream(0, f.tell())
    rows = 0
    try:
        for batch in pa_csv.open_csv(
            stream,
            # Small blocks, one at a time, from the system's allocator, which hands freed
            # blocks back: pyarrow's own pool and read-ahead keep some 80 MB of a long
            # recording's batches alive.
            read_options=pa_csv.ReadOptions(
                skip_rows=1, column_names=keys, use_threads=False, block_size=1 << 18
            ),
            memory_pool=pool,
            # A blank line is then a row of the wrong width, which sends the file to the slow
            # reader, so that the lines of the rows are 2, 3, ... when the fast path succeeds.
            parse_options=pa_csv.ParseOptions(ignore_empty_lines=False),
            convert_options=pa_csv.ConvertOptions(
                include_columns=kept,
                column_types={k: pa.float64() for k in kept},
                null_values=[""],
            ),
        ):
            columns_of_batch = [batch.column(k) for k in kept]
            nulls = [column.null_count for column in columns_of_batch]
            if nulls[0] or (any(nulls) and not missing_ok):
                return rows
            part = from_arrow(columns_of_batch)
            if bad_value(part, missing_ok, "") is not None:
                return rows
            if len(part):
                yield header, part, np.arange(rows + 2, rows + 2 + len(part))
            rows += len(part)
    except pa.ArrowInvalid:
        return rows
    return None if rows else 0


def _read_slow(
    lines: Iterator[str],
    source: str,
    example_header: str,
    select: Callable[[Header], list[int]],
    missing_ok: bool,
    missing_fix: str,
    skip: int = 0,
) -> Iterator[tuple[Header, np.ndarray, np.ndarray]]:
    """:func:`read_blocks` with Python's csv module, row by row, converting a block of rows
    at a time, past the first ``skip`` rows (already read); where a row or a cell is wrong,
    says which and how to fix it."""
    reader = csv.reader(lines)
    header: Header | None = None
    columns: list[int] = []
    width = 0
    pick: Callable[[list[str]], Sequence[str]] = list
    block: list[Sequence[str]] = []
    block_lines: list[int] = []
    rows = 0

    def convert() -> tuple[Header, np.ndarray, np.ndarray]:
        assert header is not None
        values = _convert_block(header, columns, block, block_lines, missing_ok, missing_fix)
        lines = np.asarray(block_lines)
        block.clear()
        block_lines.clear()
        return header, values, lines

    try:
        for row in reader:
            if not row or all(not cell.strip() for cell in row):
                continue
            if header is None:
                header, columns = _header(row, source, reader.line_num, example_header, select)
                pick = _picker(columns)
                width = len(row)
                continue
            if len(row) != width:
                raise header.error(
                    f"{len(row)} field{'s' if len(row) != 1 else ''}, but the header "
                    f"has {width} columns",
                    line=reader.line_num,
                    fix="every row needs one value per header column (look for a "
                    "missing or extra comma)",
                )
            rows += 1
            if rows <= skip:
                continue
            block.append(pick(row))
            block_lines.append(reader.line_num)
            if len(block) == BLOCK_ROWS:
                yield convert()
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
    if not rows:
        raise header.error(
            "the file has a header but no data rows",
            fix="add one row per sample below the header",
        )
    if block:
        yield convert()


def _picker(columns: list[int]) -> Callable[[list[str]], Sequence[str]]:
    if len(columns) == 1:
        only = columns[0]
        return lambda row: (row[only],)
    return operator.itemgetter(*columns)  # type: ignore[return-value]


def _convert_block(
    header: Header,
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
    bad = bad_value(values, missing_ok, missing_fix)
    if bad is not None:
        r, k, fix = bad
        raise header.error(
            f"value {block[r][k].strip()!r} is not finite",
            line=lines[r], col=columns[k], fix=fix,
        )
    return values


def _cell(header: Header, text: str, line: int, col: int, gap_ok: bool, gap_fix: str) -> float:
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


#: Separators that spreadsheet programs write in place of commas, by their names.
_OTHER_SEPARATORS = {";": "semicolons", "\t": "tabs", "|": "'|'"}


def _check_header(header: Header, example_header: str) -> None:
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
    if all(is_number(cell) for cell in names):
        raise header.error(
            "the first line holds numbers, not column names",
            fix=f"the file needs a header line naming its columns, such as '{example_header}'",
        )
    check_names(header)


@contextlib.contextmanager
def table_writer(
    path_or_file: PathOrFile, header: Sequence[str]
) -> Iterator[Callable[..., None]]:
    """``write(t, *blocks)`` appending rows under ``header``; a path is complete only once
    the context ends without an error (:func:`limbtrack.io.streams.open_output`). Each double is
    the shortest text that reads back to it, laid out as pyarrow's CSV writer lays it out
    (100.0 as 100, -0.0 as -0, 1e-7; :func:`limbtrack._core.csv_rows`): the same text
    whatever the blocks."""
    from limbtrack._core import csv_rows

    with open_output(path_or_file) as f:
        csv.writer(f, lineterminator="\n").writerow(header)

        def write(t: np.ndarray, *blocks: np.ndarray) -> None:
            for start in range(0, len(t), BLOCK_ROWS):
                rows = slice(start, start + BLOCK_ROWS)
                f.write(csv_rows(t[rows], *(b[rows] for b in blocks)).decode("ascii"))

        yield write
