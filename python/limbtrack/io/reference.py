"""Orientation references: a BROAD trial's, or a CSV file of ``t,qw,qx,qy,qz`` and optionally
``movement``, read as a :class:`~limbtrack.io.recording.Reference`. Time stamps may come at any
rate and need not be evenly spaced; they must increase strictly.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np

from limbtrack.io.formats.broad import load_broad
from limbtrack.io.formats.table import RecordingError, bounded_lines, check_increasing
from limbtrack.io.recording import QUAT_COLUMNS, Reference
from limbtrack.io.streams import PathOrFile, open_input, open_output

__all__ = ["load_reference", "save_reference"]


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
    check_increasing(source, "t", t)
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
