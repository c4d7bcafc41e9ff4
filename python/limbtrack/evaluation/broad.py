"""Orientation accuracy as BROAD (Laidig et al. 2021) defines it, and the BROAD benchmark.

The error of an estimate ``earth_from_sensor`` against a reference is, per sample, the
rotation ``estimate * reference^-1`` expressed in the earth frame (ENU, z up); its angle is the
total error, its part about the vertical the heading error and the rest the inclination error
(the angle between the true and the estimated vertical). A trial's score is the RMSE of each
over the samples in movement with a valid reference; a benchmark's, the mean over trials.

The optical frame of BROAD is tied to magnetic north, so magnetometer-aided estimates are scored
as they are. A magnetometer-free estimate has no heading of its own: it is scored after
:func:`~limbtrack.calibration.mounting.heading_offset` aligns it, and only its inclination is
meaningful.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace

import numpy as np

from limbtrack._core import Model
from limbtrack.body.orientation import (
    OrientationErrors,
    earth_from_base,
    orientation_errors,
    quat_about,
    quat_mul,
    quat_normalize,
    quat_to_matrix,
    sensor_orientation,
)
from limbtrack.calibration.mounting import align_heading, heading_offset
from limbtrack.calibration.sensors import detect_rest, estimate_dip, gyro_bias, with_dip
from limbtrack.evaluation.scores import text_table
from limbtrack.io.formats.broad import BroadTrial, load_broad
from limbtrack.io.recording import Recording, Reference
from limbtrack.tracking.params import TrackerParams
from limbtrack.tracking.preprocess import field_trust, stabilized_lowpass

__all__ = [
    "BENCHMARK_COLUMNS",
    "BroadResult",
    "BroadSettings",
    "OrientationErrors",
    "OrientationScore",
    "carried_ahead",
    "gimbal_lock_fraction",
    "orientation_errors",
    "run_benchmark",
    "score_orientation",
    "track_trial",
    "vqf_orientation",
]


@dataclass(frozen=True)
class OrientationScore:
    """RMSE [deg] of the total, heading and inclination error over ``n_samples`` samples."""

    total_deg: float
    heading_deg: float
    inclination_deg: float
    n_samples: int
    #: Rotation about the vertical applied to the estimate before scoring [deg], or None.
    heading_offset_deg: float | None = None

    def __str__(self) -> str:
        aligned = (
            f", heading aligned by {self.heading_offset_deg:.2f} deg"
            if self.heading_offset_deg is not None
            else ""
        )
        return (
            f"total {self.total_deg:.3f} deg, heading {self.heading_deg:.3f} deg, inclination "
            f"{self.inclination_deg:.3f} deg ({self.n_samples} samples{aligned})"
        )


def _rms_deg(x: np.ndarray) -> float:
    return float(np.degrees(np.sqrt(np.mean(x**2))))


def score_orientation(
    estimate: np.ndarray, reference: Reference, align_heading_first: bool = False
) -> OrientationScore:
    """BROAD's score of ``earth_from_sensor`` quaternions (N, 4) sampled at the reference's
    times: the RMSE over samples in movement (all samples when the reference has no
    ``movement``) with a valid reference. ``align_heading_first`` scores a magnetometer-free
    estimate after turning it about the vertical onto the reference.
    """
    estimate = np.asarray(estimate, dtype=np.float64)
    if estimate.shape != (len(reference), 4):
        raise ValueError(
            f"the estimate has shape {estimate.shape}, the reference{_from(reference)} "
            f"{len(reference)} samples; both must be sampled at the same times"
        )
    use = reference.valid & np.isfinite(estimate).all(axis=1)
    if reference.movement is not None:
        use &= reference.movement
    if not use.any():
        raise ValueError(
            f"no sample to score: the reference{_from(reference)} has no valid orientation "
            "during movement"
        )
    offset = None
    if align_heading_first:
        psi = heading_offset(estimate, reference.quat, use)
        estimate = align_heading(estimate, psi)
        offset = math.degrees(psi)
    errors = orientation_errors(estimate[use], reference.quat[use])
    return OrientationScore(
        _rms_deg(errors.total),
        _rms_deg(errors.heading),
        _rms_deg(errors.inclination),
        int(use.sum()),
        offset,
    )


def _from(reference: Reference) -> str:
    return f" ({reference.source})" if reference.source else ""


def gimbal_lock_fraction(model: Model, reference: Reference, within_deg: float = 10.0) -> float:
    """Fraction of the reference's valid samples within ``within_deg`` of the gimbal lock of a
    3-joint spherical chain with one sensor on its last frame: where the axes of the first
    joint (the base z axis) and the last joint (z of frame 2, rigid with the sensor) align."""
    from limbtrack.body.spec import model_spec

    spec = model_spec(model)
    joints, sensors = spec["joint"], spec["sensor"]
    if len(joints) != 3 or len(sensors) != 1 or sensors[0]["frame"] != joints[2]["name"]:
        raise ValueError(
            f"model {model.name!r} is not a 3-joint chain with one sensor on its last joint"
        )
    alpha = math.radians(joints[2].get("alpha_deg", 0.0))
    # z of frame 2 in frame 3 coordinates is Rx(alpha)^T e_z.
    axis_frame = np.array([0.0, math.sin(alpha), math.cos(alpha)])
    frame_from_sensor = quat_to_matrix(np.asarray(sensors[0].get("rotation", [1.0, 0, 0, 0])))
    axis_sensor = frame_from_sensor.T @ axis_frame
    first_axis = quat_to_matrix(earth_from_base(model)) @ np.array([0.0, 0.0, 1.0])
    seen = np.einsum("nij,j->ni", quat_to_matrix(reference.quat[reference.valid]), axis_sensor)
    return float(np.mean(np.abs(seen @ first_axis) > math.cos(math.radians(within_deg))))


#: The IMU's readings lag BROAD's optical reference by about a sample (285.7 Hz): shifting
#: either limbtrack's or VQF's estimate by one sample lowers both errors on the fast trials
#: (docs/results.md). limbtrack reports its estimates this far ahead (``latency``); the table
#: also scores VQF's carried ahead as far with its own gyroscope, for a like comparison.
LATENCY = 0.0035


@dataclass(frozen=True)
class BroadSettings:
    """How limbtrack is run on a BROAD trial; one setting for every trial.

    The noise levels are not the sensor's datasheet values but what the single-segment model
    leaves unexplained: the accelerometer's includes the unmodelled linear acceleration that
    remains after the low-pass, the gyroscope's the residual bias.

    The core's innovation gate (``params.gate``) and gyroscope-bias states
    (``params.gyr_bias_walk``, on by default elsewhere) are off here because on these
    trials they measured worse (docs/history.md): the gate tests every channel, the
    gyroscope's included, and once a disturbance has pushed the state off it keeps rejecting
    good readings; the bias states
    take the unmodelled linear acceleration and field disturbances for bias. The magnetometer
    is instead checked against the start's field norm and dip, which does not depend on the
    state and so cannot lock out.
    """

    #: Model name or file: ``segment3`` (with magnetometer) or ``segment3-nomag``.
    model: str = "segment3"
    algorithm: str = "ukf"
    params: TrackerParams = field(
        default_factory=lambda: TrackerParams(
            gyr_noise=0.005,
            acc_noise=0.2,
            mag_noise=0.05,
            process_noise=1e6,
            gyr_bias_walk=0.0,
            latency=LATENCY,
        )
    )
    #: Time constant of the gyroscope-stabilized low-pass of the accelerometer [s] (0: off).
    acc_tau: float = 3.0
    #: Time constant of the same low-pass of the magnetometer [s] (0: pass through).
    mag_tau: float = 0.0
    #: Magnetometer samples whose norm or dip differ from the rest phase's by more than this
    #: are not trusted: the tracker sees the last trusted field, turned by the gyroscope.
    mag_norm_tolerance: float = 0.15
    mag_dip_tolerance_deg: float = 8.0
    #: ... and for at least this long [s] before a sample is trusted again.
    mag_min_trusted: float = 0.5
    #: Through untrusted samples the tracker sees the field as it was this long [s] before
    #: they began, carried on by the gyroscope.
    mag_lookback: float = 2.0


def _initial_rest(recording: Recording, sensor: str) -> np.ndarray:
    gyr = recording.z[:, _block(recording, sensor, "gyr")]
    acc = recording.z[:, _block(recording, sensor, "acc")]
    rest = detect_rest(recording.t, gyr, acc)
    moving = np.flatnonzero(~rest)
    end = int(moving[0]) if moving.size else len(rest)
    initial = np.zeros_like(rest)
    initial[:end] = True
    if end < 20:
        raise ValueError(
            f"{recording.source or 'the recording'}: it does not start at rest (first movement "
            f"at t = {recording.t[end]:.2f} s); the gyroscope bias and the field need a still "
            "start"
        )
    return initial


def _block(recording: Recording, sensor: str, channel: str) -> slice:
    i = recording.columns.index(f"{sensor}_{channel}_x")
    return slice(i, i + 3)


@dataclass(frozen=True)
class TrialRun:
    """limbtrack's orientation estimate of one trial with what it did on the way."""

    #: ``earth_from_sensor`` (N, 4).
    quat: np.ndarray
    gyr_bias: np.ndarray
    dip_deg: float
    #: Per sample (N,): True where the magnetometer was not used as measured, either not
    #: trusted by the field check or rejected by the tracker's gate (all False without
    #: magnetometer).
    mag_rejected: np.ndarray
    #: Per sample (N,): True where the tracker's gate left out the accelerometer, and the
    #: gyroscope.
    acc_rejected: np.ndarray
    gyr_rejected: np.ndarray
    seconds: float


