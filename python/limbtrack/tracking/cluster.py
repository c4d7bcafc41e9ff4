"""The batch of :mod:`limbtrack.tracking.batch` on a Dask distributed cluster
(``pip install 'limbtrack[cluster]'``).

Each recording is one task, which reads, tracks and writes it in a worker just as a local
batch's worker process does, so the estimates are the same files, and a file that fails is
that file's result only. The workers open the recordings and write the estimates by their
absolute paths: the files must be where the workers see them under the same names (a shared
file system), and limbtrack must be installed on the workers.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from typing import Any

from limbtrack._core import Model
from limbtrack.tracking.batch import FileResult, _track_file
from limbtrack.tracking.params import TrackerParams

__all__ = ["track_files_on_cluster"]


def _distributed():  # type: ignore[no-untyped-def]
    try:
        import distributed
    except ImportError:
        raise ValueError("--scheduler runs the batch on a Dask cluster, which needs "
                         "dask.distributed: pip install 'limbtrack[cluster]'") from None
    return distributed


def track_files_on_cluster(
    sources: Sequence[str],
    outputs: Sequence[str],
    model: Model,
    algorithm: str = "s2s1s2",
    params: TrackerParams | None = None,
    scheduler: Any = None,
    strict: bool = False,
) -> Iterator[FileResult]:
    """Track each of ``sources`` into the matching ``outputs`` path on a Dask cluster,
    yielding each file's :class:`~limbtrack.tracking.batch.FileResult` as soon as it is done, as
    :func:`limbtrack.tracking.batch.track_files` does.

    ``scheduler`` is the scheduler's address (``"tcp://10.0.0.5:8786"``) or a
    ``distributed.Client`` to use. A task the cluster gives up on (its worker died as often
    as the cluster allows) is reported as that file's error.
    """
    if len(sources) != len(outputs):
        raise ValueError(f"{len(sources)} recordings but {len(outputs)} output paths")
    distributed = _distributed()
    if isinstance(scheduler, distributed.Client):
        client, own = scheduler, False
    else:
        try:
            client, own = distributed.Client(scheduler), True
        except OSError as e:
            raise ConnectionError(f"--scheduler {scheduler}: {e}") from None
    try:
        # The workers' working folders are not ours; messages still name the files as given.
        tasks = {}
        for source, output in zip(sources, outputs, strict=True):
            far = (os.path.abspath(source), os.path.abspath(output))
            future = client.submit(_track_file, *far, model.to_toml(), algorithm, params, strict,
                                   pure=False)
            tasks[future] = (source, output, *far)
        for future in distributed.as_completed(tasks):
            source, output, far_source, far_output = tasks[future]
            try:
                result = future.result()
            except Exception as e:
                # What the task itself could not report: a worker that died every time.
                result = FileResult(source, output, error=f"{source}: {type(e).__name__}: {e}")
            else:
                result = _as_given(result, source, output, far_source, far_output)
            yield result
    finally:
        if own:
            client.close()


def _as_given(result: FileResult, source: str, output: str, far_source: str,
              far_output: str) -> FileResult:
    def given(text: str) -> str:
        return text.replace(far_output, output).replace(far_source, source)

    result.source, result.output = source, output
    if result.error is not None:
        result.error = given(result.error)
    result.notes = [given(note) for note in result.notes]
    return result
