"""Running a tracker over a recording."""

from __future__ import annotations

import collections
import contextlib
import dataclasses
import itertools
import math
import os
import queue
import re
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any, Literal

import numpy as np

from limbtrack._core import (
    MAX_START_SAMPLES,
    Model,
    Tracker,
    TrackingError,
    estimate_jerk_density,
)
from limbtrack.body.model import default_algorithm, warn_unobserved
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.recording import BASE_COLUMNS, Estimate, Recording
from limbtrack.io.streams import write_behind
from limbtrack.tracking.checks import (
    Finding,
    InputWarning,
    ReadingChecks,
    check_readings,
    leave_out,
)
from limbtrack.tracking.params import TrackerParams
from limbtrack.tracking.repeats import Repeats

__all__ = ["Estimate", "ReacquisitionWarning", "Tracker", "track", "track_arrays", "track_file"]

#: Samples handed to the core per call: large enough that the call overhead vanishes, small
#: enough that a progress bar moves a few times a second.
CHUNK_SIZE = 2000


def track(
    model: Model,
    recording: Recording,
    algorithm: str | None = None,
    params: TrackerParams | Mapping[str, Any] | None = None,
    progress: bool = False,
    chunk_size: int = CHUNK_SIZE,
    check: bool = True,
    strict: bool = False,
    notes: Callable[[str], None] | None = None,
) -> Estimate:
    """Estimate the joint state at every sample of ``recording``.

    ``params`` is a :class:`TrackerParams` or the equivalent dictionary. With ``progress``
    a progress bar is drawn on standard error, when that is a terminal. The result has one
    row per sample with the state's mean and marginal standard deviation: the causal
    filter's, or with ``params.smooth`` the whole recording's smoother's, or with
    ``params.lag`` the fixed-lag smoother's (each row from the readings up to that long
    after its sample). Without an ``algorithm``, the model's default
    (:func:`limbtrack.body.model.default_algorithm`): ``"s2s1"`` on a tree, ``"s2s1s2"`` on a
    chain.

    Before tracking, each channel is checked once (``check``; :mod:`limbtrack.tracking.checks`): a
    channel that cannot be physical (all zeros, a norm far from gravity or the field, stuck,
    clipped) is left out where it is implausible, with an :class:`InputWarning` naming it,
    or, with ``strict``, is a :class:`~limbtrack.io.formats.table.RecordingError`. A sample the
    tracker cannot process is a ``RecordingError`` naming the recording's line.

    With ``params.em_iterations``, the recording is first smoothed that many times to
    estimate each joint's jerk density (:func:`estimate_process_noise`), and the estimate is
    smoothed with the densities found; ``notes`` is given a line saying them.
    """
    _check_types(model, recording, params)
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be at least 1, not {chunk_size}")
    warn_unobserved(model)
    if isinstance(params, Mapping):
        params = TrackerParams.from_dict(params)
    if params is not None:
        params.check_model(model)
    wanted = list(model.measurement_columns())
    if recording.columns != wanted:
        recording = recording.select(wanted)
    if check:
        recording, params = _checked(model, recording, params, strict)
    # An empty recording's estimate is empty with the rounds as without them.
    if params is not None and params.em_iterations and len(recording):
        found = estimate_process_noise(model, recording, algorithm, params, chunk_size,
                                       progress)
        params = dataclasses.replace(params, process_noise=found, em_iterations=None)
        if notes is not None:
            names = model.joint_names
            notes("jerk densities estimated from the smoothed recording (rad^2/s^5): "
                  + ", ".join(f"{name} {psd:.3g}" for name, psd in zip(names, found, strict=True)))
    tracker = _tracker(model, algorithm, params)
    columns = _state_columns(model, tracker)
    n = len(recording)
    mean = np.empty((n, len(columns)))
    std = np.empty((n, len(columns)))
    done = 0
    chunks = (_rows(recording, a, b) for a, b in _chunks(recording.t, chunk_size, params))
    with _progress_bar(n, progress) as bar:
        for _, m, s in _estimates(model, tracker, chunks, params, bar, _warn_reacquired):
            if done == 0 and len(m) == n:
                # The whole estimate at once (a smoother's finish): taken as it is, not copied
                # (an hour's is 80 MB), and the arrays above were never written, so never
                # took memory.
                mean, std = m, s
            else:
                mean[done : done + len(m)] = m
                std[done : done + len(m)] = s
            done += len(m)
    joints = len(model.state_columns())
    base = (mean[:, joints:], std[:, joints:]) if tracker.free_base else (None, None)
    return Estimate(recording.t.copy(), mean[:, :joints], std[:, :joints], columns[:joints],
                    recording.source, *base)


