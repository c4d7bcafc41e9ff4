"""Accuracy of an estimated joint trajectory against a reference."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from limbtrack.io import Estimate

__all__ = ["Evaluation", "correlation", "evaluate", "rmse"]


def rmse(estimate: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """Root-mean-square error of each column: ``sqrt(mean((estimate - reference)**2))``."""
    estimate, reference = _pair(estimate, reference)
    return np.sqrt(np.mean((estimate - reference) ** 2, axis=0))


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
    #: Samples compared, after the skip.
    n_samples: int
    #: Length of the start of the recording left out, s.
    skip: float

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
        skipped = f", first {self.skip:g} s skipped" if self.skip else ""
        lines.append(f"({self.n_samples} samples{skipped})")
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
    name, in the estimate's order.
    """
    if skip < 0:
        raise ValueError(f"skip must not be negative, not {skip!r} s")
    missing = [j for j in estimate.joint_names if j not in truth.joint_names]
    if missing:
        raise ValueError(
            f"the reference{_from(truth)} lacks the joints {', '.join(missing)} of the "
            f"estimate{_from(estimate)}"
        )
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
    index = [truth.joint_names.index(j) for j in estimate.joint_names]
    est_q = estimate.q[keep]
    ref_q = truth.q[keep][:, index]
    return Evaluation(
        joints=list(estimate.joint_names),
        rmse=rmse(est_q, ref_q),
        correlation=correlation(est_q, ref_q),
        n_samples=int(keep.sum()),
        skip=float(skip),
    )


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
