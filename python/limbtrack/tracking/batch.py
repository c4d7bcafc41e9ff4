"""Tracking many recordings in parallel, one estimate file per recording.

Each recording is read, tracked and written in a worker process of its own, so a bad file
costs only its own result: :func:`track_files` yields one :class:`FileResult` per recording,
with the error message (file, line, column and reason, as :class:`RecordingError` gives them)
in place of the numbers when it failed. Processes rather than threads: the core releases the
interpreter lock while it tracks, but reading and writing CSV is Python work that holds it.
"""

from __future__ import annotations

import concurrent.futures
import fnmatch
import glob
import multiprocessing
import multiprocessing.queues
import os
import signal
import time
import warnings
from collections.abc import Callable, Generator, Iterator, Sequence
from dataclasses import dataclass, field

from limbtrack._core import Model
from limbtrack.io.streams import Terminated, file_identity
from limbtrack.tracking.params import TrackerParams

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


def expand_inputs(
    paths: Sequence[str],
    skip_suffix: str,
    model: Model | None = None,
    pattern: str | None = None,
    exclude: Sequence[str] = (),
    note: Callable[[str], None] | None = None,
) -> list[str]:
    """The recordings named by ``paths``: files as given, and for a folder the files that
    ``pattern`` matches in it (a glob, ``**`` for any depth of subfolders; default: its
    ``*.csv`` files, in any case), in name order, except those ending in ``skip_suffix``
    (estimates of an earlier run) and those an ``exclude`` glob matches (by their path in
    the folder). With a ``model``, a folder's file whose header is no recording of it (a
    truth, an estimate, another model's recording) is left out too, and ``note`` given a line
    naming it and why. A folder that leaves nothing to track is a ``ValueError``.

    A path that does not exist is kept, to be reported with the others' results.
    """
    files: list[str] = []
    for path in paths:
        if not os.path.isdir(path):
            files.append(path)
            continue
        if pattern is None:
            names = [name for name in os.listdir(path) if name.lower().endswith(".csv")]
        else:
            names = glob.glob(pattern, root_dir=path, recursive=True)
        matched = sorted(
            name for name in names
            if not name.endswith(skip_suffix) and os.path.isfile(os.path.join(path, name))
        )
        if not matched:
            raise ValueError(f"{path}: the folder has no .csv recordings" if pattern is None
                             else f"{path}: no file of the folder matches --glob {pattern!r}")
        kept = [name for name in matched if not any(fnmatch.fnmatch(name, p) for p in exclude)]
        found = []
        for name in kept:
            source = os.path.join(path, name)
            why = None if model is None else _not_a_recording(source, model)
            if why is None:
                found.append(source)
            elif note is not None:
                note(f"skipping {source}: {why}")
        if not found:
            left_out = [f"{len(matched) - len(kept)} left out by --exclude"] if exclude else []
            if model is not None:
                left_out.append(f"{len(kept)} not recordings of model {model.name!r}")
            raise ValueError(f"{path}: nothing left to track of the {len(matched)} files "
                             f"found: {', '.join(left_out)}")
        files.extend(found)
    return files


def _not_a_recording(path: str, model: Model) -> str | None:
    """Why, by its header, the file at ``path`` is no recording of ``model``; None when it
    may be one. A file whose header cannot be read is tracked, to fail with its reason."""
    from limbtrack.io.recording import fit_note, joints_of, table_columns

    try:
        columns = table_columns(path)
    except (OSError, ValueError):
        return None
    if not set(columns).isdisjoint(model.measurement_columns()):
        return None
    joints = joints_of(columns)
    if joints:
        return (f"its columns are the joint states of a truth or an estimate ({joints[0]}, "
                f"d{joints[0]}, ...), not readings")
    return f"it has no column of model {model.name!r}{fit_note(columns)}"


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
    claimed: dict[tuple[object, ...], str] = {}
    inputs = {file_identity(s) for s in sources}
    for source, output in zip(sources, outputs, strict=True):
        key = file_identity(output)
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
    strict: bool = False,
) -> Iterator[FileResult]:
    """Track each of ``sources`` into the matching ``outputs`` path, ``jobs`` files at a time
    (default: one per core), yielding each file's result as soon as it is done. ``strict``
    makes the input checks' findings (:mod:`limbtrack.tracking.checks`) errors of their file.

    A worker process that dies (killed by the out-of-memory killer, say) takes down the
    pool, and with it the files every worker held at the time (and any result on its way
    back). Those are tracked again,
    each in a worker of its own, so that a file that kills its worker again fails alone;
    the files not yet started go on in a fresh pool.
    """
    if len(sources) != len(outputs):
        raise ValueError(f"{len(sources)} recordings but {len(outputs)} output paths")
    if jobs is not None and jobs < 1:
        raise ValueError(f"jobs must be at least 1, not {jobs}")
    workers = max(1, min(jobs or os.cpu_count() or 1, len(sources)))
    tasks = list(zip(sources, outputs, strict=True))
    # Model objects do not cross to a spawned worker cheaply; the TOML text is the model, whole.
    settings = (model.to_toml(), algorithm, params, strict)
    held: list[int] = []
    waiting = list(range(len(tasks)))
    while waiting:
        lost, still = yield from _pool_round(tasks, waiting, workers, settings)
        if not lost and len(still) == len(waiting):
            # Workers that die before taking any file would do so again.
            for i in still:
                yield FileResult(*tasks[i], error=f"{tasks[i][0]}: {_DIED} before starting")
            return
        held += lost
        waiting = still
    for i in held:
        lost, still = yield from _pool_round(tasks, [i], 1, settings, note=_RETRIED)
        if lost or still:
            yield FileResult(*tasks[i], error=f"{tasks[i][0]}: {_DIED} while tracking it, "
                             "twice (killed, e.g. by the out-of-memory killer?)")