def estimate_process_noise(
    model: Model,
    recording: Recording,
    algorithm: str | None,
    params: TrackerParams,
    chunk_size: int = CHUNK_SIZE,
    progress: bool = False,
) -> list[float]:
    """Each joint's white-jerk density (rad^2/s^5) after ``params.em_iterations`` rounds of
    expectation maximization over the whole recording's smoothed trajectory
    (``docs/estimators.md``, "Estimating the jerk density"); the recording is taken as it is
    (no checks). Each round smooths the recording with the current densities, ``params``'s
    at first, and the core gives those its smoothed trajectory makes most likely (the
    M-step). The plain M-step converges slowly where the readings say little of a joint's
    jerk, so the densities move by secant steps on the M-step's change in log density, a
    tenfold change at most per round; a joint whose change did not shrink takes the M-step's
    change instead. A recording whose smoothing fails raises as :func:`track` would; an
    empty one leaves the densities as given. More than :data:`MANY_ROUNDS` rounds are
    warned of: each costs a smoothing."""
    rounds = params.em_iterations or 0
    if rounds > MANY_ROUNDS:
        warnings.warn(f"em_iterations={rounds} (--em-iterations): each round smooths the whole "
                      f"recording once, {rounds + 1} smoothings in all; docs/results.md measured "
                      "5 rounds", stacklevel=3)
    params = dataclasses.replace(params, smooth=True, em_iterations=None)
    bar = _progress_bar(rounds * len(recording), progress, desc="estimating the jerk")

    def round_done(done: int) -> None:
        bar.update(len(recording))
        if done < rounds:
            bar.set_description(f"estimating the jerk, round {done + 1} of {rounds}")

    if rounds:
        bar.set_description(f"estimating the jerk, round 1 of {rounds}")
    # The core (tracker::estimate_jerk_density) hands the recording over in one call, which
    # gives what the chunks of track() give, their first holding the start's window: so
    # chunk_size changes nothing here.
    try:
        return estimate_jerk_density(model, algorithm or default_algorithm(model),
                                     params.to_dict(), recording.t, recording.z, rounds,
                                     round_done)
    except TrackingError as e:
        # A sample the forward pass refused names its line, as track() names it; a failed
        # backward pass, after every sample, has no line to name.
        if e.sample < len(recording):
            raise _at_sample(model, recording, 0, e) from None
        raise
    finally:
        bar.close()


#: Rounds of :func:`estimate_process_noise` beyond which it warns of their cost.
MANY_ROUNDS = 100


