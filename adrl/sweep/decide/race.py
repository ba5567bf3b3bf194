"""The race: a synchronous, seed-adaptive elimination of Δτ candidates (pure; no Ray, no Optuna).

Everything here is a pure function of (race settings, candidates, seed ids, stored returns): the
sweep calls :func:`run_race` after every round of training, the benchmark calls it on stored
full-grid curves, and both get the same decisions, whatever the worker count or timing.

How a race proceeds (``RaceSettings`` holds the knobs)::

    stage 0: every candidate gets seed block 0 (``seeds_min`` seeds)
      for each rung (fractions of the budget, e.g. 0.5, 1.0):
        every live member trains its block up to the rung          ← one round of Tune trials
        look: the leader (highest mean score) is compared with each live member, paired on the
              seeds both have; a member whose paired difference to the leader exceeds
              ``epsilon`` with confidence is dropped (never Δτ=0 before the last rung)
      at the last rung a member whose difference is below ``epsilon`` with confidence is
      *settled* (within ε of the leader); the others are *contested*
    stage j ≥ 1: the leader and the contested candidates get block j (``seeds_step`` more
      seeds), trained straight to the end of the budget, and are looked at there again
    stop: when no candidate is contested (decisive), one candidate is left, no contested
      comparison could close within ``seeds_max`` seeds at its current estimates (futility),
      or the seed blocks are spent (not decisive: the answer says how many seeds would do)

Why later blocks skip the early rungs: after stage 0 every contested candidate has been seen
at the full budget, where the answer is asked; dropping one at a later block's mid-budget rung
would overrule that with partial-budget data (a slow learner that is as good at the end, like
toy-tradeoff's Δτ = 4, was dropped that way in the calibration bench). It also makes fewer
looks, so each gets a larger share of α.

A *look* is one (stage, rung) decision. Each comparison at a look is a one-sided paired t-test
(Holm's step-down over the look's candidates, ``holm``) at that look's nominal level, with
``α = 1 − confidence`` spread over every look the race can take
(``n_looks = n_rungs + n_stages − 1``) by ``spending``: Lan–DeMets Pocock-type spending by
default, O'Brien–Fleming-type or the even Bonferroni split α / n_looks on request
(:func:`adrl.compare.sequential_levels`). So for any pair the chance that the race ever
wrongly drops a candidate that is within ε of the leader is at most α.

A seed's score at a rung is :func:`adrl.results.seed_score` (mean of its last ``window``
evaluations up to the rung), the same rule the report uses at the end of the budget.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adrl.compare import (
    MAX_SEEDS_ESTIMATE,
    SPENDING,
    LookPlan,
    PairedTest,
    holm,
    paired_bounds,
    paired_test,
    pooled_tests,
    seeds_for_margin,
    sequential_levels,
)
from adrl.errors import ConfigError
from adrl.results import answer_text, interquartile_mean, rank_candidates, seed_score

__all__ = ["MAX_SEEDS_ESTIMATE", "paired_bounds", "seeds_for_margin"]  # re-exported
# Bartlett's p below which the look's spreads count as unlike (no pooling): a liberal bar, so
# pooling needs data that look alike rather than data that merely fail to look different.
POOL_HOMOGENEITY = 0.2

# Candidates are keyed by Δτ (None for algorithms without an auxiliary task).
Candidate = int | None
# Stored returns: candidate → seed → step → evaluation return (seed-level return_mean).
Curves = Mapping[Candidate, Mapping[int, Mapping[int, float]]]


@dataclass(frozen=True)
class RaceSettings:
    """The race's knobs, validated once (spec key ``pruner: {type: race, ...}``).

    Attributes:
        rungs: ascending budget fractions in (0, 1], the last one 1.0.
        confidence: 1 − α over all looks (e.g. 0.95).
        epsilon: indifference margin in score units (return): a candidate within ε of the
            leader counts as just as good.
        seeds_min: seeds in the first block (≥ 2: a paired test needs two differences).
        seeds_step: seeds in every later block (≥ 1).
        seeds_max: seeds a candidate may get in all (≥ seeds_min).
        window: evaluations averaged into a seed's score (None: those in the last 10 % of
            the budget, at least 1).
        protect: the candidate never dropped before the last rung (the report's reference).
        futility: give a contested candidate more seeds only while its comparison with the
            leader could close within ``seeds_max`` paired seeds at the current estimates
            (otherwise it stays plausible and the race stops spending on it).
        futility_min_seeds: futility may stop a comparison only once it has this many
            paired seeds (None: ``seeds_min``, i.e. from the first look on; the rough 3-seed
            spread is handled by ``futility_spread``).
        spending: how α is spread over the looks (:mod:`adrl.compare`): ``pocock`` (the
            default: Lan–DeMets Pocock type, the calibration's choice: early looks get enough
            α to drop clear losers before they cost seeds), ``obf`` (O'Brien–Fleming type:
            little early, most at the last look; more power at the end, more spend) or
            ``bonferroni`` (α / n_looks at every look).
        holm: Holm's step-down over the comparisons of one look (family-wise over the
            candidates); False tests each comparison at the look's level (per pair).
        futility_spread: the spread futility judges a comparison by: ``lower`` (default) its
            90 % lower confidence bound, so futility gives up only when even a smaller spread
            than seen could not close the comparison within ``seeds_max`` — a 3-seed spread is
            rough, and a clear loser keeps getting the seeds that drop it; ``point`` the
            spread as seen.
        epsilon_fraction: ε as a fraction of the group's score scale (spec ``epsilon: 2%``;
            :meth:`adrl.sweep.spec.SweepSpec.race_for` resolves it per group into
            ``epsilon``); None: ``epsilon`` is in return units as given.
        pool: pool the error variance over the look's candidates (seeds as blocks, a
            two-way layout; :func:`adrl.compare.pooled_tests`) where Bartlett's test finds
            their spreads alike; otherwise, and with False, each pair's own spread.
    """

    rungs: tuple[float, ...] = (0.5, 1.0)
    confidence: float = 0.95
    epsilon: float = 0.0
    seeds_min: int = 3
    seeds_step: int = 2
    seeds_max: int = 3
    window: int | None = None
    protect: Candidate = 0
    futility: bool = True
    futility_min_seeds: int | None = None
    spending: str = "pocock"
    holm: bool = True
    pool: bool = True
    epsilon_fraction: float | None = None
    futility_spread: str = "lower"

    def __post_init__(self) -> None:
        r = self.rungs
        if not r or any(not 0.0 < f <= 1.0 for f in r) or list(r) != sorted(set(r)) \
                or r[-1] != 1.0:
            raise ConfigError(f"pruner.rungs={list(r)} must be ascending fractions in (0, 1] "
                              "ending with 1.0")
        if not 0.5 <= self.confidence < 1.0:
            raise ConfigError(f"pruner.confidence={self.confidence} must be in [0.5, 1)")
        if not (math.isfinite(self.epsilon) and self.epsilon >= 0.0):
            raise ConfigError(f"pruner.epsilon={self.epsilon} must be a number >= 0")
        if self.seeds_min < 2:
            raise ConfigError(f"pruner.seeds_min={self.seeds_min} must be >= 2 "
                              "(a paired test needs two seeds)")
        if self.seeds_step < 1:
            raise ConfigError(f"pruner.seeds_step={self.seeds_step} must be >= 1")
        if self.seeds_max < self.seeds_min:
            raise ConfigError(f"pruner.seeds_max={self.seeds_max} must be >= "
                              f"seeds_min={self.seeds_min}")
        if self.window is not None and self.window < 1:
            raise ConfigError(f"score.window={self.window} must be >= 1")
        if self.spending not in SPENDING:
            raise ConfigError(f"pruner.spending={self.spending!r} must be one of "
                              f"{list(SPENDING)}")
        if self.futility_spread not in ("lower", "point"):
            raise ConfigError(f"pruner.futility_spread={self.futility_spread!r} must be "
                              "'lower' or 'point'")
        if self.futility_min_seeds is not None and not \
                2 <= self.futility_min_seeds <= self.seeds_max:
            raise ConfigError(f"pruner.futility_min_seeds={self.futility_min_seeds} must be "
                              f"in [2, seeds_max={self.seeds_max}]")

    @property
    def n_stages(self) -> int:
        """Seed blocks a candidate can get: the first, then ``seeds_step`` at a time."""
        return 1 + math.ceil((self.seeds_max - self.seeds_min) / self.seeds_step)

    @property
    def n_looks(self) -> int:
        """Every look the race can take: each rung of stage 0, the last rung of later stages."""
        return len(self.rungs) + self.n_stages - 1

    @property
    def alpha(self) -> float:
        """The race's error budget, 1 − confidence, spread over its looks."""
        return 1.0 - self.confidence

    @property
    def min_seeds_for_futility(self) -> int:
        return self.futility_min_seeds if self.futility_min_seeds is not None else \
            self.seeds_min

    def look_plan(self, blocks: Sequence[Sequence[int]]) -> tuple[LookPlan, ...]:
        """Every look the race can take on these seed blocks, with its information fraction.

        Stage 0 looks at each rung (information: its seeds / all seeds × the rung's budget
        fraction); stage j ≥ 1 at the full budget only (its cumulative seeds / all seeds).
        """
        sizes = np.cumsum([len(b) for b in blocks])
        n_all = float(sizes[-1])
        plan = [LookPlan(sizes[0] / n_all * f, f == self.rungs[-1]) for f in self.rungs]
        plan += [LookPlan(n / n_all, True) for n in sizes[1:]]
        return tuple(plan)