def track_trial(trial: BroadTrial, settings: BroadSettings | None = None) -> TrialRun:
    """Calibrate on the trial's still start, condition the readings and track one BROAD trial.

    Calibration uses the samples before the first movement only (as a user would, with no
    look at the rest of the recording): gyroscope bias, field norm and dip.
    """
    from limbtrack._core import Tracker
    from limbtrack.body.model import load_model

    settings = settings or BroadSettings()
    model = load_model(settings.model)
    (sensor,) = model.sensor_names
    rec = trial.recording
    rest = _initial_rest(rec, "imu")
    z = rec.z.copy()
    g, a, m = _block(rec, "imu", "gyr"), _block(rec, "imu", "acc"), _block(rec, "imu", "mag")
    bias = gyro_bias(z[:, g], rest)
    z[:, g] -= bias
    if settings.acc_tau > 0:
        z[:, a] = stabilized_lowpass(rec.t, z[:, g], z[:, a], settings.acc_tau)
    channels = list(model.channels(sensor))
    dip = estimate_dip(z[:, a], z[:, m], rest)
    untrusted = np.zeros(len(rec.t), dtype=bool)
    if "mag" in channels:
        norm = float(np.mean(np.linalg.norm(z[rest, m], axis=1)))
        trust = field_trust(
            rec.t,
            z[:, a],
            z[:, m],
            norm,
            dip,
            settings.mag_norm_tolerance,
            math.radians(settings.mag_dip_tolerance_deg),
            settings.mag_min_trusted,
        )
        z[:, m] = stabilized_lowpass(
            rec.t,
            z[:, g],
            z[:, m],
            settings.mag_tau,
            trust,
            settings.mag_lookback,
        )
        z[:, m] /= np.linalg.norm(z[:, m], axis=1, keepdims=True)
        untrusted = ~trust
        model = with_dip(model, dip)
        keep = np.r_[g, a, m]
    else:
        keep = np.r_[g, a]
    params = replace(settings.params, init_window=float(rec.t[np.flatnonzero(rest)[-1]] - rec.t[0]))
    if params.em_iterations:
        # The jerk density estimated from this trial's smoothed readings, as the tracker
        # sees them.
        from limbtrack.tracking.pipeline import estimate_process_noise

        seen = Recording(rec.t, np.ascontiguousarray(z[:, keep]), list(model.measurement_columns()))
        found = estimate_process_noise(model, seen, settings.algorithm, params)
        params = replace(params, process_noise=found, em_iterations=None)
    tracker = Tracker(model, settings.algorithm, params.to_dict())
    started = time.perf_counter()
    parts = [tracker.run(rec.t, np.ascontiguousarray(z[:, keep]), rejected=True)]
    if params.smoothing:
        parts.append(tracker.finish(rejected=True))
    mean, _, rejected = (np.concatenate(p) for p in zip(*parts, strict=True))
    seconds = time.perf_counter() - started
    # One sensor: its channels are gyr, acc[, mag] in that order.
    mag_rejected = untrusted | rejected[:, 2] if "mag" in channels else untrusted
    q = mean[:, : model.n_joints]
    quat = quat_mul(earth_from_base(model), sensor_orientation(model, q, sensor))
    return TrialRun(
        quat, bias, math.degrees(dip), mag_rejected, rejected[:, 1], rejected[:, 0], seconds
    )


