"""Hand-checkable numbers for adrl.report.stats."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrl.report import stats


def test_iqm_of_the_issue_example_is_one_and_a_half() -> None:
    # runs × tasks; pooled and sorted: 1 1 1 1 2 2 2 2 → middle four 1 1 2 2.
    assert stats.interquartile_mean(np.array([[1, 2], [2, 2], [1, 1], [2, 1]])) == 1.5


def test_iqm_cuts_a_quarter_from_each_end() -> None:
    assert stats.interquartile_mean(np.arange(1, 9)) == 4.5          # 3 4 5 6
    assert stats.interquartile_mean(np.array([0.0, 0.0, 0.0, 100.0])) == 0.0
    assert stats.interquartile_mean(np.array([1.0, 2.0, 6.0])) == 3.0  # n < 4: plain mean
    rows = stats.interquartile_mean(np.array([[1, 2, 3, 10], [0, 0, 4, 4]]), axis=1)
    np.testing.assert_allclose(rows, [2.5, 2.0])
    with pytest.raises(ValueError):
        stats.interquartile_mean(np.array([]))


def test_stratified_bootstrap_keeps_each_task_weight() -> None:
    # Every replicate holds exactly four 0s and four 10s → IQM 5, a zero-width interval. An
    # unstratified bootstrap over the pooled eight runs would wander.
    rng = np.random.default_rng(0)
    assert stats.stratified_bootstrap_ci([np.zeros(4), np.full(4, 10.0)], rng) == (5.0, 5.0)
    matrix = np.stack([np.zeros(4), np.full(4, 10.0)], axis=1)  # (n_runs, n_tasks) layout
    assert stats.stratified_bootstrap_ci(matrix, np.random.default_rng(1)) == (5.0, 5.0)


def test_bootstrap_interval_brackets_the_iqm_and_is_reproducible() -> None:
    x = np.random.default_rng(3).normal(size=10)
    lo, hi = stats.stratified_bootstrap_ci([x], np.random.default_rng(7), n_boot=500)
    assert lo < stats.interquartile_mean(x) < hi
    assert (lo, hi) == stats.stratified_bootstrap_ci([x], np.random.default_rng(7), n_boot=500)
    assert (lo, hi) != stats.stratified_bootstrap_ci([x], np.random.default_rng(8), n_boot=500)
    narrow = stats.stratified_bootstrap_ci([x], np.random.default_rng(7), confidence=0.5)
    assert lo < narrow[0] < narrow[1] < hi
    assert stats.stratified_bootstrap_ci([np.array([2.0])], np.random.default_rng(0)) == (2, 2)
    with pytest.raises(ValueError):
        stats.stratified_bootstrap_ci([np.array([])], np.random.default_rng(0))


def test_probability_of_improvement_counts_pairs_ties_half() -> None:
    # x=3 beats nobody, ties two of four (0.25); x=5 beats all (1.0) → mean 0.625.
    assert stats.probability_of_improvement(np.array([3, 5, 3, 5]),
                                            np.array([3, 4, 3, 4])) == 0.625
    assert stats.probability_of_improvement(np.array([1, 2]), np.array([1, 2])) == 0.5
    assert stats.probability_of_improvement(np.array([9.0]), np.array([1, 2])) == 1.0
    assert stats.probability_of_improvement(np.array([0.0]), np.array([1, 2])) == 0.0
    assert math.isnan(stats.probability_of_improvement(np.array([]), np.array([1.0])))


def test_normalized_and_relative_scores() -> None:
    np.testing.assert_allclose(stats.normalized_score(np.array([0, 5, 10]), 0.0, 10.0),
                               [0, 0.5, 1])
    # Hopper with the paper's references: (1000 − 12.93) / (2455.18 − 12.93).
    assert stats.normalized_score(1000.0, 12.93, 2455.18) == pytest.approx(0.404164, abs=1e-6)
    assert np.isnan(stats.normalized_score(np.array([1.0]), 3.0, 3.0)).all()
    assert stats.relative_score(5.5, 2.5, 0.0) == pytest.approx(1.2)
    assert math.isnan(stats.relative_score(5.0, 1.0, 1.0))
    assert stats.mean_std(np.array([0.5, 0.6, 0.5, 0.6])) == pytest.approx((0.55, 0.05))


def test_area_under_curve_and_fractions() -> None:
    assert stats.area_under_curve(np.array([0, 10]), np.array([0, 10])) == 5.0
    # Flat for two thirds, then a jump: (0 + 0 + 5)·1000 / 3000.
    steps = np.array([1000, 2000, 3000, 4000])
    assert stats.area_under_curve(steps, np.array([0, 0, 0, 10])) == pytest.approx(5 / 3)
    assert stats.area_under_curve(np.array([7]), np.array([3.0])) == 3.0
    got = stats.value_at_fractions(steps, np.array([1, 2, 3, 4]), 4000, (0.1, 0.25, 0.6, 1.0))
    np.testing.assert_array_equal(got, [np.nan, 1, 2, 4])


def test_interval_overlap_is_closed() -> None:
    assert stats.intervals_overlap((0, 1), (1, 2))
    assert stats.intervals_overlap((0, 3), (1, 2))
    assert not stats.intervals_overlap((0, 1), (1.01, 2))
