"""Live tracking over Lab Streaming Layer (``pip install 'limbtrack[lsl]'``).

An input stream carries IMU samples, one channel per recording column: ``t`` (the sample's
time, s) and ``<sensor>_<gyr|acc|mag>_<x|y|z>``, named in the stream's description
(``desc/channels/channel/label``), as double-precision numbers. :func:`replay` publishes a
recording as such a stream. :func:`track_live` tracks one, sample by sample, and publishes
the estimates: one sample per tracked input sample with the channels of an estimate file
(``t``, the state columns, their ``_std``), time-stamped with the input sample's LSL time
stamp, so that other streams line up with it. Its nominal rate is irregular: a skipped input
sample has no estimate.

A sample that cannot be tracked is skipped and said so: one whose ``t`` is not after the last
tracked one (late, repeated or out of order), one without a finite ``t``, one that reaches
the tracker more than ``max_delay`` after its time stamp, one the tracker refuses (a NaN
reading unless ``missing="skip"``). A gap in ``t`` (samples lost on the way) is said too; the
tracker predicts across it.
"""

from __future__ import annotations

import collections
import contextlib
import math
import os
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from limbtrack._core import DEFAULT_INIT_WINDOW, Model, Tracker, TrackingError
from limbtrack.io.formats.table import Header
from limbtrack.io.recording import (
    IgnoredColumnsWarning,
    Recording,
    estimate_writer,
    measurement_indices,
    writes_rows,
)
from limbtrack.io.streams import Terminated, signals_held
from limbtrack.tracking.params import TrackerParams
from limbtrack.tracking.pipeline import _CORE_SAMPLE
from limbtrack.tracking.repeats import Repeats

if TYPE_CHECKING:
    from limbtrack.live.view import LiveView

__all__ = [
    "LiveReport",
    "LiveWarning",
    "ReplayReport",
    "channel_labels",
    "estimate_channels",
    "replay",
    "require_pylsl",
    "track_live",
]

#: Content types of the streams (LSL's ``type``): readings, and joint states.
INPUT_TYPE = "IMU"
OUTPUT_TYPE = "MoCap"
#: How long an outlet stays after its last sample, s: liblsl drops what is still on its way
#: to a consumer when the outlet goes.
LINGER = 1.0
#: How long a pull waits for a sample before live looks at the clock and for a signal, s.
POLL = 0.1
#: Silence after which live asks the network whether its input is still there, s.
GONE_CHECK = 1.0
#: A step in t this many times the sampling step is reported as lost samples.
GAP_FACTOR = 1.5
#: Steps in t whose median is taken for the sampling step.
STEPS_SEEN = 10
#: Notes of one kind, after the first few, counted for this long before their count is said, s.
NOTE_INTERVAL = 1.0
#: Default of ``--timeout``: how long live waits for its input to appear, and for a sample.
DEFAULT_TIMEOUT = 10.0
#: How often the estimates that live writes to a file are written, in one block, s.
WRITE_INTERVAL = 0.5

#: Units of the channels by their quantity.
_UNITS = {"t": "s", "gyr": "rad/s", "acc": "m/s^2", "mag": "a.u.", "q": "rad", "dq": "rad/s",
          "ddq": "rad/s^2"}


class LiveWarning(UserWarning):
    """A sample live tracking skipped, or samples lost on the way."""


def require_pylsl() -> Any:
    """The ``pylsl`` module, or a ``ValueError`` saying how to install it.

    liblsl's own log (a line per connection, a line per stream that ends) is turned off
    unless a liblsl configuration is there (``LSLAPICFG``, ``lsl_api.cfg``), which then
    decides."""
    try:
        import pylsl
    except ModuleNotFoundError:
        raise ValueError("live streams need pylsl: pip install 'limbtrack[lsl]'") from None
    except RuntimeError as e:  # pylsl without a liblsl it can load
        raise ValueError(f"pylsl cannot load liblsl ({e}); reinstall pylsl") from None
    global _configured
    if not _configured:
        _configured = True
        if not any(os.path.exists(p) for p in _config_files()):
            pylsl.set_config_content("[log]\nlevel = -3\n")
    return pylsl


_configured = False


def _config_files() -> list[str]:
    """Where liblsl looks for its configuration, in its order."""
    files = [os.environ["LSLAPICFG"]] if os.environ.get("LSLAPICFG") else []
    return files + ["lsl_api.cfg", os.path.expanduser("~/lsl_api/lsl_api.cfg"),
                    "/etc/lsl_api/lsl_api.cfg"]