def track_file(
    model: Model,
    source: str | os.PathLike[str],
    output: str | os.PathLike[str],
    algorithm: str | None = None,
    params: TrackerParams | Mapping[str, Any] | None = None,
    progress: bool = False,
    chunk_size: int = CHUNK_SIZE,
    strict: bool = False,
    notes: Callable[[str], None] | None = None,
) -> tuple[int, float]:
    """:func:`track` from the recording file ``source`` into the estimate file ``output``
    (CSV or Parquet, by the extension), a chunk of samples at a time, so that memory does not
    grow with the recording's length; returns the number of samples and their duration, s.

    The file is read once for two passes at the same time: one for the checks of
    :func:`load_recording` and of :func:`track` (``check``), which keep a few numbers per
    channel; the other, on a thread of its own, for tracking the blocks as the first reads them,
    each chunk's estimate written as it comes by one more thread. The tracking pass assumes the
    checks will find nothing; its output is kept once they have. A channel the checks find
    implausible costs the tracking pass again without it (and, for a norm far off, one more pass
    for its median: the channel's norms, 8 bytes a sample, are kept for it). The errors,
    warnings and the estimate are those of :func:`load_recording`, :func:`track` and
    :func:`save_estimate` (the same bytes in CSV); ``params.missing`` says how the file is read
    (an empty cell is a gap only with ``"skip"``), and ``notes`` is given the line
    :func:`missing_note` says, if any. On an error nothing is written to ``output``. A smoother
    over the whole recording (``params.smooth``) keeps the recording in memory: it is tracked
    with :func:`track` instead (its own memory bounded by ``params.smooth_memory``), as are
    standard input and output and OpenSim's files (:func:`limbtrack.io.recording.writes_rows`).
    """
    from limbtrack.io.recording import estimate_writer, recording_blocks, writes_rows

    if isinstance(params, Mapping):
        params = TrackerParams.from_dict(params)
    if params is not None:
        params.check_model(model)
    missing: Literal["error", "skip"] = (
        "skip" if params is not None and params.missing == "skip" else "error"
    )
    # Standard input is read once: the checks' pass would leave nothing to track.
    from_file = isinstance(source, (str, os.PathLike)) and source != "-"
    if (params is not None and params.smooth) or not (from_file and writes_rows(output)):
        from limbtrack.io.recording import load_recording, save_estimate

        recording = load_recording(source, model, missing=missing)
        note = missing_note(recording)
        if note and notes is not None:
            notes(note)
        estimate = track(model, recording, algorithm, params, progress, chunk_size,
                         strict=strict, notes=notes)
        del recording
        save_estimate(output, estimate, model=model)
        return len(estimate), float(estimate.t[-1] - estimate.t[0])

    def again() -> Iterator[Recording]:
        return recording_blocks(source, model, missing, warn=False)

    warn_unobserved(model)
    window = _init_window(params)
    # The tracking pass starts with the checks' pass, on a thread of its own, as if the checks
    # will find nothing (they nearly always do): what it writes is kept only if they do not.
    with _Ahead(model, algorithm, params, window, chunk_size, output, progress) as ahead:
        checks = ReadingChecks(model)
        gaps = dict.fromkeys(
            dict.fromkeys(c.rsplit("_", 1)[0] for c in model.measurement_columns()), 0
        )
        start = stop = 0.0
        name = os.fspath(source)
        for block in recording_blocks(source, model, missing, length=ahead.expect):
            ahead.feed(block)
            if not checks.samples:
                start = float(block.t[0])
                name = block.source or name
            checks.add(block)
            for channel, count in block.missing_counts().items():
                gaps[channel] += count
            stop = float(block.t[-1])
        ahead.feed(None)
        n = checks.samples
        note = _missing_line(name, {c: k for c, k in gaps.items() if k}, n)
        if note and notes is not None:
            notes(note)
        findings = checks.findings(again)
        if not findings:
            ahead.keep(n)
            return n, stop - start
    # What the checks leave out changes the tracking: it is done again, without it.
    params = _settle(findings, name, params, strict)
    tracker = _tracker(model, algorithm, params)
    chunks = (leave_out(chunk, findings) for chunk in _first_chunks(again(), window, chunk_size))
    with estimate_writer(output, _state_columns(model, tracker)) as write, \
            _progress_bar(n, progress) as bar:
        for t, m, s in _estimates(model, tracker, chunks, params, bar, _warn_reacquired):
            write(t, m, s)
    return n, stop - start


class _Discarded(Exception):
    """Ends a tracking pass whose output is not wanted (its temporary file is removed)."""


