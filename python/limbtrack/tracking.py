"""Running a tracker over a recording."""

from __future__ import annotations

import dataclasses
import re
import sys
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from limbtrack._core import Model, Tracker, TrackingError
from limbtrack.checks import InputWarning, check_readings, leave_out
from limbtrack.io import Estimate, Recording, RecordingError
from limbtrack.model import default_algorithm
from limbtrack.params import TrackerParams

__all__ = ["Estimate", "ReacquisitionWarning", "Tracker", "track", "track_arrays"]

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
) -> Estimate:
    """Estimate the joint state at every sample of ``recording``.

    ``params`` is a :class:`TrackerParams` or the equivalent dictionary. With ``progress``
    a progress bar is drawn on standard error, when that is a terminal. The result has one
    row per sample with the state's mean and marginal standard deviation: the causal
    filter's, or with ``params.smooth`` the whole recording's smoother's, or with
    ``params.lag`` the fixed-lag smoother's (each row from the readings up to that long
    after its sample). Without an ``algorithm``, the model's default
    (:func:`limbtrack.model.default_algorithm`): ``"s2s1"`` on a tree, ``"s2s1s2"`` on a
    chain.

    Before tracking, each channel is checked once (``check``; :mod:`limbtrack.checks`): a
    channel that cannot be physical (all zeros, a norm far from gravity or the field, stuck,
    clipped) is left out where it is implausible, with an :class:`InputWarning` naming it,
    or, with ``strict``, is a :class:`~limbtrack.io.RecordingError`. A sample the tracker
    cannot process is a ``RecordingError`` naming the recording's line.
    """
    _check_types(model, recording, params)
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be at least 1, not {chunk_size}")
    if isinstance(params, Mapping):
        params = TrackerParams.from_dict(params)
    if params is not None:
        params.check_model(model)
    wanted = list(model.measurement_columns())
    if recording.columns != wanted:
        recording = recording.select(wanted)
    if check:
        recording, params = _checked(model, recording, params, strict)
    params_dict = params.to_dict() if params is not None else None
    tracker = Tracker(model, algorithm or default_algorithm(model), params_dict)
    columns = list(model.state_columns())
    n = len(recording)
    mean = np.empty((n, len(columns)))
    std = np.empty((n, len(columns)))
    # A smoothing tracker returns the rows that are final, the rest at its finish.
    done = 0
    with _progress_bar(n, progress) as bar:
        for start, stop in _chunks(recording.t, chunk_size, params):
            try:
                m, s = tracker.run(recording.t[start:stop], recording.z[start:stop])
            except TrackingError as e:
                raise _at_sample(model, recording, e) from None
            mean[done : done + len(m)] = m
            std[done : done + len(m)] = s
            done += len(m)
            for note in reacquisition_notes(tracker, recording.source):
                warnings.warn(note, ReacquisitionWarning, stacklevel=2)
            bar.update(stop - start)
    if params is not None and params.smoothing:
        m, s = tracker.finish()
        if done == 0:
            # The whole estimate comes at once: taken as it is, not copied (an hour's is
            # 80 MB), and the arrays above were never written, so never took memory.
            mean, std = m, s
        else:
            mean[done:] = m
            std[done:] = s
    return Estimate(recording.t.copy(), mean, std, columns, recording.source)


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
    ready for ``pandas.DataFrame(...)``. Everything in and out pickles (a :class:`Model`
    through its TOML text), so the call can run in any worker; the numbers are those
    :func:`track` gives for the same recording.
    """
    names = list(model.measurement_columns()) if columns is None else list(columns)
    estimate = track(model, Recording(t, z, names, "<arrays>"), algorithm, params,
                     strict=strict)
    out = {"t": estimate.t}
    assert estimate.std is not None
    for block, suffix in ((estimate.mean, ""), (estimate.std, "_std")):
        for j, column in enumerate(estimate.columns):
            out[column + suffix] = np.ascontiguousarray(block[:, j])
    return out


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
    source = recording.source or "<recording>"
    if strict:
        raise RecordingError(
            source, "; ".join(f"{f.channel} {f.problem}" for f in findings),
            fix="check the sensors and their units, or leave the channel out (--ignore); "
            "without --strict (strict=False) such readings are left out with a warning",
        )
    for finding in findings:
        warnings.warn(InputWarning(f"{source}: {finding.message}"), stacklevel=3)
    # A recording read with missing="error" has no NaN of its own: only these are skipped.
    return leave_out(recording, findings), dataclasses.replace(
        params or TrackerParams(), missing="skip"
    )


#: How the core names a sample in its messages; the recording's line replaces it.
_CORE_SAMPLE = re.compile(r"^sample \d+: | at sample \d+")
#: A reading this many times its channel's scale (1 rad/s, gravity, the field) is named as
#: the likely cause of a sample the tracker could not process.
_SUSPECT = 100.0


def _at_sample(model: Model, recording: Recording, error: TrackingError) -> RecordingError:
    """The core's refusal of a sample, as an error naming the recording's line and the
    channel whose reading stands out there, if one does."""
    from limbtrack.spec import model_spec

    index = int(error.sample)
    spec = model_spec(model)
    scale = {"gyr": 1.0, "acc": float(np.linalg.norm(spec["gravity"])),
             "mag": float(np.linalg.norm(spec["field"]))}
    z = recording.z[index]
    ratios = {
        name[:-2]: float(np.linalg.norm(z[k : k + 3])) / scale[name.split("_")[-2]]
        for k, name in enumerate(recording.columns) if name.endswith("_x")
    }
    line = int(recording.lines[index]) if recording.lines is not None else None
    problem = _CORE_SAMPLE.sub("", str(error))
    if line is None:
        problem += f" (sample {index}, 0-based)"
    channel = max(ratios, key=lambda c: ratios[c]) if ratios else None
    if channel is not None and ratios[channel] > _SUSPECT:
        problem += (f"; there {channel} reads {ratios[channel]:.3g} times its usual scale, "
                    "beyond any physical reading: check that cell")
    return RecordingError(recording.source or "<recording>", problem, line=line)


class ReacquisitionWarning(UserWarning):
    """The tracker re-fitted joints that a pause or a dropout had left less certain than a
    fresh start: the estimate before and after are not joined by the motion model."""


def reacquisition_notes(tracker: Tracker, source: str) -> list[str]:
    """One line per re-acquisition since the last call, naming the recording's line (the
    header is line 1)."""
    return [
        f"{source}: line {index + 2} (t = {t:.3f} s, {gap:.3f} s after the previous sample): "
        f"{', '.join(joints)} less certain than a fresh start; posture re-fitted there"
        for index, t, gap, joints in tracker.take_reacquisitions()
    ]


def missing_note(recording: Recording) -> str | None:
    """One line on the readings that tracking with ``missing="skip"`` leaves out of
    ``recording``, per channel; None when nothing is missing."""
    counts = recording.missing_counts()
    if not counts:
        return None
    per_channel = ", ".join(f"{channel} at {n} samples" for channel, n in counts.items())
    return f"{recording.source}: missing readings left out: {per_channel} (of {len(recording)})"


#: Longer than the core's default initialization window (0.1 s).
_DEFAULT_INIT_WINDOW_BOUND = 1.0


def _chunks(
    t: np.ndarray, chunk_size: int, params: TrackerParams | None
) -> list[tuple[int, int]]:
    """Sample ranges for successive ``Tracker.run`` calls.

    The tracker fits its initial posture to the samples of the first call that fall in the
    initialization window, so the first range covers that whole window: then the result does
    not depend on the chunk size.
    """
    window = params.init_window if params is not None and params.init_window is not None else (
        _DEFAULT_INIT_WINDOW_BOUND
    )
    n = len(t)
    # One sample past the window, in case t0 + window rounds differently from t - t0.
    first = int(np.searchsorted(t, t[0] + window, side="right")) + 1 if n else 0
    bounds = [0, *range(max(first, chunk_size), n, chunk_size), n]
    return [(a, b) for a, b in zip(bounds[:-1], bounds[1:], strict=True) if b > a]


def _progress_bar(  # type: ignore[no-untyped-def]
    total: int, enabled: bool, desc: str = "tracking", unit: str = "sample",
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
        leave=False,
        desc=desc,
    )
