"""Parquet tables: the columns of the CSV file, one float column each, read and written with
pyarrow."""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator, Sequence

import numpy as np

from limbtrack.io.formats.table import (
    BLOCK_ROWS,
    Header,
    RecordingError,
    bad_value,
    check_names,
    from_arrow,
    row_blocks,
    to_arrow,
)
from limbtrack.io.streams import PathOrFile, open_output

__all__ = ["read_blocks", "table_writer"]

#: Rows per row group: Parquet compresses and reads a column a group at a time, and larger
#: groups than the CSV blocks cost less per row while keeping memory bounded.
ROW_GROUP = 65536


def _path(path_or_file: PathOrFile) -> str:
    if not isinstance(path_or_file, (str, os.PathLike)):
        raise TypeError("a Parquet file is chosen by the .parquet of its path, not an open file")
    return os.fspath(path_or_file)


def read_blocks(
    path_or_file: PathOrFile,
    example_header: str,
    select: Callable[[Header], list[int]],
    missing_ok: bool,
    missing_fix: str,
) -> Iterator[tuple[Header, np.ndarray, None]]:
    """Read the columns ``select`` picks from the file's column names, ``t`` first, as floats
    (validated as a CSV file's cells are; a null is an empty cell), a block of rows at a
    time. Rows have no lines."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    source = _path(path_or_file)
    try:
        # Column chunks read in small buffers as the batches need them: pre-buffered, as by
        # default, the memory they keep grows with the file.
        file = pq.ParquetFile(source, pre_buffer=False, buffer_size=1 << 16)
    except pa.ArrowInvalid as e:
        raise RecordingError(
            source, f"not a Parquet file ({e})",
            fix=f"a .parquet file must hold a table with the columns {example_header}",
        ) from None
    with file:
        header = Header(source, list(file.schema_arrow.names), None, file.metadata.num_rows)
        check_names(header)
        columns = select(header)
        for i in columns:
            kind = file.schema_arrow.field(i).type
            if not (pa.types.is_floating(kind) or pa.types.is_integer(kind)):
                raise header.error(
                    f"holds {kind} values, not numbers", col=i,
                    fix="every column must hold numbers (Parquet double)",
                )
        if not file.metadata.num_rows:
            raise header.error("the file has no rows", fix="write one row per sample")
        names = [header.names[i] for i in columns]
        rows = 0
        for batch in file.iter_batches(batch_size=BLOCK_ROWS, columns=names, use_threads=False):
            values = from_arrow([_as_float(batch.column(name)) for name in names])
            bad = bad_value(values, missing_ok, missing_fix)
            if bad is not None:
                r, k, fix = bad
                raise header.error(
                    f"value {float(values[r, k])!r} in row {rows + r + 1} is not finite",
                    col=columns[k], fix=fix,
                )
            yield header, values, None
            rows += len(values)


@contextlib.contextmanager
def table_writer(
    path_or_file: PathOrFile, header: Sequence[str]
) -> Iterator[Callable[..., None]]:
    """``write(t, *blocks)`` appending rows under ``header``, in row groups of
    :data:`ROW_GROUP` rows whatever the blocks; the file is complete only once the context
    ends without an error."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([(name, pa.float64()) for name in header])
    pending: list[np.ndarray] = []
    # No dictionary encoding: a column of measured or estimated doubles repeats few values,
    # so the dictionary pyarrow tries first is only thrown away (writing cost 5 times more).
    with open_output(_path(path_or_file), binary=True) as f, \
            pq.ParquetWriter(f, schema, use_dictionary=False) as out:

        def flush(rows: int) -> None:
            table = np.concatenate(pending)
            out.write_table(to_arrow(table[:rows], header))
            pending[:] = [table[rows:]]

        def write(t: np.ndarray, *blocks: np.ndarray) -> None:
            for block in row_blocks(t, blocks, ROW_GROUP):
                pending.append(block)
                while sum(len(p) for p in pending) >= ROW_GROUP:
                    flush(ROW_GROUP)

        yield write
        rest = sum(len(p) for p in pending)
        if rest:
            flush(rest)


def _as_float(column):  # type: ignore[no-untyped-def]
    """A column as float64, copied only when it holds another type: each copy comes from
    pyarrow's pool, which keeps what it once held."""
    import pyarrow as pa

    return column if column.type == pa.float64() else column.cast(pa.float64())
