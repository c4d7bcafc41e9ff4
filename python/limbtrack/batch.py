"""Tracking many recordings in parallel, one estimate file per recording.

Each recording is read, tracked and written in a worker process of its own, so a bad file
costs only its own result: :func:`track_files` yields one :class:`FileResult` per recording,
with the error message (file, line, column and reason, as :class:`RecordingError` gives them)
in place of the numbers when it failed. Processes rather than threads: the core releases the
interpreter lock while it tracks, but reading and writing CSV is Python work that holds it.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Literal

from limbtrack._core import Model
from limbtrack.params import TrackerParams

__all__ = ["FileResult", "expand_inputs", "output_paths", "track_files"]


@dataclass
class FileResult:
    """What became of one recording.

    Attributes:
        source: the recording's path.
        output: the estimate's path (written only on success).
        samples: number of samples tracked, or None on failure.
        duration: time span of the recording [s], or None on failure.
        seconds: wall time spent on the file, reading and writing included [s].
        error: why the file failed (file, line and column where known), or None.
        notes: lines to show the user: warnings (``"warning: ..."``, such as columns the
            model does not use) and the readings left out as missing.
    """

    source: str
    output: str
    samples: int | None = None
    duration: float | None = None
    seconds: float = 0.0
    error: str | None = None
    notes: list[str] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.error is None


def expand_inputs(paths: Sequence[str], skip_suffix: str) -> list[str]:
    """The recordings named by ``paths``: files as given, and for a folder its ``*.csv`` files
    in name order, except those ending in ``skip_suffix`` (estimates of an earlier run).

    A path that does not exist is kept, to be reported with the others' results.
    """
    files: list[str] = []
    for path in paths:
        if not os.path.isdir(path):
            files.append(path)
            continue
        found = sorted(
            os.path.join(path, name)
            for name in os.listdir(path)
            if name.lower().endswith(".csv")
            and not name.endswith(skip_suffix)
            and os.path.isfile(os.path.join(path, name))
        )
        if not found:
            raise ValueError(f"{path}: the folder has no .csv recordings")
        files.extend(found)
    return files


def output_paths(sources: Sequence[str], folder: str | None, suffix: str) -> list[str]:
    """Where each recording's estimate goes: ``<name><suffix>`` for ``<name>.csv``, in
    ``folder`` or, without one, beside the recording. Two recordings that would write the
    same estimate, or an estimate that would overwrite a recording, are a ``ValueError``."""
    outputs = []
    for source in sources:
        base = os.path.basename(source)
        stem = base[:-4] if base.lower().endswith(".csv") else base
        outputs.append(os.path.join(folder if folder is not None else os.path.dirname(source),
                                    stem + suffix))
    claimed: dict[str, str] = {}
    inputs = {os.path.realpath(s) for s in sources}
    for source, output in zip(sources, outputs, strict=True):
        key = os.path.realpath(output)
        if key in inputs:
            raise ValueError(f"{source}: its estimate {output} would overwrite a recording; "
                             "choose another --suffix")
        if key in claimed:
            raise ValueError(f"{claimed[key]} and {source} would both be written to {output}; "
                             "rename one or track them into different folders")
        claimed[key] = source
    return outputs


def track_files(
    sources: Sequence[str],
    outputs: Sequence[str],
    model: Model,
    algorithm: str = "s2s1s2",
    params: TrackerParams | None = None,
    jobs: int | None = None,
) -> Iterator[FileResult]:
    """Track each of ``sources`` into the matching ``outputs`` path, ``jobs`` files at a time
    (default: one per core), yielding each file's result as soon as it is done."""
    if len(sources) != len(outputs):
        raise ValueError(f"{len(sources)} recordings but {len(outputs)} output paths")
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs must be at least 1, not {jobs}")
    workers = max(1, min(jobs or os.cpu_count() or 1, len(sources)))
    # Model objects do not pickle; the TOML text is the model, whole.
    model_toml = model.to_toml()
    # spawn: the same fresh workers on every platform, never a fork of a threaded parent.
    context = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=context) as pool:
        futures = {
            pool.submit(_track_one, source, output, model_toml, algorithm, params): (source, output)
            for source, output in zip(sources, outputs, strict=True)
        }
        for future in concurrent.futures.as_completed(futures):
            source, output = futures[future]
            try:
                yield future.result()
            except concurrent.futures.process.BrokenProcessPool:
                yield FileResult(source, output, error=f"{source}: the worker process died")


def _track_one(
    source: str, output: str, model_toml: str, algorithm: str, params: TrackerParams | None
) -> FileResult:
    from limbtrack.io import load_recording, save_estimate
    from limbtrack.tracking import missing_note, track

    start = time.perf_counter()
    result = FileResult(source, output)
    # Gaps are read as NaN only for a tracker that leaves them out; for any other they stay
    # an error naming the file, line and column.
    missing: Literal["error", "skip"] = (
        "skip" if params is not None and params.missing == "skip" else "error"
    )
    try:
        model = Model.from_toml(model_toml)
        # A worker's warnings would reach its own standard error in Python's two-line form;
        # they go back with the result instead, to be shown with the file's line.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            recording = load_recording(source, model, missing=missing)
        result.notes += [f"warning: {w.message}" for w in caught]
        note = missing_note(recording)
        if note:
            result.notes.append(note)
        estimate = track(model, recording, algorithm, params)
        save_estimate(output, estimate)
    except OSError as e:
        result.error = f"{e.filename}: {e.strerror}" if e.filename and e.strerror else str(e)
    except ValueError as e:
        # RecordingError names the file itself; the core's errors (a failed step) do not.
        message = str(e)
        result.error = message if message.startswith(source) else f"{source}: {message}"
    else:
        result.samples = len(recording)
        result.duration = float(recording.t[-1] - recording.t[0])
    result.seconds = time.perf_counter() - start
    return result