def _unit(label: str) -> str:
    if label == "t":
        return _UNITS["t"]
    parts = label.rsplit("_", 2)
    if len(parts) == 3 and parts[1] in _UNITS:
        return _UNITS[parts[1]]
    base = label.removesuffix("_std")
    for prefix in ("ddq", "dq"):
        if base.startswith(prefix):
            return _UNITS[prefix]
    return _UNITS["q"]


def estimate_channels(model: Model) -> list[str]:
    """The channels of an estimate stream: ``t``, the state columns, their ``_std``."""
    columns = list(model.state_columns())
    return ["t", *columns, *(c + "_std" for c in columns)]


def _stream_info(pylsl: Any, name: str, content: str, labels: Sequence[str], rate: float,
                 source_id: str, units: Sequence[str] | None = None) -> Any:
    info = pylsl.StreamInfo(name, content, len(labels), rate, pylsl.cf_double64, source_id)
    channels = info.desc().append_child("channels")
    for label in labels:
        channel = channels.append_child("channel")
        channel.append_child_value("label", label)
        channel.append_child_value("unit", _unit(label))
    info.desc().append_child("acquisition").append_child_value("manufacturer", "limbtrack")
    return info


def channel_labels(info: Any) -> list[str]:
    """The channel labels of a stream's description (``desc/channels/channel/label``), one
    per channel; an empty list when it has none."""
    channel = info.desc().child("channels").child("channel")
    labels = []
    while not channel.empty():
        labels.append(channel.child_value("label"))
        channel = channel.next_sibling("channel")
    return labels


def _linger(outlet: Any) -> None:
    """Keep ``outlet`` long enough for its last samples to reach those who listen."""
    if outlet.have_consumers():
        time.sleep(LINGER)


def _wait_for_consumers(outlet: Any, wait: float) -> bool:
    """Whether a consumer connects within ``wait`` s; in short waits, so that a signal is
    handled at once (liblsl's own wait holds it until it returns)."""
    deadline = time.monotonic() + wait
    while not outlet.have_consumers():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)
    return True


@dataclass
class ReplayReport:
    """What :func:`replay` sent: samples, and the wall-clock time it took, s."""

    samples: int
    seconds: float


def replay(
    recording: Recording,
    name: str,
    speed: float = 1.0,
    wait: float = 60.0,
    source_id: str | None = None,
    started: Callable[[], None] | None = None,
) -> ReplayReport:
    """Publish ``recording`` as an LSL stream ``name`` of IMU samples, ``speed`` times as
    fast as it was recorded, each sample time-stamped when it is sent.

    First waits up to ``wait`` s for a consumer (samples sent before anyone listens are
    lost; 0 sends at once), else a ``ValueError``; ``started`` is called when sending
    begins. The stream stays for a second after its last sample, so that it arrives."""
    pylsl = require_pylsl()
    if not speed > 0 or not math.isfinite(speed):
        raise ValueError(f"speed must be a positive number, not {speed!r}")
    if len(recording) == 0:
        raise ValueError(f"{recording.source or 'recording'}: no samples to send")
    step = float(np.median(np.diff(recording.t))) if len(recording) > 1 else 0.0
    rate = speed / step if step > 0 else pylsl.IRREGULAR_RATE
    info = _stream_info(pylsl, name, INPUT_TYPE, ["t", *recording.columns], rate,
                        source_id or f"limbtrack replay {name}")
    outlet = pylsl.StreamOutlet(info)
    if wait > 0 and not _wait_for_consumers(outlet, wait):
        raise ValueError(
            f"LSL stream {name!r}: nobody connected within {wait:g} s; start the consumer "
            f"(e.g. limbtrack live --lsl-in {name} --lsl-out NAME), raise --wait, or send at "
            "once with --wait 0"
        )
    if started is not None:
        started()
    rows = np.column_stack([recording.t, recording.z]).tolist()
    start = time.monotonic()
    for k, row in enumerate(rows):
        due = start + (recording.t[k] - recording.t[0]) / speed
        pause = due - time.monotonic()
        if pause > 0:
            time.sleep(pause)
        outlet.push_sample(row)
    seconds = time.monotonic() - start
    _linger(outlet)
    return ReplayReport(len(rows), seconds)


