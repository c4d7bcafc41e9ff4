"""Parquet tables: the columns of the CSV file, one float column each, read and written with
pyarrow."""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import numpy as np

from limbtrack.formats.table import (
    Header,
    RecordingError,
    bad_value,
    check_names,
    from_arrow,
    row_blocks,
    to_arrow,
)
from limbtrack.streams import PathOrFile, open_output

__all__ = ["read_table", "write_table"]

#: Rows per row group: Parquet compresses and reads a column a group at a time, and larger
#: groups than the CSV blocks cost less per row while keeping memory bounded.
ROW_GROUP = 65536


def _path(path_or_file: PathOrFile) -> str:
    if not isinstance(path_or_file, (str, os.PathLike)):
        raise TypeError("a Parquet file is chosen by the .parquet of its path, not an open file")
    return os.fspath(path_or_file)


def read_table(
    path_or_file: PathOrFile,
    example_header: str,
    select: Callable[[Header], list[int]],
    missing_ok: bool,
    missing_fix: str,
) -> tuple[Header, np.ndarray, None]:
    """Read the columns ``select`` picks from the file's column names, ``t`` first, as floats
    (validated as a CSV file's cells are; a null is an empty cell). Rows have no lines."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    source = _path(path_or_file)
    try:
        file = pq.ParquetFile(source)
    except pa.ArrowInvalid as e:
        raise RecordingError(
            source, f"not a Parquet file ({e})",
            fix=f"a .parquet file must hold a table with the columns {example_header}",
        ) from None
    header = Header(source, list(file.schema_arrow.names), None)
    check_names(header)
    columns = select(header)
    for i in columns:
        kind = file.schema_arrow.field(i).type
        if not (pa.types.is_floating(kind) or pa.types.is_integer(kind)):
            raise header.error(
                f"holds {kind} values, not numbers", col=i,
                fix="every column must hold numbers (Parquet double)",
            )
    table = file.read(columns=[header.names[i] for i in columns])
    if not table.num_rows:
        raise header.error("the file has no rows", fix="write one row per sample")
    values = from_arrow([column.cast(pa.float64()) for column in table.columns])
    bad = bad_value(values, missing_ok, missing_fix)
    if bad is not None:
        r, k, fix = bad
        raise header.error(
            f"value {float(values[r, k])!r} in row {r + 1} is not finite", col=columns[k], fix=fix
        )
    return header, values, None


def write_table(
    path_or_file: PathOrFile, header: Sequence[str], t: np.ndarray, *blocks: np.ndarray
) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema([(name, pa.float64()) for name in header])
    with open_output(_path(path_or_file), binary=True) as f, pq.ParquetWriter(f, schema) as out:
        for block in row_blocks(t, blocks, ROW_GROUP):
            out.write_table(to_arrow(block, header))
