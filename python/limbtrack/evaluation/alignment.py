"""Time alignment of an estimate and a reference recorded on different clocks.

The offset is the lag that maximizes the cross-correlation of the joint angles (each joint
centred on its mean, summed over joints) on a common uniform grid; the estimate is then
resampled at the reference's times shifted by it, and scored with
:func:`limbtrack.evaluation.scores.evaluate`.
"""

from __future__ import annotations

import numpy as np

from limbtrack.evaluation.scores import Evaluation, evaluate
from limbtrack.io.recording import Estimate

__all__ = ["time_offset", "evaluate_aligned"]


def time_offset(
    t_estimate: np.ndarray,
    estimate: np.ndarray,
    t_reference: np.ndarray,
    reference: np.ndarray,
    max_lag: float = 1.0,
) -> float:
    """The delay d [s] of the estimate's clock behind the reference's: ``estimate(t + d)``
    best matches ``reference(t)``, searched within +-``max_lag`` at the finer of the two
    sampling steps (refined to a fraction of a step by a parabola through the peak).

    ``estimate`` and ``reference`` are (N, k) and (M, k) signals (e.g. joint angles).
    """
    t_e = np.asarray(t_estimate, dtype=np.float64)
    t_r = np.asarray(t_reference, dtype=np.float64)
    x_e = np.atleast_2d(np.asarray(estimate, dtype=np.float64).T).T
    x_r = np.atleast_2d(np.asarray(reference, dtype=np.float64).T).T
    if x_e.shape[1] != x_r.shape[1] or len(x_e) != len(t_e) or len(x_r) != len(t_r):
        raise ValueError(
            f"time_offset: estimate {x_e.shape} at {t_e.shape} and reference {x_r.shape} at "
            f"{t_r.shape} times do not match"
        )
    if not max_lag > 0:
        raise ValueError(f"max_lag must be positive, not {max_lag!r} s")
    step = min(float(np.median(np.diff(t_e))), float(np.median(np.diff(t_r))))
    start, stop = max(t_e[0], t_r[0]), min(t_e[-1], t_r[-1])
    if stop - start <= 2 * max_lag:
        raise ValueError(
            f"the recordings overlap for {max(stop - start, 0):.3g} s, too little to search "
            f"lags of +-{max_lag:g} s"
        )
    grid = np.arange(start, stop, step)
    e = np.column_stack([np.interp(grid, t_e, x_e[:, j]) for j in range(x_e.shape[1])])
    r = np.column_stack([np.interp(grid, t_r, x_r[:, j]) for j in range(x_r.shape[1])])
    e -= e.mean(axis=0)
    r -= r.mean(axis=0)
    lags = np.arange(-int(max_lag / step), int(max_lag / step) + 1)
    n = len(grid)
    score = np.array(
        [
            np.sum(e[max(k, 0) : n + min(k, 0)] * r[max(-k, 0) : n - max(k, 0)]) / (n - abs(k))
            for k in lags.tolist()
        ]
    )
    best = int(np.argmax(score))
    shift = float(lags[best])
    if 0 < best < len(lags) - 1:
        left, mid, right = score[best - 1 : best + 2]
        curvature = left - 2 * mid + right
        if curvature < 0:
            shift += 0.5 * (left - right) / curvature
    return shift * step


def evaluate_aligned(
    estimate: Estimate, reference: Estimate, max_lag: float = 1.0, skip: float = 0.0
) -> tuple[Evaluation, float]:
    """Joint-angle RMSE and correlation after aligning the estimate's clock with the
    reference's (:func:`time_offset`); returns the evaluation and the offset [s].

    The estimate is interpolated at the reference's times shifted by the offset; reference
    samples outside the estimate's span are left out.
    """
    missing = [j for j in estimate.joint_names if j not in reference.joint_names]
    if missing:
        raise ValueError(f"the reference lacks the joints {', '.join(missing)}")
    index = [reference.joint_names.index(j) for j in estimate.joint_names]
    ref_q = reference.q[:, index]
    # Unwrapped, so that a joint crossing +-pi does not look like a jump.
    offset = time_offset(
        estimate.t, np.unwrap(estimate.q, axis=0), reference.t, np.unwrap(ref_q, axis=0), max_lag
    )
    shifted = reference.t + offset
    inside = (shifted >= estimate.t[0]) & (shifted <= estimate.t[-1])
    mean = np.column_stack(
        [
            np.interp(shifted[inside], estimate.t, estimate.mean[:, j])
            for j in range(estimate.mean.shape[1])
        ]
    )
    aligned = Estimate(reference.t[inside], mean, None, estimate.columns, estimate.source)
    truth = Estimate(
        reference.t[inside], reference.mean[inside], None, reference.columns, reference.source
    )
    return evaluate(aligned, truth, skip=skip), offset