@dataclass
class LiveReport:
    """What :func:`track_live` did.

    Attributes:
        received: input samples pulled.
        tracked: estimates published.
        skipped: skipped samples by reason (``"out of order"``, ``"no time"``, ``"late"``,
            ``"refused"``, ``"unfinished start"``).
        lost: samples missing from gaps in t, counted by the median of its first steps.
        latency: per estimate, s, from the input sample's LSL time stamp to the estimate
            leaving live (the input's transport, waiting, tracking and publishing).
        processing: per estimate, s, from the input sample leaving the inlet to the
            estimate leaving live.
        stopped: why live stopped.
    """

    received: int = 0
    tracked: int = 0
    skipped: dict[str, int] = field(default_factory=dict)
    lost: int = 0
    latency: list[float] = field(default_factory=list)
    processing: list[float] = field(default_factory=list)
    stopped: str = ""

    def summary(self) -> str:
        """One line: the counts, the latency's median and 95th percentile, why it stopped."""
        skipped = sum(self.skipped.values())
        parts = [f"{self.tracked} of {self.received} samples tracked"]
        if skipped:
            reasons = ", ".join(f"{n} {why}" for why, n in self.skipped.items())
            parts.append(f"{skipped} skipped ({reasons})")
        if self.lost:
            parts.append(f"{self.lost} lost on the way")
        if self.latency:
            latency = 1e3 * np.asarray(self.latency)
            processing = 1e3 * np.asarray(self.processing)
            parts.append(
                f"latency from the input's time stamp: median {np.median(latency):.2f} ms, "
                f"95th percentile {np.percentile(latency, 95):.2f} ms; in live: median "
                f"{np.median(processing):.2f} ms, 95th percentile "
                f"{np.percentile(processing, 95):.2f} ms"
            )
        return "; ".join(parts) + f"; stopped: {self.stopped}"


def _warn(message: str) -> None:
    warnings.warn(LiveWarning(message), stacklevel=3)


class _Stop(Exception):
    """Live ends: the input is gone or silent."""


class _EstimateFile:
    """The estimates of a live session written to a file
    (:func:`limbtrack.io.recording.estimate_writer`: CSV or Parquet, in place only once complete), a
    context manager: a thread of its own writes the rows :meth:`add` hands it, a block every
    WRITE_INTERVAL s, so that a slow disk does not hold up the tracking, and a signal, which Python
    raises on the main thread only, cannot stop a write halfway. The main thread only appends to a
    deque, one call that a signal cannot split; flags, not events, because a signal that interrupts
    a wait on a lock can leave the lock held."""

    def __init__(self, path: str | os.PathLike[str], columns: Sequence[str]) -> None:
        if not writes_rows(path) and path != "-":
            raise ValueError(
                f"{path}: live writes its estimates as they come, to CSV or Parquet (-o "
                "EST.csv, EST.parquet); an OpenSim file's header counts its rows, which are "
                "known only at the end: write CSV and then limbtrack.save_estimate(path, "
                "limbtrack.load_estimate(csv), model=model)"
            )
        self._path, self._columns = path, list(columns)
        self._rows: collections.deque[tuple[float, np.ndarray, np.ndarray]] = collections.deque()
        self._closing = self._finished = False
        self._error: BaseException | None = None

    def __enter__(self) -> _EstimateFile:
        self._stack = contextlib.ExitStack()
        self._write = self._stack.enter_context(estimate_writer(self._path, self._columns))
        threading.Thread(target=self._run, name="limbtrack-live-write", daemon=True).start()
        return self

    def add(self, t: float, mean: np.ndarray, std: np.ndarray) -> None:
        if self._error is not None:
            raise self._error
        self._rows.append((t, mean, std))

    def _run(self) -> None:
        try:
            while True:
                closing = self._closing
                rows = [self._rows.popleft() for _ in range(len(self._rows))]
                if rows:
                    self._write(np.array([r[0] for r in rows]), np.stack([r[1] for r in rows]),
                                np.stack([r[2] for r in rows]))
                if closing:
                    return
                due = time.monotonic() + WRITE_INTERVAL
                while not self._closing and time.monotonic() < due:
                    time.sleep(0.01)
        except BaseException as e:
            self._error = e
        finally:
            self._finished = True

    def __exit__(self, kind: Any, value: Any, traceback: Any) -> bool | None:
        self._closing = True
        again: BaseException | None = None
        while not self._finished:
            try:
                time.sleep(0.005)
            except BaseException as e:
                again = again or e
        failure = self._error or again
        if value is None and failure is not None:
            # Through the writer's exit, which removes the unfinished file.
            with self._stack:
                raise failure
        return self._stack.__exit__(kind, value, traceback)


