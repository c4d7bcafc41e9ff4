"""File formats of recordings, estimates and ground truths, one module per format, chosen by
the file's extension.

A table format (CSV, Parquet) reads and writes a table of float columns under a header (see
:mod:`limbtrack.formats.table`); what the columns must be is :mod:`limbtrack.io`'s business,
the same for every format. An OpenSim format (``.mot``, ``.sto``) is written from the joint
angles of an estimate or a truth and its model (``write_angles``), and its ``read_table`` and
``write_table`` refuse with the reason and the fix (:mod:`limbtrack.formats.opensim`).
"""

from __future__ import annotations

import os
from types import ModuleType

from limbtrack.formats import csv, mot, parquet, sto
from limbtrack.streams import PathOrFile

__all__ = ["BY_EXTENSION", "format_of"]

#: The format of a path by its extension, in lower case.
BY_EXTENSION: dict[str, ModuleType] = {".csv": csv, ".parquet": parquet, ".mot": mot, ".sto": sto}


def format_of(path_or_file: PathOrFile) -> ModuleType:
    """The format module of a path; any other extension, ``"-"`` and an open file are CSV,
    as they always were."""
    if isinstance(path_or_file, (str, os.PathLike)):
        extension = os.path.splitext(os.fspath(path_or_file))[1].lower()
        return BY_EXTENSION.get(extension, csv)
    return csv