def carried_ahead(quat: np.ndarray, gyr: np.ndarray, latency: float) -> np.ndarray:
    """``earth_from_sensor`` quaternions (N, 4) turned on by each sample's body rate (N, 3)
    over ``latency`` seconds: an orientation estimate compensated for the readings' latency."""
    rotvec = np.asarray(gyr, dtype=np.float64) * latency
    angle = np.linalg.norm(rotvec, axis=1)
    axis = np.where(angle[:, None] > 0, rotvec, np.array([0.0, 0.0, 1.0]))
    return quat_normalize(quat_mul(quat, quat_about(axis, angle)))


def vqf_orientation(
    trial: BroadTrial, magnetometer: bool = True, offline: bool = False
) -> np.ndarray:
    """VQF's orientation estimate (``earth_from_sensor``, ENU) with its default parameters at
    the trial's rate; with ``offline``, offline VQF's, which uses the whole recording for every
    sample. Needs the ``vqf`` package (``pip install 'limbtrack[benchmark]'``)."""
    try:
        from vqf import VQF, offlineVQF
    except ImportError:
        raise ImportError(
            "the BROAD benchmark runs VQF beside limbtrack: pip install 'limbtrack[benchmark]'"
        ) from None
    rec = trial.recording
    gyr = np.ascontiguousarray(rec.z[:, _block(rec, "imu", "gyr")])
    acc = np.ascontiguousarray(rec.z[:, _block(rec, "imu", "acc")])
    ts = 1.0 / trial.rate_hz
    if magnetometer:
        mag = np.ascontiguousarray(rec.z[:, _block(rec, "imu", "mag")])
        full = offlineVQF(gyr, acc, mag, ts) if offline else VQF(ts).updateBatch(gyr, acc, mag)
        return np.asarray(full["quat9D"])
    six = offlineVQF(gyr, acc, None, ts) if offline else VQF(ts).updateBatch(gyr, acc)
    return np.asarray(six["quat6D"])