@dataclass
class _Sample:
    t: float
    z: np.ndarray
    stamp: float
    pulled: float


class _Live:
    """The state of one live session: the tracker, the start's samples held until its
    window is complete, and what it reports."""

    def __init__(self, model: Model, algorithm: str, params: TrackerParams | None,
                 outlet: Any, clock: Callable[[], float], notes: Repeats, source: str,
                 max_delay: float | None, sinks: Sequence[LiveView | _EstimateFile],
                 report: LiveReport) -> None:
        self.model, self.algorithm = model, algorithm
        self.params_dict = params.to_dict() if params is not None else None
        self.window = _start_window(params)
        self.outlet, self.clock, self.note = outlet, clock, notes
        self.source, self.max_delay, self.sinks = source, max_delay, sinks
        self.report = report
        #: The first steps in t, until there are enough to tell the sampling step by.
        self.steps: list[float] = []
        self.step = 0.0
        #: t of the last sample in order, tracked or not: where a gap starts.
        self.seen_t: float | None = None
        self._restart()

    def _restart(self) -> None:
        self.tracker = Tracker(self.model, self.algorithm, self.params_dict)
        self.start: list[_Sample] = []
        self.last_t: float | None = None

    def _skip(self, reason: str, message: str, t: float) -> None:
        self.report.skipped[reason] = self.report.skipped.get(reason, 0) + 1
        where = f"t = {t!r} s" if math.isfinite(t) else f"input sample {self.report.received}"
        self.note(f"{self.source}: sample skipped ({reason})",
                  f"{self.source}: {message}; skipped", where)

    def take(self, sample: _Sample) -> None:
        """Track one input sample, or skip it and say why."""
        t = sample.t
        if not math.isfinite(t):
            self._skip("no time", f"sample with t = {t!r}", t)
            return
        if self.last_t is not None and t <= self.last_t:
            how = "repeats" if t == self.last_t else "comes before"
            self._skip("out of order", f"sample at t = {t!r} s {how} the last tracked "
                       f"one's t = {self.last_t!r} s (late or out of order)", t)
            return
        if self.seen_t is not None:
            self._gap(t - self.seen_t, t)
        self.seen_t = t
        delay = sample.pulled - sample.stamp
        if self.max_delay is not None and delay > self.max_delay:
            self._skip("late", f"sample at t = {t!r} s reached the tracker {delay:.3f} s "
                       f"after its time stamp (more than --max-delay {self.max_delay:g} s)", t)
            return
        if self.tracker.samples_seen == 0 and self.window is not None:
            self._hold(sample, self.window)
        else:
            self._track([sample])

    def _gap(self, step: float, t: float) -> None:
        """Say how many samples a step in t lost, by the sampling step of the first steps
        (in the recording's time: a replay's rate on the wall clock is another)."""
        if not self.step:
            self.steps.append(step)
            if len(self.steps) == STEPS_SEEN:
                self.step = float(np.median(self.steps))
            return
        if step > GAP_FACTOR * self.step:
            missing = round(step / self.step) - 1
            self.report.lost += missing
            samples = "sample" if missing == 1 else "samples"
            self.note(f"{self.source}: samples lost", f"{self.source}: about {missing} {samples} "
                      f"missing between t = {t - step!r} s and t = {t!r} s; the tracker predicts "
                      "across the gap", f"t = {t!r} s")

    def _hold(self, sample: _Sample, window: float) -> None:
        """The start's samples wait until its ``window`` is complete: the initial posture is
        fitted to all of them at once, as ``limbtrack track`` fits it."""
        self.start.append(sample)
        self.last_t = sample.t
        if sample.t - self.start[0].t > window:
            held, self.start = self.start, []
            self._track(held)

    def _track(self, samples: list[_Sample]) -> None:
        t = np.array([s.t for s in samples])
        z = np.stack([s.z for s in samples])
        before = self.tracker.samples_seen
        try:
            mean, std = self.tracker.run(t, z)
        except TrackingError as e:
            refused = self.tracker.samples_seen - before
            problem = _CORE_SAMPLE.sub("", str(e))
            self._skip("refused", f"sample at t = {samples[refused].t!r} s: {problem}",
                       samples[refused].t)
            if before == 0:
                # The start's samples before it went into a posture whose estimates were not
                # returned: fit the start again, without it.
                self._again(samples[:refused] + samples[refused + 1 :])
            return
        except ValueError as e:
            # A tracker stopped at an internal error has no state to go on from: start anew.
            self._skip("refused", f"sample at t = {samples[-1].t!r} s: {e}; tracking starts "
                       "anew from the next samples", samples[-1].t)
            self._again([])
            return
        for _, t_at, gap, joints in self.tracker.take_reacquisitions():
            self.note(f"{self.source}: posture re-fitted", f"{self.source}: at t = {t_at!r} s, "
                      f"{gap:.3f} s after the previous sample: {', '.join(joints)} less certain "
                      "than a fresh start; posture re-fitted there", f"t = {t_at!r} s")
        # Held together, so that an estimate published is one written.
        with signals_held():
            for k, s in enumerate(samples):
                self.outlet.push_sample([s.t, *mean[k], *std[k]], s.stamp)
                now = self.clock()
                self.report.latency.append(now - s.stamp)
                self.report.processing.append(now - s.pulled)
                for sink in self.sinks:
                    sink.add(s.t, mean[k], std[k])
        self.report.tracked += len(samples)
        self.last_t = float(t[-1])

    def _again(self, samples: list[_Sample]) -> None:
        """A fresh tracker, given ``samples`` anew (checked already, in order)."""
        self._restart()
        for sample in samples:
            if self.window is not None:
                self._hold(sample, self.window)
            else:
                self._track([sample])

    def finish(self) -> None:
        """Count the start's samples still held: they have no estimate."""
        if self.start:
            self.report.skipped["unfinished start"] = len(self.start)
            self.start = []


