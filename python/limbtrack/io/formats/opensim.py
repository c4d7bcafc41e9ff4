"""What OpenSim's storage files (``.mot``, ``.sto``) share: a header of ``key=value`` lines
ending in ``endheader``, a line of tab-separated column names, then one tab-separated row per
sample; and that limbtrack writes them from joint angles for OpenSim, and reads none back.

A joint-angle trajectory loses its velocities, accelerations and standard deviations in
these files (and a ``.sto`` of orientations its joint angles), so reading one back as an
estimate or a ground truth would make up what the file does not hold: the CSV or Parquet
file the tracker writes is the one to read.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterable, Iterator, Sequence
from typing import Any

import numpy as np

from limbtrack.io.formats.table import BLOCK_ROWS, Header, RecordingError, float_arrays
from limbtrack.io.streams import PathOrFile, open_output

__all__ = ["joint_angles_only", "read_blocks", "table_writer", "write_rows"]


def _kind(path_or_file: PathOrFile) -> str:
    return str(path_or_file).rsplit(".", 1)[-1].lower()


def read_blocks(
    path_or_file: PathOrFile,
    example_header: str,
    select: Callable[[Header], list[int]],
    missing_ok: bool,
    missing_fix: str,
) -> Iterator[tuple[Header, np.ndarray, None]]:
    """Refuse to read: see the module's documentation."""
    raise RecordingError(
        str(path_or_file),
        f"a .{_kind(path_or_file)} file is written for OpenSim and not read back (it lacks "
        "the joint velocities, accelerations and standard deviations)",
        fix="read the estimate or truth from the .csv or .parquet file written with it "
        "(limbtrack track -o EST.csv)",
    )


def table_writer(path_or_file: PathOrFile, header: Sequence[str]) -> Any:
    """Refuse to write a table that is not a joint-state trajectory of a model."""
    raise joint_angles_only(path_or_file)


def joint_angles_only(path_or_file: PathOrFile) -> ValueError:
    """The error for a table other than a model's joint states written to an OpenSim file."""
    kind = _kind(path_or_file)
    return ValueError(
        f"{path_or_file}: a .{kind} file is written for OpenSim from the joint angles of an "
        f"estimate or a truth and their model (limbtrack track -o EST.{kind}; "
        "save_estimate(path, estimate, model=model)); write this table as .csv or .parquet"
    )


def write_rows(
    path_or_file: PathOrFile,
    header: Iterable[str],
    columns: Sequence[str],
    t: np.ndarray,
    cells: Callable[[slice], list],  # type: ignore[type-arg]
) -> None:
    """Write the header lines, ``endheader``, the column names (``time`` first) and a row per
    sample: ``t`` and the pyarrow columns ``cells`` gives for a block of rows (float columns
    or text), each number as the shortest text that reads back to the same double."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    names = ["time", *columns]
    for name in names:
        # OpenSim splits the line of names at tabs and knows nothing of quotes.
        if not name or any(c.isspace() for c in name):
            raise ValueError(f"{path_or_file}: column name {name!r} is empty or has spaces")
    options = pa_csv.WriteOptions(include_header=False, delimiter="\t", quoting_style="none")
    pool = pa.system_memory_pool()
    with open_output(path_or_file) as f:
        f.write("".join(f"{line}\n" for line in header) + "endheader\n")
        csv.writer(f, delimiter="\t", lineterminator="\n").writerow(names)
        for start in range(0, len(t), BLOCK_ROWS):
            rows = slice(start, start + BLOCK_ROWS)
            arrays = [*float_arrays(np.asarray(t[rows])[:, None]), *cells(rows)]
            table = pa.Table.from_arrays(arrays, names=[str(i) for i in range(len(arrays))])
            sink = pa.BufferOutputStream(memory_pool=pool)
            pa_csv.write_csv(table, sink, options, memory_pool=pool)
            f.write(sink.getvalue().to_pybytes().decode("ascii"))
