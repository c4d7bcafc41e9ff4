"""The old path of :mod:`limbtrack.io.formats`, kept for one release: import from there.

``limbtrack.formats.<name>`` is the very module ``limbtrack.io.formats.<name>`` (the same
object in :data:`sys.modules`), so that what is set on one, as tests do with ``BLOCK_ROWS``,
holds for the other, and ``format_of`` gives the module under either name.
"""

# ruff: noqa: F401

import sys

from limbtrack.io.formats import (
    BY_EXTENSION,
    SOURCES,
    apdm,
    csv,
    format_of,
    mapping,
    mot,
    opensim,
    parquet,
    source_format_of,
    sources,
    sto,
    table,
    text,
    units,
    write_table,
    xsens_dot,
    xsens_mt,
)
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.streams import PathOrFile

__all__ = ["BY_EXTENSION", "SOURCES", "format_of", "source_format_of", "write_table"]

for _module in (apdm, csv, mapping, mot, opensim, parquet, sources, sto, table, text, units,
                xsens_dot, xsens_mt):
    sys.modules[f"{__name__}.{_module.__name__.rpartition('.')[2]}"] = _module