_DIED = "the worker process died"
_RETRIED = (
    "warning: a worker process died while this file was being tracked (by it or beside it); "
    "it was tracked again on its own"
)


def _pool_round(
    tasks: list[tuple[str, str]],
    indices: list[int],
    workers: int,
    settings: tuple[str, str, TrackerParams | None, bool],
    note: str | None = None,
) -> Generator[FileResult, None, tuple[list[int], list[int]]]:
    """Yield the result of each of ``tasks[indices]`` as it finishes, in one pool; returns,
    when a worker died, the tasks started and not finished and those not started."""
    # spawn: the same fresh workers on every platform, never a fork of a threaded parent.
    context = multiprocessing.get_context("spawn")
    started = context.SimpleQueue()
    before = set(multiprocessing.active_children())
    pool = concurrent.futures.ProcessPoolExecutor(
        min(workers, len(indices)), mp_context=context, initializer=_start_worker,
        initargs=(started,),
    )
    unfinished = set(indices)
    try:
        model_toml, algorithm, params, strict = settings
        futures = {
            pool.submit(_track_one, i, *tasks[i], model_toml, algorithm, params, strict): i
            for i in indices
        }
        for future in concurrent.futures.as_completed(futures):
            i = futures[future]
            try:
                result = future.result()
            except concurrent.futures.process.BrokenProcessPool:
                break
            except Exception as e:
                # What the worker could not even report (a result that does not pickle).
                result = FileResult(*tasks[i], error=f"{tasks[i][0]}: {type(e).__name__}: {e}")
            unfinished.discard(i)
            if note:
                result.notes.insert(0, note)
            yield result
    except BaseException:
        # Ctrl-C reaches the workers by itself; SIGTERM or SIGHUP sent to this process alone
        # is passed on, so that each worker removes its unfinished output and exits; and a
        # caller that stops iterating stops the work too.
        for child in set(multiprocessing.active_children()) - before:
            child.terminate()
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    taken = set()
    while not started.empty():
        taken.add(started.get())
    lost = [i for i in indices if i in unfinished and i in taken]
    return lost, [i for i in indices if i in unfinished and i not in taken]


#: The signals that end a worker as Ctrl-C does (SIGHUP is not on every platform).
_STOPS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))

#: In a worker, where it says which task it has started.
_started: multiprocessing.queues.SimpleQueue | None = None  # type: ignore[type-arg]


def _start_worker(started: multiprocessing.queues.SimpleQueue) -> None:  # type: ignore[type-arg]
    global _started
    _started = started
    # SIGTERM and SIGHUP end a worker as Ctrl-C does: its unfinished output removed.
    for signum in _STOPS:
        signal.signal(signum, _raise_terminated)


#: In a worker, whether it is tracking a file now.
_tracking = False


def _raise_terminated(signum: int, frame: object) -> None:
    if not _tracking:
        # Between files there is no output to remove, and an orderly exit would wait for the
        # result queue's feeder thread, which blocks for ever on the queue's lock where a
        # killed sibling held it (the pool's SIGTERM after that kill would never end it).
        os._exit(128 + signum)
    # Once one worker has exited, the pool sends SIGTERM again to those left; a second
    # Terminated raised while this one unwinds would skip the removal of the unfinished output.
    for again in _STOPS:
        signal.signal(again, signal.SIG_IGN)
    raise Terminated(signum)


def _track_one(
    index: int, source: str, output: str, model_toml: str, algorithm: str,
    params: TrackerParams | None, strict: bool,
) -> FileResult:
    global _tracking
    try:
        _tracking = True
        if _started is not None:
            _started.put(index)
        return _track_file(source, output, model_toml, algorithm, params, strict)
    except (KeyboardInterrupt, Terminated) as e:
        # The output's temporary file went while unwinding. The pool's worker loop would
        # take the next file after any exception; a stopped worker must stop.
        os._exit(128 + (e.signum if isinstance(e, Terminated) else signal.SIGINT))
    finally:
        _tracking = False


def _track_file(
    source: str, output: str, model_toml: str, algorithm: str, params: TrackerParams | None,
    strict: bool,
) -> FileResult:
    from limbtrack.tracking.pipeline import track_file

    start = time.perf_counter()
    result = FileResult(source, output)
    try:
        model = Model.from_toml(model_toml)
        # A worker's warnings would reach its own standard error in Python's two-line form;
        # they go back with the result instead, to be shown with the file's line.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")

            def note(line: str) -> None:
                result.notes.extend(f"warning: {w.message}" for w in caught)
                caught.clear()
                result.notes.append(line)

            result.samples, result.duration = track_file(
                model, source, output, algorithm, params, strict=strict, notes=note
            )
        result.notes += [f"warning: {w.message}" for w in caught]
    except OSError as e:
        result.error = f"{e.filename}: {e.strerror}" if e.filename and e.strerror else str(e)
    except ValueError as e:
        # RecordingError names the file itself; the core's errors (a failed step) do not.
        message = str(e)
        result.error = message if message.startswith(source) else f"{source}: {message}"
    except Exception as e:
        # A bug, not the file's fault; still only this file's result.
        result.error = f"{source}: internal error: {type(e).__name__}: {e}"
    result.seconds = time.perf_counter() - start
    return result