def parse_race(args: Mapping[str, Any], n_seeds: int, window: int | None = None) -> RaceSettings:
    """Race settings from the spec's ``pruner`` arguments.

    Args:
        args: ``pruner`` mapping less ``type`` (rungs, confidence, epsilon, seeds_min,
            seeds_step, seeds_max).
        n_seeds: seeds the spec's profile lists (the default and the cap of ``seeds_max``).
        window: the spec's ``score.window``.

    Raises:
        ConfigError: naming ``pruner.<key>``.
    """
    allowed = {"rungs", "confidence", "epsilon", "seeds_min", "seeds_step", "seeds_max",
               "futility", "futility_min_seeds", "futility_spread", "spending", "holm", "pool"}
    bad = sorted(set(args) - allowed)
    if bad:
        raise ConfigError(f"spec key 'pruner.{bad[0]}' is unknown for the race; "
                          f"allowed {sorted(allowed)}")

    def number(key: str, default: float) -> float:
        value = args.get(key, default)
        if key == "epsilon" and isinstance(value, str):
            return 0.0  # a fraction of the scale (below), resolved per group
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"spec key 'pruner.{key}'={value!r} must be a number")
        return float(value)

    def integer(key: str, default: int) -> int:
        value = args.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"spec key 'pruner.{key}'={value!r} must be an integer")
        return value

    rungs = args.get("rungs", [0.5, 1.0])
    if not isinstance(rungs, (list, tuple)) or not all(
            isinstance(f, (int, float)) and not isinstance(f, bool) for f in rungs):
        raise ConfigError(f"spec key 'pruner.rungs'={rungs!r} must be a list of fractions")
    seeds_max = integer("seeds_max", n_seeds)
    if seeds_max > n_seeds:
        raise ConfigError(f"spec key 'pruner.seeds_max'={seeds_max} must be <= the profile's "
                          f"seeds ({n_seeds})")
    seeds_min = integer("seeds_min", min(3, seeds_max))
    return RaceSettings(
        rungs=tuple(float(f) for f in rungs), confidence=number("confidence", 0.95),
        epsilon=number("epsilon", 0.0), seeds_min=seeds_min,
        seeds_step=integer("seeds_step", max(1, min(seeds_min, seeds_max - seeds_min) or 1)),
        seeds_max=seeds_max, window=window, futility=_flag("futility", args),
        futility_min_seeds=(None if args.get("futility_min_seeds") is None
                            else integer("futility_min_seeds", 0)),
        spending=str(args.get("spending", "pocock")), holm=_flag("holm", args),
        pool=_flag("pool", args), futility_spread=str(args.get("futility_spread", "lower")),
        epsilon_fraction=_fraction(args.get("epsilon", DEFAULT_EPSILON)))