def _start_window(params: TrackerParams | None) -> float | None:
    """How long the start is whose samples the initial posture is fitted to, s; None when
    the tracker starts from a given or zero state."""
    if params is not None and (params.x0 is not None or params.init in ("zero", "state")):
        return None
    if params is not None and params.init_window is not None:
        return params.init_window
    return DEFAULT_INIT_WINDOW


def _resolve(pylsl: Any, name: str, timeout: float) -> Any:
    """The stream named ``name``, looked for in short waits so that a signal is handled."""
    deadline = time.monotonic() + timeout
    while True:
        left = deadline - time.monotonic()
        found = pylsl.resolve_byprop("name", name, 1, max(0.0, min(0.5, left)))
        if found:
            return found[0]
        if left <= 0.5:
            raise ValueError(
                f"no LSL stream named {name!r} found within {timeout:g} s; start it (e.g. "
                f"limbtrack replay REC.csv --lsl {name}) or raise --timeout"
            )


def _input_columns(pylsl: Any, info: Any, model: Model, source: str) -> list[int]:
    """The positions of ``t`` and of the model's measurement columns among the channels."""
    if info.channel_format() == pylsl.cf_string:
        raise ValueError(f"{source}: its channels are strings; live needs numbers")
    labels = channel_labels(info)
    if len(labels) != info.channel_count():
        raise ValueError(
            f"{source}: its description names {len(labels)} of its {info.channel_count()} "
            "channels; name each in desc/channels/channel/label, as the recording's columns "
            "('t', '<sensor>_<gyr|acc|mag>_<x|y|z>'), e.g. with limbtrack replay"
        )
    indices, unused = measurement_indices(Header(source, labels, None), model)
    if unused:
        warnings.warn(IgnoredColumnsWarning(
            f"{source}: ignoring the channels {', '.join(unused)}: model {model.name!r} "
            "does not use them"), stacklevel=3)
    return indices


