"""Pure statistics for the report: no I/O, no pandas, every random draw from an explicit generator.

Conventions: a *run* is one trial (one seed of one Δτ candidate); a *task* is one thing the runs
were measured on (one group, or one env when aggregating). Scores are plain float arrays:

    runs of one candidate           (n_runs,)
    runs × tasks, rliable's layout  (n_runs, n_tasks)
    ragged tasks                    a sequence of (n_runs_i,) arrays, one per task

Standard deviations use ddof=0 (like ``return_std`` in the results table), so a one-seed candidate
has std 0 rather than NaN.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# The IQM ranks Δτ candidates in the sweep's summary too, so it lives on the shared floor.
from adrl.results import interquartile_mean as interquartile_mean


def stratified_bootstrap_ci(
    tasks: Sequence[np.ndarray] | np.ndarray,
    rng: np.random.Generator,
    *,
    n_boot: int = 2000,
    confidence: float = 0.95,
) -> tuple[float, float]:
    """Percentile interval of the IQM under a bootstrap that resamples runs within each task.

    Stratifying keeps every task's weight fixed: a replicate draws ``n_runs_i`` runs with
    replacement from task i for every i, pools them, and takes the IQM.

    Args:
        tasks: ragged sequence of (n_runs_i,) arrays, or a (n_runs, n_tasks) matrix.
        rng: the generator every draw comes from (the report passes a seeded one).
        n_boot: bootstrap replicates.
        confidence: interval mass, e.g. 0.95 → the 2.5th and 97.5th percentiles.

    Returns:
        (low, high). A single run per task gives a zero-width interval.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence={confidence} must be in (0, 1)")
    if isinstance(tasks, np.ndarray) and tasks.ndim == 2:
        columns = [tasks[:, j] for j in range(tasks.shape[1])]
    else:
        columns = [np.asarray(t, dtype=float).reshape(-1) for t in tasks]
    if not columns or any(c.size == 0 for c in columns):
        raise ValueError("stratified_bootstrap_ci needs at least one run in every task")
    # (n_boot, n_runs_i) per task, concatenated to (n_boot, N): one pooled sample per row.
    draws = [c[rng.integers(0, c.size, size=(n_boot, c.size))] for c in columns]
    replicates = interquartile_mean(np.concatenate(draws, axis=1), axis=1)
    tail = 100.0 * (1.0 - confidence) / 2.0
    low, high = np.percentile(replicates, [tail, 100.0 - tail])
    return float(low), float(high)


def probability_of_improvement(x: np.ndarray, y: np.ndarray) -> float:
    """P(X > Y) for one run drawn from each: the Mann–Whitney statistic over all pairs.

    Ties count one half, so identical samples give 0.5.

    Args:
        x: (n,) scores of the candidate.
        y: (m,) scores of the comparison (here Δτ = 0).
    """
    a = np.asarray(x, dtype=float).reshape(-1, 1)
    b = np.asarray(y, dtype=float).reshape(1, -1)
    if a.size == 0 or b.size == 0:
        return float("nan")
    return float(np.mean((a > b) + 0.5 * (a == b)))


def normalized_score(ret: np.ndarray | float, ret_rand: float, ret_df: float) -> np.ndarray:
    """Delay-free-normalized score (Ret − Ret_rand) / (Ret_df − Ret_rand): 0 random, 1 delay-free.

    Returns NaNs when the references coincide (no scale to normalize by).
    """
    r = np.asarray(ret, dtype=float)
    span = ret_df - ret_rand
    if not np.isfinite(span) or span == 0:
        return np.full_like(r, np.nan)
    return (r - ret_rand) / span


def relative_score(ret_best: float, ret_zero: float, ret_rand: float) -> float:
    """The paper's relative score (Ret_best − Ret_0) / (Ret_0 − Ret_rand); NaN if Ret_0 = Ret_rand.

    The numerator is the gain of Δτ_best over Δτ = 0 in units of how far Δτ = 0 is above random.
    """
    span = ret_zero - ret_rand
    if not np.isfinite(span) or span == 0:
        return float("nan")
    return float((ret_best - ret_zero) / span)


def mean_std(scores: np.ndarray) -> tuple[float, float]:
    """(mean, std with ddof=0) of (n,) scores; (NaN, NaN) for none."""
    x = np.asarray(scores, dtype=float)
    if x.size == 0:
        return float("nan"), float("nan")
    return float(x.mean()), float(x.std())


def area_under_curve(steps: np.ndarray, returns: np.ndarray) -> float:
    """Time-averaged return over the evaluated span (trapezoid rule ÷ span), in return units.

    A run that reaches a level early scores higher than one that reaches it late; a single
    evaluation gives its own value. Comparable across candidates only at the same budget.

    Args:
        steps: (n,) increasing evaluation steps.
        returns: (n,) mean evaluation returns at those steps.
    """
    s = np.asarray(steps, dtype=float)
    r = np.asarray(returns, dtype=float)
    if s.size == 0:
        return float("nan")
    if s.size == 1 or s[-1] == s[0]:
        return float(r[-1])
    return float(np.sum((r[1:] + r[:-1]) / 2.0 * np.diff(s)) / (s[-1] - s[0]))


def value_at_fractions(
    steps: np.ndarray, returns: np.ndarray, total_steps: int, fractions: Sequence[float]
) -> np.ndarray:
    """Return of the latest evaluation at or before each fraction of the budget.

    Args:
        steps: (n,) increasing evaluation steps.
        returns: (n,) returns at those steps.
        total_steps: the trial's budget T.
        fractions: (k,) values in (0, 1].

    Returns:
        (k,) returns; NaN where no evaluation happened by f·T.
    """
    s = np.asarray(steps, dtype=float)
    r = np.asarray(returns, dtype=float)
    out = np.full(len(fractions), np.nan)
    for i, f in enumerate(fractions):
        # A small tolerance: evals land on integer steps, f·T may not.
        idx = np.searchsorted(s, f * total_steps + 1e-9, side="right") - 1
        if idx >= 0:
            out[i] = r[idx]
    return out


def intervals_overlap(a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether closed intervals [a0, a1] and [b0, b1] share a point."""
    return bool(a[0] <= b[1] and b[0] <= a[1])