# ε when a spec names none: 2 % of the group's score scale (delay-free − random return, from
# the paper's references or a toy's exact solver), so "as good" means the same on Ant as on
# Pendulum; a spec gives return units (epsilon: 5) or another share (epsilon: 1%).
DEFAULT_EPSILON = "2%"


def _fraction(value: Any) -> float | None:
    """``"2%"`` → 0.02; a number (return units) → None."""
    if not isinstance(value, str):
        return None
    text = value.strip()
    try:
        if not text.endswith("%"):
            raise ValueError(text)
        frac = float(text[:-1]) / 100.0
    except ValueError:
        raise ConfigError(f"spec key 'pruner.epsilon'={value!r} must be a number (return "
                          "units) or a percentage of the score scale, e.g. 2%") from None
    if not (math.isfinite(frac) and 0.0 <= frac < 1.0):
        raise ConfigError(f"spec key 'pruner.epsilon'={value!r} must be in [0%, 100%)")
    return frac


def _flag(key: str, args: Mapping[str, Any]) -> bool:
    value = args.get(key, True)
    if not isinstance(value, bool):
        raise ConfigError(f"spec key 'pruner.{key}'={value!r} must be true or false")
    return value


# ---------------------------------------------------------------------------- schedule facts
def seed_blocks(settings: RaceSettings, seeds: Sequence[int]) -> list[tuple[int, ...]]:
    """The seed ids of each block: ``seeds_min`` first, then ``seeds_step`` at a time."""
    pool = list(seeds)[: settings.seeds_max]
    blocks = [tuple(pool[: settings.seeds_min])]
    for start in range(settings.seeds_min, len(pool), settings.seeds_step):
        blocks.append(tuple(pool[start: start + settings.seeds_step]))
    return blocks


