"""Comparing candidates on paired seeds: the one interval rule (pure; numpy and scipy only).

Everything that says whether one Δτ candidate is worse than, equivalent to, or not separable
from another comes from here: the race's looks (:mod:`adrl.sweep.decide.race`), the report's
``tied with`` and the method table's tied columns (:mod:`adrl.report.analysis`). A comparison
is always *paired*: ``diffs[i]`` is leader − candidate on seed i (both trained that seed).

The pieces, bottom to top:

- :func:`paired_test`: mean, spread and the two one-sided p-values of a paired difference
  against the indifference margin ε — "worse by more than ε" (drop) and "within ε" (settle,
  i.e. non-inferiority: the candidate is not more than ε behind).
- :func:`spent` and :func:`sequential_levels`: how a race's error budget α is spread over its
  looks, by a Lan–DeMets spending function of the information fraction t (seeds seen / seeds
  at most, times the budget fraction for a mid-budget rung). ``pocock`` (the race's default,
  ``adrl.sweep.decide.settings.RaceSettings.spending``) spends α · ln(1 + (e − 1) t): early
  looks get enough α to drop clear losers before they cost seeds. ``obf`` (O'Brien–Fleming type)
  spends 2 − 2Φ(z_{1−α/2} / √t): little at early looks, most at the last. The looks at the
  full budget see nested seed sets of the same statistic, so their boundaries are computed
  jointly (:func:`group_sequential_bounds`, the recursive numerical integration of Armitage,
  McPherson & Rowe). A mid-budget look measures another statistic (a score half-way through
  training), so it spends its increment alone (a union bound), which is safe whatever its
  correlation with the end. ``bonferroni`` is the even split α / n_looks.
- :func:`holm`: Holm's step-down over the comparisons of one look, each step at the
  sequential level of α / (comparisons not yet rejected).
- :func:`plausible_set`: one look at the full budget (what the report uses when there was no
  race): leader, and per other candidate "worse" / "equivalent" / "not separable".

Guarantee (``holm=True``): for a fixed leader, the chance that a look wrongly drops any
candidate that is within ε of it — or wrongly settles one that is more than ε behind — is at
most the α that look spends; summed over the looks, at most α for the whole race
(family-wise over the candidates). The leader itself is picked from the data (highest score),
which makes the comparisons against it slightly optimistic; the calibration bench
(``benchmarks/bench_race.py``) measures what that costs in coverage.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Hashable, Mapping, Sequence
from dataclasses import dataclass
from typing import TypeVar

import numpy as np

K = TypeVar("K", bound=Hashable)  # a candidate's key (Δτ, or a method's name)
SPENDING = ("obf", "pocock", "bonferroni")
MAX_SEEDS_ESTIMATE = 10_000  # "more than this many seeds" is reported as such
_Z_CAP = 12.0  # a boundary for a look that spends nothing: never crossed (p ≈ 2e-33)


# ---------------------------------------------------------------------------- one comparison
@dataclass(frozen=True)
class PairedTest:
    """A paired difference (leader − candidate) on ``n`` seeds against margin ε.

    Attributes:
        n: paired seeds.
        diff: mean difference.
        sd: standard deviation of the differences (ddof = 1; 0 when all equal).
        p_drop: one-sided p-value of "the candidate trails by more than ε" (H0: δ ≤ ε).
        p_settle: one-sided p-value of "the candidate is within ε" (H0: δ ≥ ε).
    """

    n: int
    diff: float
    sd: float
    p_drop: float
    p_settle: float
    df: int = 0

    def bounds(self, level: float) -> tuple[float, float]:
        """One-sided (1 − level) lower and upper bounds of the mean difference."""
        if self.n < 2:
            return -math.inf, math.inf
        half = _t_quantile(level, self.df or self.n - 1) * self.sd / math.sqrt(self.n)
        return self.diff - half, self.diff + half


def paired_test(diffs: Sequence[float] | np.ndarray, epsilon: float) -> PairedTest:
    """Student's t on paired differences, both one-sided directions against ε.

    Identical differences (sd = 0) are exact: a mean above ε is shown worse (p_drop = 0),
    one at or below ε is shown within ε (p_settle = 0; two candidates with exactly equal
    scores are equivalent even at ε = 0). Fewer than two differences show nothing (p = 1).
    """

    x = np.asarray(diffs, dtype=float)
    n = int(x.size)
    if n < 2:
        return PairedTest(n, float(x.mean()) if n else math.nan, math.nan, 1.0, 1.0)
    return _t_test(n, float(x.mean()), float(x.std(ddof=1)), n - 1, epsilon)


def _t_test(n: int, d: float, sd: float, df: int, epsilon: float) -> PairedTest:
    from scipy.stats import t as student_t

    if sd == 0.0:
        return PairedTest(n, d, 0.0, 0.0 if d > epsilon else 1.0,
                          0.0 if d <= epsilon else 1.0, df)
    se = sd / math.sqrt(n)
    return PairedTest(n, d, sd, float(student_t.sf((d - epsilon) / se, df)),
                      float(student_t.sf((epsilon - d) / se, df)), df)


def pooled_tests(scores: Mapping[K, Sequence[float]], leader: K, epsilon: float,
                 homogeneity: float) -> dict[K, PairedTest] | None:
    """Every candidate against the leader with one variance pooled over a two-way layout.

    Seeds are blocks: y_ci = μ_c + β_i + e_ci with one error variance σ² for every candidate
    (``scores[c][i]`` is candidate c on the i-th common seed; all of equal length n). σ² is
    the residual mean square with (K − 1)(n − 1) degrees of freedom, and each difference
    leader − c has standard deviation √(2σ²) — far more degrees of freedom than one pair's
    n − 1 when seeds are few. Pooling is valid only if the candidates' errors are alike, so
    it is used only when Bartlett's test of equal variances of the differences leader − c
    does not reject at ``homogeneity`` (and every candidate and difference varies at all);
    otherwise None (test per pair).

    Returns:
        candidate → its test against the leader, or None where pooling is not justified.
    """
    from scipy.stats import bartlett

    keys = list(scores)
    y = np.asarray([scores[k] for k in keys], dtype=float)  # (K, n)
    k_, n = y.shape
    if k_ < 3 or n < 2:
        return None
    lead = y[keys.index(leader)]
    diffs = np.delete(lead - y, keys.index(leader), axis=0)  # (K − 1, n): leader − c
    if np.any(np.ptp(y, axis=1) == 0.0) or np.any(np.ptp(diffs, axis=1) == 0.0):
        return None  # a candidate (or a difference) without spread, e.g. an exact optimum
    # The model says every difference leader − c has variance 2σ²: check that on the
    # differences themselves (two-way residuals would smear one wild candidate's noise over
    # every row through the seed means, and hide it).
    if n >= 3 and float(bartlett(*diffs).pvalue) < homogeneity:
        return None
    resid = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()
    df = (k_ - 1) * (n - 1)
    sigma2 = float((resid ** 2).sum()) / df
    return {c: _t_test(n, float(np.mean(lead - y[i])), math.sqrt(2.0 * sigma2), df, epsilon)
            for i, c in enumerate(keys) if c != leader}


def paired_bounds(diffs: Sequence[float], alpha: float) -> tuple[float, float]:
    """One-sided (1 − α) lower and upper confidence bounds of the mean paired difference.

    Student's t with n − 1 degrees of freedom: mean ∓ t_{1−α, n−1} · sd / √n (sd with
    ddof = 1). Identical differences (sd = 0) give the mean as both bounds.
    """
    x = np.asarray(diffs, dtype=float)
    if x.size < 2:
        raise ValueError("a paired bound needs at least two differences")
    return paired_test(x, 0.0).bounds(alpha)


@functools.lru_cache(maxsize=4096)
def _t_quantile(level: float, df: int) -> float:
    from scipy.stats import t as student_t

    return float(student_t.isf(level, df))


# ---------------------------------------------------------------------------- α over looks
def spent(t: float, alpha: float, kind: str = "obf") -> float:
    """Cumulative α a spending function has spent by information fraction ``t`` ∈ [0, 1].

    ``obf``: 2 − 2Φ(z_{1−α/2} / √t) (Lan & DeMets 1983, O'Brien–Fleming type);
    ``pocock``: α · ln(1 + (e − 1) t) (Lan–DeMets, Pocock type). Both reach α at t = 1.
    """
    from scipy.stats import norm

    if kind not in SPENDING[:2]:
        raise ValueError(f"spending={kind!r} has no spending function; one of {SPENDING[:2]}")
    if t <= 0.0:
        return 0.0
    t = min(t, 1.0)
    if kind == "obf":
        return float(2.0 * norm.sf(norm.isf(alpha / 2.0) / math.sqrt(t)))
    return float(alpha * math.log(1.0 + (math.e - 1.0) * t))


def group_sequential_bounds(infos: Sequence[float], cumulative: Sequence[float]
                            ) -> tuple[float, ...]:
    """One-sided z boundaries c_k with P_H0(Z_j < c_j for j < k, Z_k ≥ c_k) = A_k − A_{k−1}.

    Z_k = S(t_k) / √t_k for a standard Brownian motion S (nested samples of one statistic).
    Computed by recursive numerical integration on a fixed grid (deterministic: the same
    inputs give the same boundaries on any machine).

    Args:
        infos: information fractions, strictly increasing, in (0, 1].
        cumulative: α spent by each look, non-decreasing (A_k).

    Returns:
        (c_1, …, c_K); a look that spends nothing gets a boundary of 12 (never crossed).
    """
    from scipy.optimize import brentq
    from scipy.stats import norm

    t = [float(x) for x in infos]
    if any(b <= a for a, b in itertools.pairwise(t)) or not t or t[0] <= 0.0:
        raise ValueError(f"information fractions {t} must increase strictly from > 0")
    h = 0.0025
    grid = np.arange(-10.0, 10.0 + h / 2, h) * math.sqrt(t[-1])
    weights = np.full(grid.size, h)
    weights[[0, -1]] = h / 2  # trapezoid rule
    bounds: list[float] = []
    density: np.ndarray | None = None  # sub-density of S(t_{k−1}) on paths not yet stopped
    prev_t, prev_a = 0.0, 0.0
    for tk, ak in zip(t, cumulative, strict=True):
        step = float(ak) - prev_a
        sigma = math.sqrt(tk - prev_t)

        def crossing(b: float, s: float = sigma, g: np.ndarray | None = density) -> float:
            # P(not stopped before, and S(t_k) ≥ b): over the surviving paths' density.
            if g is None:
                return float(norm.sf(b / s))
            return float(np.sum(weights * g * norm.sf((b - grid) / s)))

        if step <= 1e-15:
            c = _Z_CAP
        else:
            hi = _Z_CAP * math.sqrt(tk)
            c = (_Z_CAP if crossing(hi) >= step
                 else brentq(lambda b, a=step: crossing(b) - a, -hi, hi, xtol=1e-10)
                 / math.sqrt(tk))
        bounds.append(float(c))
        # The density at t_k of the paths still running: convolve, then cut at the boundary.
        if density is None:
            full = norm.pdf(grid / sigma) / sigma
        else:
            half = math.ceil(8.0 * sigma / h)  # odd, centred kernel: 'same' stays aligned
            kernel = norm.pdf(np.arange(-half, half + 1) * h / sigma) / sigma * h
            full = np.convolve(density, kernel, mode="same")
        density = np.where(grid < c * math.sqrt(tk), full, 0.0)
        prev_t, prev_a = tk, prev_a + step
    return tuple(bounds)


@dataclass(frozen=True)
class LookPlan:
    """A look the race can take: ``final`` looks are at the full budget (nested seed sets)."""

    info: float
    final: bool


@functools.lru_cache(maxsize=1024)
def sequential_levels(plan: tuple[LookPlan, ...], alpha: float, kind: str = "obf"
                      ) -> tuple[float, ...]:
    """Each look's nominal one-sided level, so that all looks together spend ``alpha``.

    Args:
        plan: the race's looks in order (their information fractions, the last one 1).
        alpha: the error budget (1 − confidence), or a Holm share of it.
        kind: ``obf``, ``pocock`` or ``bonferroni`` (α / number of looks at each).

    Returns:
        One nominal level per look: a one-sided p-value below it rejects at that look.
    """
    from scipy.stats import norm

    if kind == "bonferroni":
        return tuple(alpha / len(plan) for _ in plan)
    levels: list[float] = [0.0] * len(plan)
    mid = [i for i, p in enumerate(plan) if not p.final]
    spent_mid = 0.0
    for i in mid:  # a mid-budget look spends its increment alone (union bound)
        a = spent(plan[i].info, alpha, kind)
        levels[i] = max(a - spent_mid, 0.0)
        spent_mid = max(spent_mid, a)
    finals = [i for i, p in enumerate(plan) if p.final]
    if finals:
        infos = [plan[i].info for i in finals]
        cumulative = [max(spent(x, alpha, kind) - spent_mid, 0.0) for x in infos]
        for i, c in zip(finals, group_sequential_bounds(infos, cumulative), strict=True):
            levels[i] = float(norm.sf(c))
    return tuple(levels)


# ---------------------------------------------------------------------------- one look
def holm(pvalues: Mapping[K, float], level: Callable[[float], float], alpha: float) -> set[K]:
    """Holm's step-down: the keys whose nulls are rejected.

    The smallest p-value is tested at ``level(α / m)``, the next at ``level(α / (m − 1))``, …,
    stopping at the first that fails (ties in p broken by key order, so the set is the same
    for any insertion order). ``level`` maps a share of α to this look's nominal level.
    """
    order = sorted(pvalues, key=lambda k: (pvalues[k], repr(k)))
    m = len(order)
    out: set[K] = set()
    for i, k in enumerate(order):
        if pvalues[k] > level(alpha / (m - i)):
            break
        out.add(k)
    return out


def seeds_for_margin(diff: float, sd: float, epsilon: float, level: float) -> int | None:
    """The fewest paired seeds whose bound would clear ε at a difference ``diff`` and ``sd``.

    Solves t_{1−level, n−1} · sd / √n < |diff − ε| for n (the comparison then ends in "drop"
    if diff > ε, else in "settle"). None when diff == ε (no number of seeds separates them);
    ``MAX_SEEDS_ESTIMATE + 1`` when more than that would be needed.
    """
    gap = abs(diff - epsilon)
    if gap == 0.0 or not math.isfinite(gap) or not math.isfinite(sd):
        return None
    if sd == 0.0:
        return 2
    n = np.arange(2, MAX_SEEDS_ESTIMATE + 1)
    ok = np.nonzero(_t_quantiles(level) * sd / np.sqrt(n) < gap)[0]
    return int(n[ok[0]]) if ok.size else MAX_SEEDS_ESTIMATE + 1


@functools.lru_cache(maxsize=64)
def _t_quantiles(level: float) -> np.ndarray:
    """t_{1−level, n−1} for n = 2 … MAX_SEEDS_ESTIMATE."""
    from scipy.stats import t as student_t

    return student_t.isf(level, np.arange(1, MAX_SEEDS_ESTIMATE))


# ---------------------------------------------------------------------------- the verdicts
VERDICTS = ("worse", "equivalent", "not separable")


@dataclass(frozen=True)
class Verdict:
    """What one look says of a candidate against the leader (``test`` on their paired seeds)."""

    verdict: str
    test: PairedTest
    lo: float
    hi: float


def plausible_set(scores: Mapping[K, Mapping[int, float]], leader: K,
                  epsilon: float, alpha: float) -> dict[K, Verdict]:
    """One look at the full budget: every other candidate against ``leader``.

    Paired on the seeds both have; Holm over the candidates at level α for "worse by more than
    ε" and, apart, for "within ε" (each a family-wise guarantee over the candidates).

    Args:
        scores: candidate → seed → score (the report's seed scores at the budget).
        leader: the best candidate (the report's ranking rule picks it).
        epsilon: indifference margin in score units.
        alpha: 1 − confidence.

    Returns:
        candidate → its verdict; the plausible set is the leader and every candidate not
        ``worse``.
    """
    tests: dict[K, PairedTest] = {}
    for c, by_seed in scores.items():
        if c == leader:
            continue
        common = sorted(set(by_seed) & set(scores[leader]))
        tests[c] = paired_test([scores[leader][s] - by_seed[s] for s in common], epsilon)
    drops = holm({c: t.p_drop for c, t in tests.items()}, lambda a: a, alpha)
    settles = holm({c: t.p_settle for c, t in tests.items() if c not in drops}, lambda a: a,
                   alpha)
    out = {}
    for c, t in tests.items():
        v = "worse" if c in drops else "equivalent" if c in settles else "not separable"
        lo, hi = t.bounds(alpha)
        out[c] = Verdict(v, t, lo, hi)
    return out
