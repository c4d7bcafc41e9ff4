"""Human arm motion tracking from wearable IMUs on a Denavit-Hartenberg kinematic chain.

Typical use::

    import limbtrack

    model = limbtrack.load_model("arm5")
    recording = limbtrack.load_recording("rec.csv", model)
    estimate = limbtrack.track(model, recording, "s2s1s2")
    estimate.q  # joint angles, rad, one row per sample
"""

from importlib.metadata import PackageNotFoundError as _PackageNotFoundError
from importlib.metadata import version as _version

from limbtrack._core import Model, Tracker, TrackingError
from limbtrack.body.model import load_model
from limbtrack.evaluation.scores import Evaluation, correlation, evaluate, rmse
from limbtrack.experiment.simulation import SCENARIOS, simulate
from limbtrack.io.formats.table import RecordingError
from limbtrack.io.recording import (
    Estimate,
    Recording,
    load_estimate,
    load_recording,
    load_truth,
    save_estimate,
    save_recording,
    save_truth,
)
from limbtrack.tracking.params import ALGORITHMS, TrackerParams
from limbtrack.tracking.pipeline import track, track_arrays

try:
    __version__ = _version("limbtrack")
except _PackageNotFoundError:
    __version__ = "unknown"

__all__ = [
    "ALGORITHMS",
    "SCENARIOS",
    "Estimate",
    "Evaluation",
    "Model",
    "Recording",
    "RecordingError",
    "Tracker",
    "TrackerParams",
    "TrackingError",
    "correlation",
    "evaluate",
    "load_estimate",
    "load_model",
    "load_recording",
    "load_truth",
    "rmse",
    "save_estimate",
    "save_recording",
    "save_truth",
    "simulate",
    "track",
    "track_arrays",
]