def rung_steps(settings: RaceSettings, eval_steps: Sequence[int]) -> list[int]:
    """Each rung's env step: the first evaluation at or after its fraction of the budget."""
    total = eval_steps[-1]
    out: list[int] = []
    for f in settings.rungs:
        step = next(s for s in eval_steps if s >= f * total - 1e-9)
        if out and step == out[-1]:
            raise ConfigError(f"pruner.rungs: fraction {f} falls on the same evaluation "
                              f"(step {step}) as the rung before; space them out")
        out.append(step)
    return out


def score_window(settings: RaceSettings, eval_steps: Sequence[int]) -> int:
    """Evaluations per score: ``window``, else those in the last 10 % of the budget (≥ 1)."""
    if settings.window is not None:
        return settings.window
    total = eval_steps[-1]
    return max(1, sum(1 for s in eval_steps if s > 0.9 * total))


# ---------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Segment:
    """A segment of training the race needs next: ``seeds`` (one seed block, or one seed of it)
    of candidate ``aux`` from env step ``start`` to ``stop``."""

    aux: Candidate
    block: int
    seeds: tuple[int, ...]
    start: int
    stop: int


@dataclass(frozen=True)
class Look:
    """One comparison at a look: candidate vs the leader, paired on ``n`` seeds.

    ``diff`` is the mean of (leader − candidate) scores and ``sd`` their standard deviation
    (ddof = 1); ``lo``/``hi`` the one-sided bounds of ``diff`` at the look's level; ``verdict``
    is "drop", "settle" (within ε), "keep" or "protected".
    """

    stage: int
    rung: int
    step: int
    aux: Candidate
    leader: Candidate
    n: int
    diff: float
    lo: float
    hi: float
    verdict: str
    sd: float = math.nan


