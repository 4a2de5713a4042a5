"""Confidence intervals against hand-computed values."""

import math

import numpy as np
import pytest

from seeknet_core.evaluation.stats import mean_ci, mean_ci_curve


def test_t_interval_matches_hand_computation():
    # values 1, 2, 3, 4: mean 2.5, s = sqrt(5/3) = 1.290994, s/sqrt(4) = 0.645497,
    # t_{0.975, 3} = 3.182446 -> half width 2.054260.
    estimate = mean_ci(np.array([1.0, 2.0, 3.0, 4.0]))
    assert estimate.mean == pytest.approx(2.5)
    assert estimate.half_width == pytest.approx(2.054260, abs=1e-6)
    assert estimate.lo == pytest.approx(2.5 - 2.054260, abs=1e-6)
    assert estimate.n == 4


def test_two_values_and_90_percent():
    # values 0, 1: mean 0.5, s = 0.707107, s/sqrt(2) = 0.5, t_{0.95, 1} = 6.313752.
    estimate = mean_ci(np.array([0.0, 1.0]), confidence=0.90)
    assert estimate.hi == pytest.approx(0.5 + 0.5 * 6.313752, abs=1e-6)


def test_nan_are_left_out_and_small_samples_have_no_bounds():
    estimate = mean_ci(np.array([np.nan, 3.0, np.nan]))
    assert estimate.mean == 3.0 and estimate.n == 1
    assert math.isnan(estimate.lo) and math.isnan(estimate.hi)
    empty = mean_ci(np.array([np.nan]))
    assert empty.n == 0 and math.isnan(empty.mean)
    # Identical values: zero width.
    same = mean_ci(np.full(5, 0.7))
    assert same.lo == pytest.approx(0.7) and same.hi == pytest.approx(0.7)


def test_curve_is_column_wise():
    curve = mean_ci_curve(np.array([[1.0, 0.0], [3.0, 0.0], [np.nan, 1.0]]))
    assert [e.mean for e in curve] == pytest.approx([2.0, 1 / 3])
    assert [e.n for e in curve] == [2, 3]
    with pytest.raises(ValueError, match="episodes, T"):
        mean_ci_curve(np.zeros(3))
    with pytest.raises(ValueError, match="confidence"):
        mean_ci(np.zeros(3), confidence=95)


def test_bounded_metrics_clip_the_interval():
    # 0, 0, 100: mean 33.3, half width 4.302653 * 57.735 / sqrt(3) = 143.4 -> [0, 100].
    estimate = mean_ci(np.array([0.0, 0.0, 100.0]), bounds=(0.0, 100.0))
    assert estimate.mean == pytest.approx(100 / 3)
    assert estimate.lo == 0.0 and estimate.hi == 100.0
    unclipped = mean_ci(np.array([0.0, 0.0, 100.0]))
    assert unclipped.lo == pytest.approx(100 / 3 - 4.302653 * 57.735027 / math.sqrt(3), abs=1e-3)
