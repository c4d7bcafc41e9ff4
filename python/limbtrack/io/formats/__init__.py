"""File formats of recordings, estimates and ground truths, one module per format, chosen by
the file's extension; and the formats of other tools' recordings, which ``limbtrack
convert`` reads.

A table format (CSV, Parquet) reads and writes a table of float columns under a header (see
:mod:`limbtrack.io.formats.table`); what the columns must be is :mod:`limbtrack.io.recording`'s
business, the same for every format. An OpenSim format (``.mot``, ``.sto``) is written from the
joint angles of an estimate or a truth and its model (``write_angles``), and its
``read_blocks`` and ``table_writer`` refuse with the reason and the fix
(:mod:`limbtrack.io.formats.opensim`). Each source module (:data:`SOURCES`) has a ``NAME``, a
``DESCRIPTION``, ``detect(path, head)``, whether a file's first characters look like its
format, and ``read(path, options)``, the file's sensors as
:class:`~limbtrack.io.formats.sources.SensorStream` objects. BROAD trials
(:mod:`limbtrack.io.formats.broad`) and qmt's ``.mat`` files (:mod:`limbtrack.io.formats.qmt`)
are read straight into a recording, for calibration and evaluation.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from types import ModuleType

import numpy as np

from limbtrack.io.formats import apdm, csv, mapping, mot, parquet, qmt, sto, xsens_dot, xsens_mt
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.streams import PathOrFile

__all__ = ["BY_EXTENSION", "SOURCES", "format_of", "source_format_of", "write_table"]

#: The format of a path by its extension, in lower case.
BY_EXTENSION: dict[str, ModuleType] = {".csv": csv, ".parquet": parquet, ".mot": mot, ".sto": sto}


def format_of(path_or_file: PathOrFile) -> ModuleType:
    """The format module of a path; any other extension, ``"-"`` and an open file are CSV,
    as they always were."""
    if isinstance(path_or_file, (str, os.PathLike)):
        extension = os.path.splitext(os.fspath(path_or_file))[1].lower()
        return BY_EXTENSION.get(extension, csv)
    return csv


def write_table(
    path_or_file: PathOrFile, header: Sequence[str], t: np.ndarray, *blocks: np.ndarray
) -> None:
    """Write ``t`` and the columns of ``blocks`` under ``header`` in the path's format."""
    with format_of(path_or_file).table_writer(path_or_file, header) as write:
        write(t, *blocks)


#: Other tools' recordings by format name, in the order :func:`source_format_of` tries them.
SOURCES: dict[str, ModuleType] = {m.NAME: m for m in (apdm, xsens_mt, xsens_dot, qmt, mapping)}


def source_format_of(path: str) -> ModuleType:
    """The source module whose format the file's first bytes show; an error naming the
    formats otherwise."""
    with open(path, "rb") as f:
        head = f.read(1 << 14).decode("utf-8", errors="replace")
    for module in SOURCES.values():
        if module.detect(path, head):
            return module
    raise RecordingError(
        path, "not a recording of a known tool",
        fix="give its format with --format ("
        + "; ".join(f"{m.NAME}: {m.DESCRIPTION}" for m in SOURCES.values()) + ")",
    )
