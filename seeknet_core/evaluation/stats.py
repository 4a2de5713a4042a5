"""Confidence intervals for the evaluation tables.

Every figure in Table I and Table II is a mean over episodes; episodes are the independent
units (frames of one episode are strongly correlated), so the 95% confidence interval is the
Student-t interval of the per-episode values: ``mean +- t_{0.975, n-1} * s / sqrt(n)`` with the
sample standard deviation ``s`` (ddof = 1). It needs at least two episodes; with fewer the bounds
are NaN. Episodes where a metric is undefined (NaN, e.g. no person in view) are left out of
that metric's mean and count. For a bounded metric (a percentage) the interval is clipped to
the metric's range, so a small sample never reports an accuracy below 0 or above 100.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import stats

PERCENT = (0.0, 100.0)  # the range of every table metric, in percent


@dataclass(frozen=True)
class Estimate:
    """A mean with its confidence interval over ``n`` episodes (NaN bounds when n < 2)."""

    mean: float
    lo: float
    hi: float
    n: int

    @property
    def half_width(self) -> float:
        """Half the interval width (NaN when undefined)."""
        return 0.5 * (self.hi - self.lo)


def mean_ci(
    values: np.ndarray,
    confidence: float = 0.95,
    bounds: tuple[float, float] = (-math.inf, math.inf),
) -> Estimate:
    """Mean of the finite ``values`` with its Student-t confidence interval.

    Args:
        values: (n,) per-episode values; NaNs are ignored.
        confidence: two-sided coverage in (0, 1).
        bounds: the metric's range; the interval is clipped to it.

    Returns:
        The :class:`Estimate`; mean NaN when no finite value.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    values = np.asarray(values, float).ravel()
    values = values[np.isfinite(values)]
    n = len(values)
    if n == 0:
        return Estimate(math.nan, math.nan, math.nan, 0)
    mean = float(values.mean())
    if n < 2:
        return Estimate(mean, math.nan, math.nan, n)
    half = float(stats.t.ppf(0.5 + 0.5 * confidence, n - 1) * values.std(ddof=1) / math.sqrt(n))
    return Estimate(mean, max(mean - half, bounds[0]), min(mean + half, bounds[1]), n)


def mean_ci_curve(
    values: np.ndarray,
    confidence: float = 0.95,
    bounds: tuple[float, float] = (-math.inf, math.inf),
) -> list[Estimate]:
    """:func:`mean_ci` of every column of an (episodes, T) array (a curve over time)."""
    values = np.asarray(values, float)
    if values.ndim != 2:
        raise ValueError(f"values must be (episodes, T), got shape {values.shape}")
    return [mean_ci(values[:, t], confidence, bounds) for t in range(values.shape[1])]