@dataclass(frozen=True)
class RaceResult:
    """Where the race stands: work still to do, or the answer.

    Attributes:
        pending: training needed before the next look (empty when finished).
        finished: no more looks will be taken.
        best: the leader at the last look (highest IQM of its seeds' scores, the report's
            rule; ties to the smaller Δτ).
        plausible: candidates not dropped (the set the data cannot separate from the best).
        decisive: one plausible candidate, or all of them settled within ε of the best.
        dropped: candidate → (stage, rung step) of the look that dropped it.
        seeds_used: candidate → seed ids it trained (any part of the budget).
        env_steps: candidate → env steps it trained (all its seeds).
        full_grid_steps: candidates × seeds_max × budget.
        block_reached: (candidate, block) → the last env step trained.
        looks: every comparison taken, in order.
        seeds_needed: when not decisive, about how many paired seeds per candidate would
            settle every contested comparison at the current estimates (None if unknown,
            ``MAX_SEEDS_ESTIMATE`` + 1 for "more than that").
        scores: candidate → IQM of its seeds' scores at the last rung.
        settled: plausible candidates shown within ε of the best ("equivalent").
        seeds_needed_by: per open comparison (candidate vs the best), about how many paired
            seeds would close it (None: no number would, at the current difference).
    """

    pending: tuple[Segment, ...]
    finished: bool
    best: Candidate
    plausible: tuple[Candidate, ...]
    decisive: bool
    dropped: dict[Candidate, tuple[int, int]]
    seeds_used: dict[Candidate, tuple[int, ...]]
    env_steps: dict[Candidate, int]
    full_grid_steps: int
    block_reached: dict[tuple[Candidate, int], int]
    looks: tuple[Look, ...] = ()
    seeds_needed: int | None = None
    scores: dict[Candidate, float] = field(default_factory=dict)
    settled: tuple[Candidate, ...] = ()
    seeds_needed_by: dict[Candidate, int | None] = field(default_factory=dict)

    @property
    def open(self) -> tuple[Candidate, ...]:
        """Plausible candidates neither the best nor shown within ε of it (not separable)."""
        return tuple(c for c in self.plausible if c != self.best and c not in self.settled)

    @property
    def spend(self) -> float:
        """Env steps trained as a fraction of the full grid."""
        return sum(self.env_steps.values()) / max(self.full_grid_steps, 1)