#: Columns of the benchmark's CSV output.
BENCHMARK_COLUMNS = (
    "trial",
    "disturbed",
    "limbtrack_total_deg",
    "limbtrack_heading_deg",
    "limbtrack_inclination_deg",
    "vqf_total_deg",
    "vqf_heading_deg",
    "vqf_inclination_deg",
    "vqf_ahead_total_deg",
    "mag_rejected",
    "acc_rejected",
    "gyr_rejected",
    "gimbal_lock_fraction",
    "limbtrack_seconds",
    "smoothed",
)


@dataclass(frozen=True)
class BroadResult:
    """Scores of limbtrack and VQF on one trial, plus the per-sample errors for plots."""

    trial: str
    disturbed: bool
    limbtrack: OrientationScore
    vqf: OrientationScore
    #: VQF's estimate carried ahead by limbtrack's latency with the gyroscope.
    vqf_ahead: OrientationScore
    #: Fractions of the samples in which the magnetometer (field check or gate), the
    #: accelerometer and the gyroscope (gate) were left out.
    mag_rejected: float
    acc_rejected: float
    gyr_rejected: float
    gimbal_lock_fraction: float
    seconds: float
    #: Whether limbtrack smoothed the whole trial, and VQF was offline VQF.
    smoothed: bool
    t: np.ndarray
    scored: np.ndarray
    limbtrack_errors: OrientationErrors
    vqf_errors: OrientationErrors
    #: Per sample: True where the magnetometer was left out.
    mag_rejected_samples: np.ndarray

    @property
    def names(self) -> tuple[str, str]:
        """How the two estimators are named in tables and plots."""
        return ("limbtrack smoothed", "offline VQF") if self.smoothed else ("limbtrack", "VQF")

    def row(self) -> dict[str, object]:
        return {
            "trial": self.trial,
            "disturbed": int(self.disturbed),
            "limbtrack_total_deg": self.limbtrack.total_deg,
            "limbtrack_heading_deg": self.limbtrack.heading_deg,
            "limbtrack_inclination_deg": self.limbtrack.inclination_deg,
            "vqf_total_deg": self.vqf.total_deg,
            "vqf_heading_deg": self.vqf.heading_deg,
            "vqf_inclination_deg": self.vqf.inclination_deg,
            "vqf_ahead_total_deg": self.vqf_ahead.total_deg,
            "mag_rejected": self.mag_rejected,
            "acc_rejected": self.acc_rejected,
            "gyr_rejected": self.gyr_rejected,
            "gimbal_lock_fraction": self.gimbal_lock_fraction,
            "limbtrack_seconds": self.seconds,
            "smoothed": int(self.smoothed),
        }