def track_live(
    model: Model,
    lsl_in: str,
    lsl_out: str,
    algorithm: str = "s2s1s2",
    params: TrackerParams | None = None,
    timeout: float = DEFAULT_TIMEOUT,
    max_delay: float | None = None,
    view: LiveView | None = None,
    say: Callable[[str], None] | None = None,
    ready: threading.Event | None = None,
    output: str | os.PathLike[str] | None = None,
) -> LiveReport:
    """Track the LSL stream ``lsl_in`` of IMU samples and publish the estimates as the
    stream ``lsl_out`` (created at once, so that consumers can connect before the input
    comes), until the input stops.

    The input is waited for up to ``timeout`` s (else a ``ValueError``). Live stops when no sample
    has come for ``timeout`` s, sooner when the input has left the network (checked after a second
    of silence), and on SIGINT (``KeyboardInterrupt``) or SIGTERM
    (:class:`~limbtrack.io.streams.Terminated`, under :func:`~limbtrack.io.streams.signals_raise`):
    either way it returns its report. Skipped samples and gaps are said through ``say`` (default: a
    :class:`LiveWarning`), the first few of a kind in full, then counted
    (:class:`~limbtrack.tracking.repeats.Repeats`). ``view`` draws each estimate. ``output`` is a
    file (CSV, or Parquet for a ``.parquet`` name) that gets each estimate published, its rows as an
    estimate file's, in place and complete once live stops, whichever way (nothing is written when
    live fails). ``ready`` is set once the output stream exists.
    """
    if params is not None and params.smoothing:
        raise ValueError(
            "track_live publishes each sample's estimate as it comes; 'smooth' and 'lag' "
            "are for a recording (limbtrack.track, limbtrack track --smooth or --lag)"
        )
    pylsl = require_pylsl()
    if params is not None:
        params.check_model(model)
    if not timeout > 0:
        raise ValueError(f"timeout must be positive, not {timeout!r}")
    file = None if output is None else _EstimateFile(output, model.state_columns())
    notes = Repeats(say or _warn, interval=NOTE_INTERVAL)
    report = LiveReport()
    outlet = pylsl.StreamOutlet(_stream_info(
        pylsl, lsl_out, OUTPUT_TYPE, estimate_channels(model), pylsl.IRREGULAR_RATE,
        f"limbtrack live {lsl_out}"))
    if ready is not None:
        ready.set()
    with file if file is not None else contextlib.nullcontext():
        _session(pylsl, model, algorithm, params, lsl_in, timeout, max_delay, outlet, notes,
                 [s for s in (view, file) if s is not None], report)
    return report


def _session(pylsl: Any, model: Model, algorithm: str, params: TrackerParams | None,
             lsl_in: str, timeout: float, max_delay: float | None, outlet: Any, notes: Repeats,
             sinks: list[LiveView | _EstimateFile], report: LiveReport) -> None:
    """:func:`track_live` once its output stream exists, until the input stops."""
    live: _Live | None = None
    try:
        info = _resolve(pylsl, lsl_in, timeout)
        source = f"LSL stream {lsl_in!r}"
        # Clock synchronization puts the input's time stamps on this machine's clock, the
        # one the estimates are stamped and timed on.
        inlet = pylsl.StreamInlet(info, recover=True, processing_flags=pylsl.proc_clocksync)
        info = inlet.info(timeout)
        columns = _input_columns(pylsl, info, model, source)
        # The first clock offset takes liblsl a fraction of a second: measured before the
        # data flow (which starts a replay), it does not hold up the first samples.
        inlet.time_correction(timeout)
        inlet.open_stream(timeout)
        live = _Live(model, algorithm, params, outlet, pylsl.local_clock, notes, source,
                     max_delay, sinks, report)
        report.stopped = _pull(pylsl, inlet, info.uid(), live, columns, timeout)
    except KeyboardInterrupt:
        report.stopped = "SIGINT"
    except Terminated as e:
        report.stopped = str(e)
    finally:
        if live is not None:
            live.finish()
        notes.close()
        _linger(outlet)


def _pull(pylsl: Any, inlet: Any, uid: str, live: _Live, columns: list[int],
          timeout: float) -> str:
    """Pull and track samples until the input stops; why it stopped."""
    t_col, z_cols = columns[0], columns[1:]
    heard = time.monotonic()
    checked = heard
    while True:
        row, stamp = inlet.pull_sample(POLL)
        now = time.monotonic()
        if row is None:
            if now - heard >= timeout:
                return f"no sample for {timeout:g} s (--timeout)"
            if now - heard >= GONE_CHECK and now - checked >= GONE_CHECK:
                checked = now
                if not pylsl.resolve_bypred(f"uid='{uid}'", 1, 0.5):
                    return "the input stream has left"
            continue
        heard = now
        live.report.received += 1
        values = np.asarray(row, dtype=np.float64)
        live.take(_Sample(float(values[t_col]), values[z_cols], stamp, pylsl.local_clock()))