# ---------------------------------------------------------------------------- the race
def run_race(settings: RaceSettings, candidates: Sequence[Candidate], seeds: Sequence[int],
             eval_steps: Sequence[int], curves: Curves,
             failed: frozenset[Candidate] = frozenset()) -> RaceResult:
    """Replay the race on the returns stored so far; stop at the first look lacking data.

    Args:
        settings: validated race settings.
        candidates: Δτ candidates, ascending.
        seeds: the spec's seed ids (blocks are cut from its first ``seeds_max``).
        eval_steps: every evaluation step of a trial, ascending (the last is the budget).
        curves: returns stored so far; extra data (e.g. a full grid) is simply not used.
        failed: candidates whose training failed for good (treated as dropped).

    Returns:
        The race's state: ``pending`` work if a look lacks data, else the answer.
    """
    cands = list(candidates)
    blocks = seed_blocks(settings, seeds)
    rungs = rung_steps(settings, eval_steps)
    window = score_window(settings, eval_steps)
    plan = settings.look_plan(blocks)
    total = eval_steps[-1]

    def level(look: int, share: float) -> float:
        """The nominal one-sided level of look ``look`` for an error budget ``share``."""
        return sequential_levels(plan, share, settings.spending)[look]

    dropped: dict[Candidate, tuple[int, int]] = {c: (-1, 0) for c in cands if c in failed}
    settled: set[Candidate] = set()
    assigned: dict[Candidate, list[int]] = {c: [] for c in cands}
    reached: dict[tuple[Candidate, int], int] = {}
    looks: list[Look] = []
    latest: dict[Candidate, Look] = {}  # each candidate's latest comparison with a leader
    leader: Candidate = None if failed >= set(cands) else cands[0]
    contested: list[Candidate] = []
    members = [c for c in cands if c not in dropped]
    last_level = level(len(plan) - 1, settings.alpha)  # where an open comparison would close

    def has(c: Candidate, seed: int, upto: int) -> bool:
        steps = curves.get(c, {}).get(seed, {})
        return all(s in steps for s in eval_steps if s <= upto)

    def score(c: Candidate, seed: int, at: int) -> float:
        steps = curves[c][seed]
        upto = [s for s in eval_steps if s <= at]
        return seed_score([steps[s] for s in upto], window)

    def seeds_at(c: Candidate, at: int) -> list[int]:
        return [s for b in assigned[c] if reached.get((c, b), 0) >= at for s in blocks[b]]

    def mean_score(c: Candidate, at: int) -> float:
        # The report's ranking rule (IQM of the seeds' scores; the plain mean below 4 seeds).
        ss = seeds_at(c, at)
        return float(interquartile_mean(np.array([score(c, s, at) for s in ss]))) if ss \
            else -math.inf

    def tests_at(live: Sequence[Candidate], at: int) -> dict[Candidate, PairedTest]:
        # Each live candidate against the leader on the seeds both trained up to ``at``:
        # one pooled variance where the look's spreads are alike, else each pair's own.
        others = [c for c in live if c != leader]
        if settings.pool:
            common = sorted(set.intersection(*(set(seeds_at(c, at)) for c in [leader, *others])))
            pooled = pooled_tests({c: [score(c, s, at) for s in common]
                                   for c in [leader, *others]}, leader, settings.epsilon,
                                  POOL_HOMOGENEITY) if others else None
            if pooled is not None:
                return pooled
        out = {}
        for c in others:
            common = sorted(set(seeds_at(leader, at)) & set(seeds_at(c, at)))
            out[c] = paired_test([score(leader, s, at) - score(c, s, at) for s in common],
                                 settings.epsilon)
        return out

    def result(pending: tuple[Segment, ...], finished: bool) -> RaceResult:
        plausible = tuple(c for c in cands if c not in dropped)
        last = rungs[-1]
        used = {c: tuple(s for b in assigned[c] for s in blocks[b]) for c in cands}
        steps = {c: sum(reached.get((c, b), 0) * len(blocks[b]) for b in assigned[c])
                 for c in cands}
        scores = {c: mean_score(c, last) for c in cands if seeds_at(c, last)}
        # Decisive: every plausible candidate but the leader was shown within ε of it (a
        # candidate the race stopped spending on by futility is still open).
        open_ = [c for c in plausible if c != leader and c not in settled]
        decisive = finished and bool(plausible) and not open_
        needed_by = {} if (decisive or not finished) else {
            c: _needed(latest[c], settings.epsilon, last_level) for c in open_ if c in latest}
        needed = None if not needed_by or any(n is None for n in needed_by.values()) else max(
            n for n in needed_by.values() if n is not None)
        return RaceResult(pending, finished, leader, plausible, decisive, dict(dropped), used,
                          steps, len(cands) * settings.seeds_max * total, dict(reached),
                          tuple(looks), needed, scores,
                          tuple(c for c in plausible if c in settled and c != leader),
                          needed_by)

    if len(cands) == 1 and not dropped:
        # Nothing to race: a lone configuration (a baseline, or one Δτ) is a table row,
        # measured on every seed block like the rows it is compared with. Its blocks are
        # independent, so they all train at once, straight to the end.
        (lone,) = cands
        missing = [b for b, seeds_b in enumerate(blocks) if not all(has(lone, s, total)
                                                                  for s in seeds_b)]
        if missing:
            return result(tuple(Segment(lone, b, blocks[b], 0, total) for b in missing),
                          finished=False)
        assigned[lone] = list(range(len(blocks)))
        reached.update({(lone, b): total for b in assigned[lone]})
        return result((), finished=True)

    for stage in range(len(blocks)):
        block = stage  # stage j races seed block j
        for c in members:
            if block not in assigned[c]:
                assigned[c].append(block)
        # Stage 0 looks at every rung; later blocks train straight to the end (module doc).
        for k, at in enumerate(rungs):
            if stage > 0 and k < len(rungs) - 1:
                continue
            look_index = k if stage == 0 else len(rungs) - 1 + stage
            live = [c for c in members if c not in dropped]
            todo = [c for c in live if not all(has(c, s, at) for s in blocks[block])]
            if todo:
                work = tuple(Segment(c, block, blocks[block], reached.get((c, block), 0), at)
                             for c in todo)
                return result(work, finished=False)
            for c in live:
                reached[(c, block)] = at
            standing = [c for c in cands if c not in dropped and seeds_at(c, at)]
            if not standing:  # every candidate failed: nothing left to compare
                leader = None
                return result((), finished=True)
            # The leader: adrl.results' ranking rule (highest IQM, an exact tie to the smaller
            # Δτ), so the choice never depends on dict or thread order.
            leader = rank_candidates({c: mean_score(c, at) for c in standing})[0]
            final = k == len(rungs) - 1
            for c, look in _look(stage, k, at, look_index, leader, tests_at(live, at),
                                 settings, final, level):
                looks.append(look)
                latest[c] = look
                if look.verdict == "drop":
                    dropped[c] = (stage, at)
                elif look.verdict == "settle":
                    settled.add(c)
        live = [c for c in members if c not in dropped]
        contested = [c for c in live if c != leader and c not in settled]
        if len(live) <= 1 and not contested:
            break
        if not contested:
            break
        if settings.futility:
            # More seeds only where they can help: a comparison whose estimated paired-seed
            # need (at its current difference and spread, tested where it would close: the
            # last look) exceeds seeds_max stays open, and its candidate stays plausible, but
            # gets no more compute. A spread seen on few seeds is rough: the need is judged at
            # its 90 % lower bound (futility_spread: lower), so a clear loser keeps its seeds.
            final_looks = {x.aux: x for x in looks if x.stage == stage
                           and x.step == rungs[-1]}
            hopeful = [c for c in contested if c in final_looks and (
                final_looks[c].n < settings.min_seeds_for_futility
                or ((n := _needed(final_looks[c], settings.epsilon, last_level,
                                  optimistic=settings.futility_spread == "lower")) is not None
                    and n <= settings.seeds_max))]
            if not hopeful:
                break
            contested_next = hopeful
        else:
            contested_next = contested
        members = [c for c in cands if c in contested_next or c == leader]
    return result((), finished=True)


