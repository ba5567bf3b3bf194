"""The race: a synchronous, seed-adaptive elimination of Δτ candidates (pure; no Ray, no Optuna).

Everything here is a pure function of (race settings, candidates, seed ids, stored returns): the
sweep calls :func:`run_race` after every round of training, the benchmark calls it on stored
full-grid curves, and both get the same decisions, whatever the worker count or timing.

How a race proceeds (:class:`~adrl.sweep.decide.settings.RaceSettings` holds the knobs)::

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
      comparison could close within ``seeds_cap`` seeds at its current estimates (futility),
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

The knobs and the schedule they fix (seed blocks, rung steps, score window) are
:mod:`adrl.sweep.decide.settings`; a finished race's answer, as words and as ``race.json``,
is :mod:`adrl.sweep.decide.answer`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from adrl.compare import (
    LookPlan,
    PairedTest,
    holm,
    paired_test,
    pooled_tests,
    seeds_for_margin,
    sequential_levels,
)
from adrl.results import interquartile_mean, rank_candidates, seed_score
from adrl.sweep.decide.settings import (
    POOL_HOMOGENEITY,
    Candidate,
    RaceSettings,
    rung_steps,
    score_window,
    seed_blocks,
)

# Stored returns: candidate → seed → step → evaluation return (seed-level return_mean).
Curves = Mapping[Candidate, Mapping[int, Mapping[int, float]]]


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
    return _Race.start(settings, candidates, seeds, eval_steps, curves, failed).run()


@dataclass
class _Race:
    """One replay of the race: what it is given, fixed at the start, and what it has decided
    so far, which grows look by look (:meth:`run` reads top to bottom)."""

    settings: RaceSettings
    cands: list[Candidate]
    blocks: list[tuple[int, ...]]
    eval_steps: Sequence[int]
    curves: Curves
    rungs: list[int]  # each rung's env step
    window: int
    plan: tuple[LookPlan, ...]
    last_level: float  # the last look's level, where an open comparison would close
    leader: Candidate
    dropped: dict[Candidate, tuple[int, int]]  # → (stage, rung step); failed: (-1, 0)
    assigned: dict[Candidate, list[int]]  # → the seed blocks it races
    settled: set[Candidate] = field(default_factory=set)  # shown within ε of the leader
    reached: dict[tuple[Candidate, int], int] = field(default_factory=dict)  # → step trained
    looks: list[Look] = field(default_factory=list)
    latest: dict[Candidate, Look] = field(default_factory=dict)  # latest comparison with a leader

    @classmethod
    def start(cls, settings: RaceSettings, candidates: Sequence[Candidate],
              seeds: Sequence[int], eval_steps: Sequence[int], curves: Curves,
              failed: frozenset[Candidate]) -> _Race:
        """The race before its first look: failed candidates dropped, no block assigned."""
        cands = list(candidates)
        blocks = seed_blocks(settings, seeds)
        rungs = rung_steps(settings, eval_steps)
        window = score_window(settings, eval_steps)
        plan = settings.look_plan(blocks)
        last_level = sequential_levels(plan, settings.alpha, settings.spending)[len(plan) - 1]
        return cls(settings, cands, blocks, eval_steps, curves, rungs, window, plan, last_level,
                   leader=None if failed >= set(cands) else cands[0],
                   dropped={c: (-1, 0) for c in cands if c in failed},
                   assigned={c: [] for c in cands})

    def run(self) -> RaceResult:
        """Stage by stage: train the stage's block up to each of its rungs, look there, then
        give the next block to the leader and the contested candidates worth more seeds."""
        if len(self.cands) == 1 and not self.dropped:
            return self.lone()
        members = [c for c in self.cands if c not in self.dropped]
        for stage in range(len(self.blocks)):
            block = stage  # stage j races seed block j
            for c in members:
                if block not in self.assigned[c]:
                    self.assigned[c].append(block)
            # Stage 0 looks at every rung; later blocks train straight to the end (module doc).
            for k in range(len(self.rungs)) if stage == 0 else [len(self.rungs) - 1]:
                at = self.rungs[k]
                live = [c for c in members if c not in self.dropped]
                todo = [c for c in live
                        if not all(self.has(c, s, at) for s in self.blocks[block])]
                if todo:
                    return self.result(tuple(
                        Segment(c, block, self.blocks[block], self.reached.get((c, block), 0),
                                at) for c in todo), finished=False)
                if not self.look(stage, k, live):
                    return self.result((), finished=True)
            members = self.next_members(stage, members)
            if not members:
                break
        return self.result((), finished=True)

    def lone(self) -> RaceResult:
        """Nothing to race: a lone configuration (a baseline, or one Δτ) is a table row,
        measured on every seed block like the rows it is compared with. Its blocks are
        independent, so they all train at once, straight to the end."""
        (lone,) = self.cands
        total = self.eval_steps[-1]
        missing = [b for b, seeds_b in enumerate(self.blocks)
                   if not all(self.has(lone, s, total) for s in seeds_b)]
        if missing:
            return self.result(tuple(Segment(lone, b, self.blocks[b], 0, total)
                                     for b in missing), finished=False)
        self.assigned[lone] = list(range(len(self.blocks)))
        self.reached.update({(lone, b): total for b in self.assigned[lone]})
        return self.result((), finished=True)

    def look(self, stage: int, k: int, live: Sequence[Candidate]) -> bool:
        """The look at rung ``k`` of ``stage``, once every live candidate trained up to it: the
        leader, then each verdict recorded. False when no candidate is left to compare."""
        at = self.rungs[k]
        for c in live:
            self.reached[(c, stage)] = at  # stage j races seed block j
        standing = [c for c in self.cands if c not in self.dropped and self.seeds_at(c, at)]
        if not standing:  # every candidate failed: nothing left to compare
            self.leader = None
            return False
        # The leader: adrl.results' ranking rule (highest IQM, an exact tie to the smaller
        # Δτ), so the choice never depends on dict or thread order.
        self.leader = rank_candidates({c: self.mean_score(c, at) for c in standing})[0]
        for c, look in self.judge(stage, k, self.tests_at(live, at)):
            self.looks.append(look)
            self.latest[c] = look
            if look.verdict == "drop":
                self.dropped[c] = (stage, at)
            elif look.verdict == "settle":
                self.settled.add(c)
        return True

    def tests_at(self, live: Sequence[Candidate], at: int) -> dict[Candidate, PairedTest]:
        """Each live candidate against the leader on the seeds both trained up to ``at``: one
        pooled variance where the look's spreads are alike, else each pair's own."""
        leader, settings = self.leader, self.settings
        others = [c for c in live if c != leader]
        if settings.pool:
            common = sorted(set.intersection(*(set(self.seeds_at(c, at))
                                               for c in [leader, *others])))
            pooled = pooled_tests({c: [self.score(c, s, at) for s in common]
                                   for c in [leader, *others]}, leader, settings.epsilon,
                                  POOL_HOMOGENEITY) if others else None
            if pooled is not None:
                return pooled
        out = {}
        for c in others:
            common = sorted(set(self.seeds_at(leader, at)) & set(self.seeds_at(c, at)))
            out[c] = paired_test([self.score(leader, s, at) - self.score(c, s, at)
                                  for s in common], settings.epsilon)
        return out

    def judge(self, stage: int, k: int, tests: Mapping[Candidate, PairedTest]
              ) -> list[tuple[Candidate, Look]]:
        """One look's verdicts: every live candidate against the leader, Holm over them.

        "Drop" (trails by more than ε) is tested at every look except for the protected
        candidate before the last rung; "settle" (within ε) only at the last rung, among those
        not dropped. Each family is Holm's step-down at this look's sequential level (or, with
        ``holm`` off, every comparison at the look's level for all of α).
        """
        settings, alpha = self.settings, self.settings.alpha
        at, final = self.rungs[k], k == len(self.rungs) - 1
        look_index = k if stage == 0 else len(self.rungs) - 1 + stage

        def lvl(share: float) -> float:
            return self.level(look_index, share if settings.holm else alpha)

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
            out.append((c, Look(stage, k, at, c, self.leader, t.n,
                                t.diff if t.n else math.nan, lo, hi, verdict, t.sd)))
        return out

    def next_members(self, stage: int, members: Sequence[Candidate]) -> list[Candidate]:
        """Who races the next seed block after ``stage``: the leader and the contested
        candidates more seeds can help; empty when the race stops here."""
        settings = self.settings
        live = [c for c in members if c not in self.dropped]
        contested = [c for c in live if c != self.leader and c not in self.settled]
        if not contested:
            return []
        hopeful = contested
        if settings.futility:
            # More seeds only where they can help: a comparison whose estimated paired-seed
            # need (at its current difference and spread, tested where it would close: the
            # last look) exceeds the cap stays open, and its candidate stays plausible, but
            # gets no more compute. A spread seen on few seeds is rough: the need is judged at
            # its 90 % lower bound (futility_spread: lower), so a clear loser keeps its seeds.
            final_looks = {x.aux: x for x in self.looks if x.stage == stage
                           and x.step == self.rungs[-1]}
            hopeful = [c for c in contested if c in final_looks and (
                final_looks[c].n < settings.min_seeds_for_futility
                or ((n := _needed(final_looks[c], settings.epsilon, self.last_level,
                                  optimistic=settings.futility_spread == "lower")) is not None
                    and n <= settings.cap))]
            if not hopeful:
                return []
        return [c for c in self.cands if c in hopeful or c == self.leader]

    def result(self, pending: tuple[Segment, ...], finished: bool) -> RaceResult:
        """Where the race stands: ``pending`` work, or (``finished``) the answer."""
        settings, cands, blocks, leader = self.settings, self.cands, self.blocks, self.leader
        dropped, assigned, reached = self.dropped, self.assigned, self.reached
        plausible = tuple(c for c in cands if c not in dropped)
        last = self.rungs[-1]
        used = {c: tuple(s for b in assigned[c] for s in blocks[b]) for c in cands}
        steps = {c: sum(reached.get((c, b), 0) * len(blocks[b]) for b in assigned[c])
                 for c in cands}
        scores = {c: self.mean_score(c, last) for c in cands if self.seeds_at(c, last)}
        # Decisive: every plausible candidate but the leader was shown within ε of it (a
        # candidate the race stopped spending on by futility is still open).
        open_ = [c for c in plausible if c != leader and c not in self.settled]
        decisive = finished and bool(plausible) and not open_
        needed_by = {} if (decisive or not finished) else {
            c: _beyond(self.latest[c], _needed(self.latest[c], settings.epsilon,
                                               self.last_level))
            for c in open_ if c in self.latest}
        needed = None if not needed_by or any(n is None for n in needed_by.values()) else max(
            n for n in needed_by.values() if n is not None)
        return RaceResult(pending, finished, leader, plausible, decisive, dict(dropped), used,
                          steps, len(cands) * settings.seeds_max * self.eval_steps[-1],
                          dict(reached), tuple(self.looks), needed, scores,
                          tuple(c for c in plausible if c in self.settled and c != leader),
                          needed_by)

    # ------------------------------------------------------------------------ the data
    def level(self, look: int, share: float) -> float:
        """The nominal one-sided level of look ``look`` for an error budget ``share``."""
        return sequential_levels(self.plan, share, self.settings.spending)[look]

    def has(self, c: Candidate, seed: int, upto: int) -> bool:
        steps = self.curves.get(c, {}).get(seed, {})
        return all(s in steps for s in self.eval_steps if s <= upto)

    def score(self, c: Candidate, seed: int, at: int) -> float:
        steps = self.curves[c][seed]
        upto = [s for s in self.eval_steps if s <= at]
        return seed_score([steps[s] for s in upto], self.window)

    def seeds_at(self, c: Candidate, at: int) -> list[int]:
        """The seeds of ``c``'s blocks trained up to ``at``."""
        return [s for b in self.assigned[c] if self.reached.get((c, b), 0) >= at
                for s in self.blocks[b]]

    def mean_score(self, c: Candidate, at: int) -> float:
        # The report's ranking rule (IQM of the seeds' scores; the plain mean below 4 seeds).
        ss = self.seeds_at(c, at)
        return float(interquartile_mean(np.array([self.score(c, s, at) for s in ss]))) if ss \
            else -math.inf


def _beyond(look: Look, needed: int | None) -> int | None:
    """An open comparison's seed need, at least one more than it was just tested on: the race
    found ``look.n`` paired seeds not enough, while the estimate (at the last look's level
    for all of α, the most lenient of Holm's steps, and at the pair's own spread where the
    test may pool) can come out at or below ``look.n``, which would offer the seeds already
    spent."""
    return None if needed is None else max(needed, look.n + 1)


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
