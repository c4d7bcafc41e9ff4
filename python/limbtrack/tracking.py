"""Running a tracker over a recording."""

from __future__ import annotations

import sys
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from limbtrack._core import Model, Tracker
from limbtrack.io import Estimate, Recording
from limbtrack.params import TrackerParams

__all__ = ["Estimate", "ReacquisitionWarning", "Tracker", "track"]

#: Samples handed to the core per call: large enough that the call overhead vanishes, small
#: enough that a progress bar moves a few times a second.
CHUNK_SIZE = 2000


def track(
    model: Model,
    recording: Recording,
    algorithm: str = "s2s1s2",
    params: TrackerParams | Mapping[str, Any] | None = None,
    progress: bool = False,
    chunk_size: int = CHUNK_SIZE,
) -> Estimate:
    """Estimate the joint state at every sample of ``recording``.

    ``params`` is a :class:`TrackerParams` or the equivalent dictionary. With ``progress``
    a progress bar is drawn on standard error, when that is a terminal. The result has one
    row per sample with the state's mean and marginal standard deviation.
    """
    if chunk_size < 1:
        raise ValueError(f"chunk_size must be at least 1, not {chunk_size}")
    if isinstance(params, Mapping):
        params = TrackerParams.from_dict(params)
    if params is not None:
        params.check_model(model)
    params_dict = params.to_dict() if params is not None else None
    wanted = list(model.measurement_columns())
    if recording.columns != wanted:
        recording = recording.select(wanted)
    tracker = Tracker(model, algorithm, params_dict)
    columns = list(model.state_columns())
    n = len(recording)
    mean = np.empty((n, len(columns)))
    std = np.empty((n, len(columns)))
    with _progress_bar(n, progress) as bar:
        for start, stop in _chunks(recording.t, chunk_size, params):
            m, s = tracker.run(recording.t[start:stop], recording.z[start:stop])
            mean[start:stop] = m
            std[start:stop] = s
            for note in reacquisition_notes(tracker, recording.source):
                warnings.warn(note, ReacquisitionWarning, stacklevel=2)
            bar.update(stop - start)
    return Estimate(recording.t.copy(), mean, std, columns, recording.source)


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