def _look(stage: int, rung: int, at: int, look_index: int, leader: Candidate,
          tests: Mapping[Candidate, PairedTest], settings: RaceSettings, final: bool,
          level: Any) -> list[tuple[Candidate, Look]]:
    """One look: every live candidate against the leader, Holm over the candidates.

    "Drop" (trails by more than ε) is tested at every look except for the protected
    candidate before the last rung; "settle" (within ε) only at the last rung, among those
    not dropped. Each family is Holm's step-down at this look's sequential level (or, with
    ``holm`` off, every comparison at the look's level for all of α).
    """
    alpha = settings.alpha

    def lvl(share: float) -> float:
        return level(look_index, share if settings.holm else alpha)

    testable = {c: t for c, t in tests.items() if t.n >= 2}
    drop_family = {c: t.p_drop for c, t in testable.items()
                   if not (c == settings.protect and not final)}
    drops = holm(drop_family, lvl, alpha)
    settle_family = {c: t.p_settle for c, t in testable.items() if final and c not in drops}
    settles = holm(settle_family, lvl, alpha)
    # Each comparison's bounds at the level its Holm step tested it at (drop family's rank).
    order = sorted(drop_family, key=lambda c: (drop_family[c], repr(c)))
    step_level = {c: lvl(alpha / (len(order) - i)) for i, c in enumerate(order)}
    out = []
    for c, t in tests.items():
        lo, hi = t.bounds(step_level.get(c, lvl(alpha)))
        if t.n < 2:
            verdict = "keep"
        elif c in drops:
            verdict = "drop"
        elif c == settings.protect and not final:
            verdict = "protected"
        elif c in settles:
            verdict = "settle"
        else:
            verdict = "keep"
        out.append((c, Look(stage, rung, at, c, leader, t.n,
                            t.diff if t.n else math.nan, lo, hi, verdict, t.sd)))
    return out