def trial_files(path: str | os.PathLike[str]) -> list[str]:
    """The BROAD trial files (``*.hdf5``) in a folder, sorted by name."""
    folder = os.fspath(path)
    if not os.path.isdir(folder):
        raise FileNotFoundError(2, "No such directory", folder)
    files = sorted(
        os.path.join(folder, f) for f in os.listdir(folder) if f.lower().endswith((".hdf5", ".h5"))
    )
    if not files:
        raise ValueError(f"{folder}: no BROAD trial (*.hdf5) in this folder")
    return files


def run_benchmark(
    files: Iterable[str | os.PathLike[str]],
    settings: BroadSettings | None = None,
    progress: Callable[[BroadResult], None] | None = None,
) -> list[BroadResult]:
    """Run limbtrack and VQF on each trial and score both; ``progress`` sees each result.
    With ``settings.params.smooth``, limbtrack smooths each trial and VQF is offline VQF."""
    from limbtrack.body.model import load_model

    settings = settings or BroadSettings()
    model = load_model(settings.model)
    magnetometer = "mag" in model.channels(model.sensor_names[0])
    results = []
    for path in files:
        trial = load_broad(path)
        run = track_trial(trial, settings)
        offline = bool(settings.params.smooth)
        vqf = vqf_orientation(trial, magnetometer, offline)
        rec = trial.recording
        gyr = rec.z[:, _block(rec, "imu", "gyr")]
        vqf_ahead = carried_ahead(vqf, gyr, settings.params.latency or 0.0)
        ref = trial.reference
        scored = ref.valid & (ref.movement if ref.movement is not None else True)
        lt_score = score_orientation(run.quat, ref, align_heading_first=not magnetometer)
        vqf_score = score_orientation(vqf, ref, align_heading_first=not magnetometer)
        vqf_ahead_score = score_orientation(vqf_ahead, ref, align_heading_first=not magnetometer)
        lt_quat = (
            run.quat
            if magnetometer
            else align_heading(run.quat, math.radians(lt_score.heading_offset_deg or 0.0))
        )
        vqf_quat = (
            vqf
            if magnetometer
            else align_heading(vqf, math.radians(vqf_score.heading_offset_deg or 0.0))
        )
        result = BroadResult(
            trial=trial.name,
            disturbed=trial.disturbed,
            limbtrack=lt_score,
            vqf=vqf_score,
            vqf_ahead=vqf_ahead_score,
            mag_rejected=float(run.mag_rejected.mean()),
            acc_rejected=float(run.acc_rejected.mean()),
            gyr_rejected=float(run.gyr_rejected.mean()),
            gimbal_lock_fraction=gimbal_lock_fraction(model, ref),
            seconds=run.seconds,
            smoothed=offline,
            t=trial.recording.t,
            scored=scored,
            limbtrack_errors=orientation_errors(
                lt_quat, np.where(ref.valid[:, None], ref.quat, np.nan)
            ),
            vqf_errors=orientation_errors(vqf_quat, np.where(ref.valid[:, None], ref.quat, np.nan)),
            mag_rejected_samples=run.mag_rejected,
        )
        if progress is not None:
            progress(result)
        results.append(result)
    return results


def benchmark_and_report(
    files: list[str],
    settings: BroadSettings,
    plots: str | os.PathLike[str] | None = None,
    out: str | os.PathLike[str] | None = None,
) -> list[BroadResult]:
    """Run the benchmark with a line per trial on standard error, then print the table;
    optionally a plot per trial into the folder ``plots`` and the CSV ``out``."""
    import sys

    if plots:
        from limbtrack.io.streams import output_folder

        os.makedirs(output_folder(plots), exist_ok=True)

    def report(result: BroadResult) -> None:
        ours, theirs = result.names
        print(
            f"{result.trial}: {ours} {result.limbtrack.total_deg:.2f} deg, "
            f"{theirs} {result.vqf.total_deg:.2f} deg, magnetometer left out in "
            f"{100 * result.mag_rejected:.0f} % ({result.seconds:.1f} s)",
            file=sys.stderr,
            flush=True,
        )
        if plots:
            plot_errors(result, os.path.join(plots, f"{result.trial}.png"))

    results = run_benchmark(files, settings, report)
    print(format_table(results))
    if out:
        save_results(out, results)
    return results


