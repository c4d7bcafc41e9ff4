"""Statistics over the runs of an experiment: each mean with its confidence interval, the
normalized estimation error squared (NEES) and its chi-square band."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = [
    "Spread",
    "nees",
    "nees_band",
    "spread",
    "wrap_angle",
]

#: Confidence level of every interval and band.
LEVEL = 0.95


@dataclass(frozen=True)
class Spread:
    """Mean of a statistic over runs, its sample standard deviation, and the Student-t 95 %
    confidence interval of the mean (NaN with fewer than two runs)."""

    mean: float
    std: float
    low: float
    high: float
    n: int


def _scipy_stats() -> Any:
    try:
        from scipy import stats
    except ModuleNotFoundError:
        raise ValueError(
            "the experiment's statistics need scipy: pip install 'limbtrack[experiment]'"
        ) from None
    return stats


def spread(values: Iterable[float]) -> Spread:
    """The :class:`Spread` of ``values`` (one per run)."""
    stats = _scipy_stats()
    x = np.asarray(list(values), dtype=np.float64)
    if x.size == 0:
        raise ValueError("no runs to summarize")
    mean = float(np.mean(x))
    if x.size < 2:
        return Spread(mean, math.nan, math.nan, math.nan, 1)
    std = float(np.std(x, ddof=1))
    half = float(stats.t.ppf(0.5 + LEVEL / 2, x.size - 1)) * std / math.sqrt(x.size)
    return Spread(mean, std, mean - half, mean + half, int(x.size))


def nees(error: np.ndarray, covariance: np.ndarray) -> np.ndarray:
    """Normalized estimation error squared ``e^T P^-1 e`` of each row: ``error`` (N, d),
    ``covariance`` (N, d, d). Solved through the Cholesky factor of each P."""
    try:
        factor = np.linalg.cholesky(covariance)
    except np.linalg.LinAlgError:
        raise ValueError("NEES: a reported covariance is not positive definite") from None
    whitened = np.linalg.solve(factor, error[..., None])[..., 0]
    return np.sum(whitened**2, axis=-1)


def nees_band(dof: int, runs: int) -> tuple[float, float]:
    """The two-sided 95 % band of the NEES of a ``dof``-dimensional state averaged over ``runs``
    independent runs at one instant, for a consistent estimator: ``runs`` times that average is
    chi-square with ``dof * runs`` degrees of freedom, so the band is
    ``chi2.ppf([0.025, 0.975], dof * runs) / runs``."""
    low, high = _scipy_stats().chi2.ppf([0.5 - LEVEL / 2, 0.5 + LEVEL / 2], dof * runs) / runs
    return float(low), float(high)


def wrap_angle(angle: np.ndarray) -> np.ndarray:
    """Angles moved into [-pi, pi)."""
    # Readings are 2 pi-periodic in every joint angle, so an error of 2 pi is no error.
    return (angle + math.pi) % (2 * math.pi) - math.pi