def _needed(look: Look, epsilon: float, level: float, optimistic: bool = False
            ) -> int | None:
    """Paired seeds that would close ``look``'s comparison at its difference and spread.

    ``optimistic``: at the 90 % lower confidence bound of the spread, sd·√((n − 1) /
    χ²_{0.9, n−1}) (``futility_spread: lower``).
    """
    if look.n < 2:
        return None
    sd = look.sd
    if optimistic and math.isfinite(sd):
        from scipy.stats import chi2

        sd = sd * math.sqrt((look.n - 1) / float(chi2.ppf(0.9, look.n - 1)))
    return seeds_for_margin(look.diff, sd, epsilon, level)


def answer_line(label: str, res: RaceResult, settings: RaceSettings) -> str:
    """The answer sentence (:func:`adrl.results.answer_text` of :func:`answer_record`), e.g.
    "toy Δ=5 ad-ql: Use Δτ = 4. Δτ = 3 is as good as far as 3 seeds can tell (about 36 seeds
    in all would decide it); Δτ = 0, 1, 2 are worse. Tested at 95 % confidence; 50 % of the
    full grid's env steps." — the same words as the report's answer card."""
    return answer_text(label, answer_record(res, settings))


def verdicts(res: RaceResult) -> dict[Candidate, str]:
    """Each candidate's standing in a finished race: best, equivalent, not separable, worse
    (dropped with confidence) or failed — the answer card's words, one rule for all."""
    out: dict[Candidate, str] = {}
    for c in res.env_steps:
        if c == res.best and c in res.plausible:
            out[c] = "best"
        elif c in res.dropped:
            out[c] = "failed" if res.dropped[c][0] < 0 else "worse"
        elif c in res.settled:
            out[c] = "equivalent"
        else:
            out[c] = "not separable"
    return out


def answer_record(res: RaceResult, settings: RaceSettings) -> dict[str, Any]:
    """The JSON-able facts of a finished race (``race.json`` per group; the answer card's data).

    Per candidate: its verdict and the evidence of its latest comparison with the best (mean
    difference best − candidate, the one-sided bounds it was tested at, paired seeds), and for
    an open comparison about how many paired seeds would close it.
    """
    def key(c: Candidate) -> str:
        return _fmt(c)

    latest: dict[Candidate, Look] = {look.aux: look for look in res.looks}
    evidence = {}
    for c, verdict in verdicts(res).items():
        look = latest.get(c)
        item: dict[str, Any] = {"verdict": verdict}
        if look is not None and verdict != "best":
            item.update(vs=look.leader, diff=_num(look.diff), lo=_num(look.lo),
                        hi=_num(look.hi), seeds=look.n, step=look.step)
        if verdict == "not separable":
            item["seeds_needed"] = res.seeds_needed_by.get(c)
        evidence[key(c)] = item
    return {
        "best": res.best, "plausible": list(res.plausible), "decisive": res.decisive,
        "equivalent": list(res.settled), "not_separable": list(res.open),
        "worse": [c for c, v in verdicts(res).items() if v == "worse"],
        "confidence": settings.confidence, "epsilon": settings.epsilon,
        "rungs": list(settings.rungs), "spending": settings.spending, "holm": settings.holm,
        "pool": settings.pool,
        "seeds": {key(c): list(s) for c, s in res.seeds_used.items()},
        "env_steps": {key(c): n for c, n in res.env_steps.items()},
        "dropped_at": {key(c): at for c, (_, at) in res.dropped.items()},
        "scores": {key(c): v for c, v in res.scores.items()},
        "spend": res.spend, "full_grid_env_steps": res.full_grid_steps,
        "seeds_needed": res.seeds_needed,
        "seeds_needed_by": {key(c): n for c, n in res.seeds_needed_by.items()},
        "evidence": evidence,
    }


def _num(x: float) -> float | None:
    """JSON has no infinity or NaN: an unbounded side is None."""
    return float(x) if math.isfinite(x) else None


def _fmt(c: Candidate) -> str:
    return "-" if c is None else str(c)