def format_table(results: list[BroadResult]) -> str:
    """The per-trial table (RMSE in degrees) with the means over undisturbed, disturbed and all
    trials."""
    ours, theirs = results[0].names if results else ("limbtrack", "VQF")
    head = (
        "trial", f"{ours} total", "heading", "incl.", f"{theirs} total", "heading", "incl.",
        f"{theirs} ahead",
    )
    rows = [
        (
            r.trial,
            *(
                f"{v:.2f}"
                for v in (
                    r.limbtrack.total_deg,
                    r.limbtrack.heading_deg,
                    r.limbtrack.inclination_deg,
                    r.vqf.total_deg,
                    r.vqf.heading_deg,
                    r.vqf.inclination_deg,
                    r.vqf_ahead.total_deg,
                )
            ),
        )
        for r in results
    ]
    groups = [
        ("mean, undisturbed", [r for r in results if not r.disturbed]),
        ("mean, disturbed", [r for r in results if r.disturbed]),
        ("mean, all", results),
    ]
    for label, members in groups:
        if not members:
            continue
        values = np.mean(
            [
                [
                    m.limbtrack.total_deg,
                    m.limbtrack.heading_deg,
                    m.limbtrack.inclination_deg,
                    m.vqf.total_deg,
                    m.vqf.heading_deg,
                    m.vqf.inclination_deg,
                    m.vqf_ahead.total_deg,
                ]
                for m in members
            ],
            axis=0,
        )
        rows.append((f"{label} ({len(members)})", *(f"{v:.2f}" for v in values)))
    return "\n".join(text_table(head, rows))


def save_results(path: str | os.PathLike[str], results: list[BroadResult]) -> None:
    """One CSV row per trial with :data:`BENCHMARK_COLUMNS`."""
    import csv

    from limbtrack.io.streams import open_output

    with open_output(path) as f:
        writer = csv.DictWriter(f, fieldnames=BENCHMARK_COLUMNS, lineterminator="\n")
        writer.writeheader()
        for r in results:
            writer.writerow(r.row())


def plot_errors(result: BroadResult, path: str | os.PathLike[str]) -> None:
    """Total, heading and inclination error over time of limbtrack and VQF on one trial, with
    the scored samples shaded and the samples without magnetometer marked (needs matplotlib:
    ``pip install 'limbtrack[plot]'``)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError("plots need matplotlib: pip install 'limbtrack[plot]'") from None
    fig, axes = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    parts = [("total", "total"), ("heading", "heading"), ("inclination", "inclination")]
    for ax, (name, attr) in zip(axes, parts, strict=True):
        ours, theirs = result.names
        for label, errors, score in [
            (ours, result.limbtrack_errors, result.limbtrack),
            (theirs, result.vqf_errors, result.vqf),
        ]:
            rmse = getattr(score, f"{attr}_deg")
            ax.plot(
                result.t,
                np.degrees(getattr(errors, attr)),
                lw=0.6,
                label=f"{label} (RMSE {rmse:.2f} deg)",
            )
        ax.fill_between(
            result.t,
            0,
            1,
            where=result.scored,
            color="0.9",
            zorder=0,
            transform=ax.get_xaxis_transform(),
        )
        if name == "heading" and result.mag_rejected_samples.any():
            # The heading is what the magnetometer informs, so its gaps show there.
            ax.fill_between(
                result.t,
                0.95,
                1,
                where=result.mag_rejected_samples,
                color="tab:red",
                alpha=0.6,
                lw=0,
                transform=ax.get_xaxis_transform(),
                label=f"magnetometer left out ({100 * result.mag_rejected:.0f} %)",
            )
        ax.set_ylabel(f"{name} [deg]")
        ax.legend(loc="upper right", fontsize=8)
    axes[-1].set_xlabel("t [s] (shaded: scored samples)")
    fig.suptitle(result.trial)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
