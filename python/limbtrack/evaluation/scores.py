"""Accuracy of an estimated joint trajectory against a reference: per joint angle, and per
segment orientation by forward kinematics."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from limbtrack._core import Model
from limbtrack.body.orientation import orientation_errors, sensor_orientation, vertical
from limbtrack.io.recording import Estimate, angles_of

__all__ = [
    "Evaluation",
    "OrientationEvaluation",
    "correlation",
    "evaluate",
    "evaluate_orientation",
    "rmse",
    "wrap_angle",
]


def rmse(estimate: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Root-mean-square error of each column: ``sqrt(mean((estimate - reference)**2))``."""
    estimate, reference = _pair(estimate, reference)
    return _rms(estimate - reference)


def _rms(x: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(x**2, axis=0))


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles [rad] wrapped to (-pi, pi]; of a difference of angles, the shortest turn."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=np.float64), 2 * np.pi)


def correlation(estimate: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Pearson correlation of each column, each series centred on its own mean.

    A column in which either series is constant has no correlation: NaN.
    """
    estimate, reference = _pair(estimate, reference)
    de = estimate - estimate.mean(axis=0)
    dr = reference - reference.mean(axis=0)
    denominator = np.sqrt(np.sum(de**2, axis=0) * np.sum(dr**2, axis=0))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.sum(de * dr, axis=0) / denominator
    return np.where(denominator > 0, r, np.nan)


def _pair(estimate: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    estimate = np.asarray(estimate, dtype=np.float64)
    reference = np.asarray(reference, dtype=np.float64)
    if estimate.shape != reference.shape:
        raise ValueError(
            f"estimate and reference shapes differ: {estimate.shape} and {reference.shape}"
        )
    if estimate.shape[0] == 0:
        raise ValueError("no samples to compare")
    return estimate, reference


@dataclass(frozen=True)
class Evaluation:
    """Per-joint accuracy of joint angles; ``str()`` gives a table (RMSE in degrees).

    The table's last row averages over the joints; its correlation averages over the joints
    that have one (a joint held still in the reference has none).
    """

    joints: list[str]
    #: RMSE of each joint angle, rad.
    rmse: np.ndarray
    #: Pearson correlation of each joint angle with the reference.
    correlation: np.ndarray
    #: Samples compared, after the skip and without the reference's gaps.
    n_samples: int
    #: Length of the start of the recording left out, s.
    skip: float
    #: Samples after the skip left out because the reference has a gap (a NaN joint angle).
    n_missing: int = 0

    @property
    def rmse_deg(self) -> np.ndarray:
        return np.degrees(self.rmse)

    def as_dict(self) -> dict[str, dict[str, float]]:
        """``{joint: {"rmse_deg": ..., "correlation": ...}}``."""
        return {
            j: {"rmse_deg": float(e), "correlation": float(c)}
            for j, e, c in zip(self.joints, self.rmse_deg, self.correlation, strict=True)
        }

    def __str__(self) -> str:
        rows = [
            (j, f"{e:.3f}", _format_correlation(c))
            for j, e, c in zip(self.joints, self.rmse_deg, self.correlation, strict=True)
        ]
        mean_rmse, mean_correlation = np.mean(self.rmse_deg), _mean_defined(self.correlation)
        rows.append(("mean", f"{mean_rmse:.3f}", _format_correlation(mean_correlation)))
        lines = text_table(("joint", "RMSE [deg]", "correlation"), rows)
        lines.append(_footer(self.n_samples, self.skip, self.n_missing))
        return "\n".join(lines)


def _footer(n_samples: int, skip: float, n_missing: int) -> str:
    skipped = f", first {skip:g} s skipped" if skip else ""
    gaps = f", {n_missing} reference samples with gaps left out" if n_missing else ""
    return f"({n_samples} samples{skipped}{gaps})"


@dataclass(frozen=True)
class OrientationEvaluation:
    """Per-sensor accuracy of the orientations forward kinematics gives from the joint
    angles; ``str()`` gives a table (RMSE in degrees).

    A sensor's error is the rotation between its estimated and its true orientation in the
    base frame; its mounting cancels out, so it is the error of the segment it is on. Each
    is split about the model's vertical (against ``gravity``) as
    :func:`limbtrack.body.orientation.orientation_errors` does: ``inclination`` is the angle
    between the estimated and the true vertical in the segment's frame, ``heading`` the
    remaining rotation about the vertical, ``total`` the whole (geodesic) angle.
    """

    sensors: list[str]
    #: RMSE of each sensor's total error angle, rad.
    total: np.ndarray
    #: RMSE of each sensor's inclination error, rad.
    inclination: np.ndarray
    #: RMSE of each sensor's heading error, rad.
    heading: np.ndarray
    #: Samples compared, after the skip and without the reference's gaps.
    n_samples: int
    #: Length of the start of the recording left out, s.
    skip: float
    #: Samples after the skip left out because the reference has a gap (a NaN joint angle).
    n_missing: int = 0

    def as_dict(self) -> dict[str, dict[str, float]]:
        """``{sensor: {"total_deg": ..., "inclination_deg": ..., "heading_deg": ...}}``."""
        return {
            s: {
                "total_deg": math.degrees(t),
                "inclination_deg": math.degrees(i),
                "heading_deg": math.degrees(h),
            }
            for s, t, i, h in zip(
                self.sensors, self.total, self.inclination, self.heading, strict=True
            )
        }

    def __str__(self) -> str:
        rows = [
            (s, *(f"{v:.3f}" for v in values.values())) for s, values in self.as_dict().items()
        ]
        head = ("sensor", "total [deg]", "inclination [deg]", "heading [deg]")
        lines = text_table(head, rows)
        lines.append(_footer(self.n_samples, self.skip, self.n_missing))
        return "\n".join(lines)


def _mean_defined(values: np.ndarray) -> float:
    # A joint that does not move has no correlation; average over the joints that do.
    defined = values[~np.isnan(values)]
    return float(np.mean(defined)) if defined.size else math.nan


def _format_correlation(c: float) -> str:
    return "n/a" if math.isnan(c) else f"{c:.4f}"


def evaluate(estimate: Estimate, truth: Estimate, skip: float = 0.0) -> Evaluation:
    """Compare the joint angles of ``estimate`` with ``truth``, leaving out the first ``skip``
    seconds (while a tracker converges).

    Both must hold the same joints and be sampled at the same times; joints are matched by
    name, in the estimate's order. Samples whose reference has a NaN joint angle (a gap in
    an optical reference) are left out and counted. Each angle error is wrapped to
    (-pi, pi] before the RMSE, so that an estimate of 179 deg against 181 deg is 2 deg off.
    """
    ref_q = angles_of(truth, estimate.joint_names, "reference", f"the estimate{_from(estimate)}")
    keep, n_missing = _compared_samples(estimate, truth, ref_q, skip)
    est_q, ref_q = estimate.q[keep], ref_q[keep]
    return Evaluation(
        joints=list(estimate.joint_names),
        rmse=_rms(wrap_angle(est_q - ref_q)),
        correlation=correlation(est_q, ref_q),
        n_samples=int(keep.sum()),
        skip=float(skip),
        n_missing=n_missing,
    )


def evaluate_orientation(
    model: Model, estimate: Estimate, truth: Estimate, skip: float = 0.0
) -> OrientationEvaluation:
    """Compare the orientation of every sensor of ``model`` (the segment it is on) at the
    joint angles of ``estimate`` with that at the angles of ``truth``; see
    :class:`OrientationEvaluation`.

    Samples are chosen as by :func:`evaluate`: the same times in both, the first ``skip``
    seconds and the reference's gaps left out.
    """
    joints = list(model.joint_names)
    whose = f"model {model.name!r}"
    est_q = angles_of(estimate, joints, "estimate", whose)
    ref_q = angles_of(truth, joints, "reference", whose)
    keep, n_missing = _compared_samples(estimate, truth, ref_q, skip)
    up = vertical(model)
    errors = [
        orientation_errors(
            sensor_orientation(model, est_q[keep], sensor),
            sensor_orientation(model, ref_q[keep], sensor),
            up,
        )
        for sensor in model.sensor_names
    ]
    return OrientationEvaluation(
        sensors=list(model.sensor_names),
        total=np.array([_rms(e.total) for e in errors]),
        inclination=np.array([_rms(e.inclination) for e in errors]),
        heading=np.array([_rms(e.heading) for e in errors]),
        n_samples=int(keep.sum()),
        skip=float(skip),
        n_missing=n_missing,
    )


def _compared_samples(
    estimate: Estimate, truth: Estimate, ref_q: np.ndarray, skip: float
) -> tuple[np.ndarray, int]:
    """Which samples to compare, and how many after the skip were left out because the
    reference angles ``ref_q`` have a gap there."""
    if skip < 0:
        raise ValueError(f"skip must not be negative, not {skip!r} s")
    if len(estimate) != len(truth):
        raise ValueError(
            f"the estimate{_from(estimate)} has {len(estimate)} samples but the reference"
            f"{_from(truth)} has {len(truth)}; both must be sampled at the same times"
        )
    scale = max(1.0, float(np.max(np.abs(truth.t))))
    differ = np.flatnonzero(np.abs(estimate.t - truth.t) > 1e-9 * scale)
    if differ.size:
        k = int(differ[0])
        at_estimate, at_truth = float(estimate.t[k]), float(truth.t[k])
        raise ValueError(
            f"sample {k + 1} is at t = {at_estimate!r} in the estimate{_from(estimate)} but at "
            f"t = {at_truth!r} in the reference{_from(truth)}; both must be sampled at the same "
            "times"
        )
    keep = estimate.t >= estimate.t[0] + skip
    if not keep.any():
        raise ValueError(
            f"skipping {skip:g} s leaves no samples: the estimate spans "
            f"{estimate.t[-1] - estimate.t[0]:g} s"
        )
    gap = keep & np.isnan(ref_q).any(axis=1)
    n_missing = int(gap.sum())
    if n_missing == int(keep.sum()):
        raise ValueError(
            f"the reference{_from(truth)} has gaps (NaN joint angles) at all {n_missing} "
            f"samples{f' after the first {skip:g} s' if skip else ''}: nothing to compare"
        )
    return keep & ~gap, n_missing


def _from(trajectory: Estimate) -> str:
    return f" ({trajectory.source})" if trajectory.source else ""


def text_table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """Lines of a plain-text table: the first column left-aligned, the others right-aligned,
    a rule under the head."""
    widths = [max(len(row[i]) for row in [head, *rows]) for i in range(len(head))]
    lines = [
        "  ".join(
            cell.ljust(w) if i == 0 else cell.rjust(w)
            for i, (cell, w) in enumerate(zip(row, widths, strict=True))
        )
        for row in [head, *rows]
    ]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return lines