class _Ahead:
    """The tracking pass of :func:`track_file` on a thread it starts and owns, over the blocks
    the caller's checks' pass reads and hands it (:meth:`feed`), its estimate written by one
    more thread (:func:`limbtrack.io.streams.write_behind`): on a machine with a core to spare,
    the checks, the reading and the writing then cost little beyond the tracking itself. Its
    output replaces ``output`` only after :meth:`keep`; :meth:`cancel` is the one way to discard
    it, which leaving the context without :meth:`keep` (findings, an error, a signal) does. Its
    re-acquisition warnings are held until it is kept, so that they come after the checks'
    warnings, as they would one pass after the other; its error is raised by :meth:`keep`,
    after any error of the checks' pass."""

    #: Blocks read and not yet tracked, at most: the memory the feed may hold.
    DEPTH = 4

    def __init__(
        self, model: Model, algorithm: str | None, params: TrackerParams | None,
        window: float, chunk_size: int, output: str | os.PathLike[str], progress: bool,
    ) -> None:
        self._args = (model, algorithm, params, window, chunk_size)
        self._output = (model, output, progress)
        self._blocks: collections.deque[Recording | None] = collections.deque()
        self._notes: queue.SimpleQueue[str] = queue.SimpleQueue()
        self._decided = threading.Event()
        self._finished = threading.Event()
        self._kept = False
        self._error: BaseException | None = None
        self._bar: Any = None
        self._thread = threading.Thread(target=self._track, args=self._args,
                                        name="limbtrack-track")

    def __enter__(self) -> _Ahead:
        from limbtrack.io.recording import estimate_writer

        # The writer and the progress bar are made here, on the caller's thread, so that the
        # pass's thread imports nothing: a signal that cuts short an import on this thread can
        # leave that module's lock held, and the pass would wait on it for ever.
        model, output, progress = self._output
        model, algorithm, params, *_ = self._args
        self._stack = contextlib.ExitStack()
        try:
            self._write_rows = self._stack.enter_context(
                estimate_writer(output, _state_columns(model, _tracker(model, algorithm, params)))
            )
            self._bar = self._stack.enter_context(_progress_bar(None, progress))
            self._thread.start()
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, error: type[BaseException] | None, *exc: object) -> None:
        if error is not None or not self._kept:
            self.cancel()
        # A second signal (a batch's pool ends its other workers so once one has stopped)
        # must not cut this wait short: the pass would leave its temporary file behind. So
        # the wait polls a flag the pass sets last: a thread's join that a signal interrupts
        # returns at once the next time (Python 3.11), and one in a lock can leave it held.
        again: BaseException | None = None
        while not self._finished.is_set():
            try:
                time.sleep(0.005)
            except BaseException as e:
                again = again or e
        if again is not None and error is None:
            raise again

    def cancel(self) -> None:
        """Discards the pass's output, even once kept: the pass stops at its next chunk, or
        after its last write, and removes its file."""
        self._kept = False
        if self._bar is not None:
            # The pass is done again without what the checks found, under a bar of its own.
            self._bar.leave = False
        self._decided.set()

    def _cancelled(self) -> bool:
        return self._decided.is_set() and not self._kept

    def feed(self, block: Recording | None) -> None:
        """Hands the pass the next block read (``None`` after the last); dropped once the
        pass has ended (an error of its own, to be raised by :meth:`keep`)."""
        # A deque and short sleeps, not a queue: a signal that interrupts a wait on a queue's
        # lock can leave the lock held (Python 3.11), and the pass would wait on it for ever.
        while len(self._blocks) >= self.DEPTH and not self._finished.is_set():
            time.sleep(0.002)
        if not self._finished.is_set():
            self._blocks.append(block)

    def _fed(self) -> Iterator[Recording]:
        """The blocks :meth:`feed` hands over, until the last or until the pass is
        cancelled (the caller's pass has failed)."""
        while True:
            if not self._blocks:
                if self._cancelled():
                    raise _Discarded
                time.sleep(0.002)
                continue
            block = self._blocks.popleft()
            if block is None:
                return
            yield block

    def expect(self, n: int) -> None:
        """Gives the bar the number of samples, before the pass has any: a percentage and the
        time left from the start."""
        if self._bar is not None:
            self._bar.total = n
            self._bar.refresh()

    def keep(self, n: int) -> None:
        """Lets the pass's output replace the target once complete; waits for it."""
        self._kept = True
        self._decided.set()
        self.expect(n)
        while True:
            try:
                _warn_reacquired(self._notes.get(timeout=0.05))
            except queue.Empty:
                if self._finished.is_set():
                    break
        while not self._notes.empty():
            _warn_reacquired(self._notes.get())
        if self._error is not None:
            raise self._error

    def _track(
        self, model: Model, algorithm: str | None, params: TrackerParams | None,
        window: float, chunk_size: int,
    ) -> None:
        try:
            with self._stack:
                self._write(model, algorithm, params, window, chunk_size)
        except _Discarded:
            pass
        except BaseException as e:
            self._error = e
        finally:
            self._finished.set()

    def _write(
        self, model: Model, algorithm: str | None, params: TrackerParams | None,
        window: float, chunk_size: int,
    ) -> None:
        tracker = _tracker(model, algorithm, params)
        chunks = _first_chunks(self._fed(), window, chunk_size)
        with write_behind(self._write_rows) as write_later:
            for t, m, s in _estimates(model, tracker, chunks, params, self._bar,
                                      self._notes.put):
                if self._cancelled():
                    raise _Discarded
                write_later(t, m, s)
        # Decided only now that everything is written: a signal while the last writes go on
        # still discards them.
        self._decided.wait()
        if not self._kept:
            raise _Discarded


def _tracker(model: Model, algorithm: str | None, params: TrackerParams | None) -> Tracker:
    params_dict = params.to_dict() if params is not None else None
    return Tracker(model, algorithm or default_algorithm(model), params_dict)


def _state_columns(model: Model, tracker: Tracker) -> list[str]:
    """The state columns of ``tracker``'s estimates: the model's, then a free base's."""
    return [*model.state_columns(), *(BASE_COLUMNS if tracker.free_base else ())]


def _with_base(parts: tuple[np.ndarray, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The means and standard deviations of ``run(..., base=True)`` or ``finish(base=True)``,
    each row a free base's columns after the joints'; on a fixed base, the joints' alone."""
    mean, std, base_mean, base_std = parts
    if not base_mean.shape[1]:
        return mean, std
    return np.hstack([mean, base_mean]), np.hstack([std, base_std])


def _estimates(
    model: Model, tracker: Tracker, chunks: Iterable[Recording], params: TrackerParams | None,
    bar: Any, notice: Callable[[str], None],
) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """The estimate's rows as ``tracker`` gives them over the ``chunks`` of a recording, in
    order: their times, means and standard deviations; ``notice`` is given the
    re-acquisitions' lines (:class:`~limbtrack.tracking.repeats.Repeats`: the first few, then their
    count) and, where nearly every step re-fits, their likely cause. A smoothing tracker
    gives the rows that are final, the rest at its finish."""
    waiting: list[np.ndarray] = []
    first = 0
    notes = Repeats(notice)
    kind = ""
    source: str | None = None
    start = stop = 0.0
    for chunk in chunks:
        try:
            m, s = _with_base(tracker.run(chunk.t, chunk.z, base=True))
        except TrackingError as e:
            notes.close()
            raise _at_sample(model, chunk, first, e) from None
        waiting.append(chunk.t)
        source = chunk.source
        if len(m):
            yield _take(waiting, len(m)), m, s
        kind = f"{chunk.source or '<recording>'}: posture re-fitted"
        for where, note in reacquisition_notes(tracker, chunk.source):
            notes(kind, note, where)
        bar.update(len(chunk))
        if len(chunk):
            if not first:
                start = float(chunk.t[0])
            stop = float(chunk.t[-1])
        first += len(chunk)
    notes.close()
    cause = _refit_cause(model, tracker, params, kind, notes.count(kind), first, stop - start)
    if cause is not None:
        notice(cause)
    refused = left_out_note(tracker, source, first)
    if refused is not None:
        notice(refused)
    if params is not None and params.smoothing:
        m, s = _with_base(tracker.finish(base=True))
        if len(m):
            yield _take(waiting, len(m)), m, s


def _take(waiting: list[np.ndarray], count: int) -> np.ndarray:
    """The first ``count`` of the times in ``waiting``, which keeps the rest."""
    t = waiting[0] if len(waiting) == 1 else np.concatenate(waiting)
    waiting[:] = [t[count:]] if count < len(t) else []
    return t[:count]


def _rows(recording: Recording, start: int, stop: int) -> Recording:
    """Samples ``start`` to ``stop`` of ``recording``, without a copy."""
    lines = None if recording.lines is None else recording.lines[start:stop]
    return Recording(recording.t[start:stop], recording.z[start:stop], recording.columns,
                     recording.source, lines)


def _cut(blocks: Iterable[Recording], sizes: Iterable[int]) -> Iterator[Recording]:
    """The samples of successive ``blocks`` cut into chunks of ``sizes`` instead, and what is
    left after the last size that was filled."""
    pending: list[Recording] = []
    rows = 0
    sizes = iter(sizes)
    size = next(sizes, None)
    for block in blocks:
        pending.append(block)
        rows += len(block)
        while size is not None and rows >= size:
            joined = pending[0] if len(pending) == 1 else _joined(pending)
            yield _rows(joined, 0, size)
            pending = [_rows(joined, size, len(joined))] if len(joined) > size else []
            rows -= size
            size = next(sizes, None)
    if rows:
        yield pending[0] if len(pending) == 1 else _joined(pending)


def _first_chunks(
    blocks: Iterable[Recording], window: float, chunk_size: int
) -> Iterator[Recording]:
    """The samples of successive ``blocks`` in the chunks :func:`_bounds` gives, without the
    number of samples: the first chunk's size is known once a sample past the
    initialization ``window`` has come."""
    blocks = iter(blocks)
    head: list[Recording] = []
    held = 0
    for block in blocks:
        head.append(block)
        held += len(block)
        if (len(block) and block.t[-1] > head[0].t[0] + window) or held > MAX_START_SAMPLES:
            break
    if not head:
        return
    t = np.concatenate([b.t for b in head])
    first = _start_rows(t, window)
    sizes = itertools.chain([max(first, chunk_size)], itertools.repeat(chunk_size))
    yield from _cut(itertools.chain(head, blocks), sizes)


def _warn_reacquired(note: str) -> None:
    warnings.warn(note, ReacquisitionWarning, stacklevel=4)


def _joined(parts: list[Recording]) -> Recording:
    lines = None if parts[0].lines is None else np.concatenate([p.lines for p in parts])
    return Recording(np.concatenate([p.t for p in parts]), np.concatenate([p.z for p in parts]),
                     parts[0].columns, parts[0].source, lines)


def track_arrays(
    model: Model,
    t: Any,
    z: Any,
    algorithm: str = "s2s1s2",
    params: TrackerParams | Mapping[str, Any] | None = None,
    columns: Sequence[str] | None = None,
    strict: bool = False,
) -> dict[str, np.ndarray]:
    """:func:`track` for arrays: the loop body of a cohort on Dask, Ray or Spark.

    ``t`` holds the sample times [s], shape (N,); ``z`` the readings, shape (N, m), one
    column per name of ``columns`` (default: ``model.measurement_columns()``; NaN is a gap
    where ``params`` has ``missing="skip"``). Returns the estimate as an estimate file's
    columns, name -> array of shape (N,): ``t``, the state columns, then ``<column>_std``,
    ready for ``pandas.DataFrame(...)``; a free base's state columns come after the joints',
    as in the file. Everything in and out pickles (a :class:`Model` through its TOML text),
    so the call can run in any worker; the numbers are those :func:`track` gives for the same
    recording.
    """
    names = list(model.measurement_columns()) if columns is None else list(columns)
    estimate = track(model, Recording(t, z, names, "<arrays>"), algorithm, params,
                     strict=strict)
    state = estimate.state_columns
    labels = [*state, *(c + "_std" for c in state)]
    values = (block[:, j] for block in estimate.state_blocks() for j in range(block.shape[1]))
    return {"t": estimate.t,
            **{label: np.ascontiguousarray(v) for label, v in zip(labels, values, strict=True)}}


def _check_types(model: object, recording: object, params: object) -> None:
    if not isinstance(model, Model):
        hint = f" (limbtrack.load_model({model!r}) gives it)" if isinstance(model, str) else ""
        raise TypeError(f"track: parameter 'model' must be a Model{hint}, not "
                        f"{type(model).__name__}")
    if not isinstance(recording, Recording):
        hint = (" (limbtrack.load_recording(path, model) reads one)"
                if isinstance(recording, str) else "")
        raise TypeError(f"track: parameter 'recording' must be a Recording{hint}, not "
                        f"{type(recording).__name__}")
    if params is not None and not isinstance(params, (TrackerParams, Mapping)):
        raise TypeError(f"track: parameter 'params' must be a TrackerParams or a dict, not "
                        f"{type(params).__name__}")


def _checked(
    model: Model, recording: Recording, params: TrackerParams | None, strict: bool
) -> tuple[Recording, TrackerParams | None]:
    """The recording with its implausible readings left out, and the settings that leave
    out what is NaN; or, with ``strict``, an error for the first finding."""
    findings = check_readings(model, recording)
    if not findings:
        return recording, params
    params = _settle(findings, recording.source or "<recording>", params, strict)
    return leave_out(recording, findings), params


def _settle(
    findings: list[Finding], source: str, params: TrackerParams | None, strict: bool
) -> TrackerParams:
    """With ``strict``, the error for the findings; else a warning for each, and the
    settings that leave out what is NaN, as the findings' readings are left out."""
    if strict:
        raise RecordingError(
            source, "; ".join(f"{f.channel} {f.problem}" for f in findings),
            fix="check the sensors and their units, or leave the channel out (--ignore); "
            "without --strict (strict=False) such readings are left out with a warning",
        )
    for finding in findings:
        warnings.warn(InputWarning(f"{source}: {finding.message}"), stacklevel=4)
    # A recording read with missing="error" has no NaN of its own: only these are skipped.
    return dataclasses.replace(params or TrackerParams(), missing="skip")


#: How the core names a sample in its messages; the recording's line replaces it.
_CORE_SAMPLE = re.compile(r"^sample \d+: | at sample \d+")
#: A reading this many times its channel's scale (1 rad/s, gravity, the field) is named as
#: the likely cause of a sample the tracker could not process.
_SUSPECT = 100.0


def _at_sample(
    model: Model, chunk: Recording, first: int, error: TrackingError
) -> RecordingError:
    """The core's refusal of a sample of ``chunk`` (the recording's samples from ``first``
    on), as an error naming the recording's line and the channel whose reading stands out
    there, if one does."""
    from limbtrack.body.spec import model_spec

    index = int(error.sample)
    row = index - first
    spec = model_spec(model)
    scale = {"gyr": 1.0, "acc": float(np.linalg.norm(spec["gravity"])),
             "mag": float(np.linalg.norm(spec["field"]))}
    z = chunk.z[row]
    ratios = {
        name[:-2]: float(np.linalg.norm(z[k : k + 3])) / scale[name.split("_")[-2]]
        for k, name in enumerate(chunk.columns) if name.endswith("_x")
    }
    line = int(chunk.lines[row]) if chunk.lines is not None else None
    problem = _CORE_SAMPLE.sub("", str(error))
    if line is None:
        problem += f" (sample {index}, 0-based)"
    channel = max(ratios, key=lambda c: ratios[c]) if ratios else None
    if channel is not None and ratios[channel] > _SUSPECT:
        problem += (f"; there {channel} reads {ratios[channel]:.3g} times its usual scale, "
                    "beyond any physical reading: check that cell")
    return RecordingError(chunk.source or "<recording>", problem, line=line)


class ReacquisitionWarning(UserWarning):
    """The tracker re-fitted joints that a pause or a dropout had left less certain than a
    fresh start: the estimate before and after are not joined by the motion model."""


def reacquisition_notes(tracker: Tracker, source: str | None) -> list[tuple[str, str]]:
    """Each re-acquisition since the last call: where it is, the recording's line (the header
    is line 1) and time, and its line."""
    source = source or "<recording>"
    return [
        (f"line {index + 2} (t = {t:.3f} s)",
         f"{source}: line {index + 2} (t = {t:.3f} s, {gap:.3f} s after the previous sample): "
         f"{', '.join(joints)} less certain than a fresh start; posture re-fitted there")
        for index, t, gap, joints in tracker.take_reacquisitions()
    ]


#: Share of a recording's steps whose re-fits say the motion model carries no joint over any
#: step, rather than that something happened at some of them.
_EVERY_STEP = 0.9
#: A fresh start's spread of a joint angle, rad: ``init_std`` q by default
#: (docs/estimators.md).
_START_STD = 0.1


def _refit_cause(
    model: Model, tracker: Tracker, params: TrackerParams | None, kind: str, refits: int,
    samples: int, duration: float,
) -> str | None:
    """Where nearly every step of a recording re-fitted the posture, the line that says why
    it likely did: the jerk alone spreading an angle more over one step than a fresh start's
    spread, by a raised process noise or by samples far apart; else readings that leave a
    joint unseen."""
    steps = samples - 1
    if steps < 1 or refits < _EVERY_STEP * steps:
        return None
    step = duration / steps
    density = max(tracker.jerk_density)
    usual = max(_tracker(model, None, None).jerk_density)
    start = params.init_std[0] if params is not None and params.init_std else _START_STD
    # A white jerk of density psd spreads an angle it leaves known by psd dt^5 / 20 over dt.
    spread = math.sqrt(density * step**5 / 20)
    head = f"{kind} at {refits} of the {steps} steps"
    if spread <= start:
        return (f"{head}, likely because the readings leave a joint unseen at every sample (a "
                "channel left out, or a schedule without its sensor?)")
    over = (f"spreads an angle by {spread:.3g} rad over a step of {step:.3g} s, more than a "
            f"fresh start's {start:g} rad")
    if density > usual:
        return (f"{head}, likely because of the process noise: a jerk density of "
                f"{density:.3g} rad^2/s^5 (default {usual:.3g}) {over}; lower it "
                "(--process-noise, process_noise)")
    return (f"{head}, likely because the samples are too far apart: a jerk density of "
            f"{density:.3g} rad^2/s^5 {over}; record at a higher rate")


def missing_note(recording: Recording) -> str | None:
    """One line on the readings that tracking with ``missing="skip"`` leaves out of
    ``recording``, per channel; None when nothing is missing."""
    return _missing_line(recording.source, recording.missing_counts(), len(recording))


def left_out_note(tracker: Tracker, source: str | None, samples: int) -> str | None:
    """One line counting, per channel, the readings ``tracker`` refused: a magnetometer's
    disturbance, or the gate; None if it refused none. Missing readings have a line of their
    own, from the reading of the recording (:func:`missing_note`)."""
    # A gate passing consistent readings with probability p refuses some of them too; a
    # channel is named only for more refusals than that explains.
    probability = tracker.gate_probability
    usual = 0 if probability is None else _usual_refusals(samples, 1.0 - probability)
    refused = [(channel, disturbed, gated) for channel, _, disturbed, gated in tracker.left_out()
               if disturbed or gated > usual]
    if not refused:
        return None
    per_channel = ", ".join(
        f"{channel} {disturbed + gated} ("
        + ", ".join(f"{cause} {k}" for cause, k in (("disturbed", disturbed), ("gated", gated))
                    if k) + ")"
        for channel, disturbed, gated in refused
    )
    return f"{source or '<recording>'}: readings refused by the update: {per_channel} (of {samples})"


#: Probability with which a consistent channel is refused more often than
#: :func:`_usual_refusals` says.
_UNUSUAL_REFUSALS = 1e-3


def _usual_refusals(samples: int, rate: float) -> int:
    """The most refusals of ``samples`` consistent readings, each refused with probability
    ``rate``, short of the :data:`_UNUSUAL_REFUSALS` tail (binomial)."""
    if samples == 0 or rate <= 0.0:
        return 0
    # log P(K = k) by its ratio to P(K = k - 1), from P(K = 0) = (1 - rate)^samples: in logs,
    # as P(K = 0) of a day's samples is below the smallest float.
    log_pmf = samples * math.log1p(-rate)
    log_odds = math.log(rate) - math.log1p(-rate)
    below, k = math.exp(log_pmf), 0
    while k < samples and 1.0 - below >= _UNUSUAL_REFUSALS:
        log_pmf += math.log((samples - k) / (k + 1)) + log_odds
        below += math.exp(log_pmf)
        k += 1
    return k


def _missing_line(source: str | None, counts: dict[str, int], samples: int) -> str | None:
    if not counts:
        return None
    per_channel = ", ".join(f"{channel} at {n} samples" for channel, n in counts.items())
    return f"{source}: missing readings left out: {per_channel} (of {samples})"


#: Longer than the core's default initialization window (0.1 s).
_DEFAULT_INIT_WINDOW_BOUND = 1.0


def _init_window(params: TrackerParams | None) -> float:
    if params is not None and params.init_window is not None:
        return params.init_window
    return _DEFAULT_INIT_WINDOW_BOUND


def _start_rows(t: np.ndarray, window: float) -> int:
    """How many samples of times ``t`` the first call needs for the start's fit: the window's,
    at most the core's MAX_START_SAMPLES, and one past them, in case t0 + window rounds
    differently from t - t0."""
    inside = int(np.searchsorted(t, t[0] + window, side="right"))
    return min(inside, MAX_START_SAMPLES) + 1


def _chunks(
    t: np.ndarray, chunk_size: int, params: TrackerParams | None
) -> list[tuple[int, int]]:
    """Sample ranges for successive ``Tracker.run`` calls over the samples at times ``t``
    (see :func:`_bounds`)."""
    n = len(t)
    first = _start_rows(t, _init_window(params)) if n else 0
    bounds = _bounds(n, first, chunk_size)
    return list(zip(bounds[:-1], bounds[1:], strict=True))


def _bounds(n: int, first: int, chunk_size: int) -> list[int]:
    """Where successive ``Tracker.run`` calls over ``n`` samples start, and ``n``.

    The tracker fits its initial posture to the samples of the first call that fall in the
    initialization window, so the first call takes the ``first`` samples, the whole window,
    at least: then the result does not depend on the chunk size.
    """
    bounds = [0, *range(max(first, chunk_size), n, chunk_size), n]
    return [a for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a] + [n]


def _progress_bar(  # type: ignore[no-untyped-def]
    total: int | None, enabled: bool, desc: str = "tracking", unit: str = "sample",
    unit_scale: bool = True,
):
    from tqdm import tqdm

    # disable=None lets tqdm switch itself off when stderr is not a terminal.
    return tqdm(
        total=total,
        disable=None if enabled else True,
        file=sys.stderr,
        unit=unit,
        unit_scale=unit_scale,
        # Left on screen at the end, as a line of how many, how long and how fast.
        leave=True,
        desc=desc,
    )
