"""Extending a race, calibrated: "extend until decisive or the cap", replayed on the full grids.

The policy an operator follows with ``seeds_cap``: plan the race for C seeds up front, run it on
N0 seeds, and while its answer is finished but not decisive and N < C, rerun it with
``seeds_step`` more seeds (``seeds_max`` = N, the same seed order, so earlier blocks and their
trials are reused); stop at the first decisive answer or at N = C. The race is a pure function
of the stored returns (:func:`adrl.sweep.decide.race.run_race`), so on a stored full grid each
rerun reads the same curves a sweep would have trained, and what the policy trained is the
union of every run's blocks (each (candidate, seed) up to the furthest step any run took it).

Three policies on the same seed sets as ``bench_race.py`` (:func:`bench_race.seed_sets` at C
seeds, rng seed 0), each fixture with its spec's own race (:func:`bench_race.spec_race` at C):

- ``today``: one race with ``seeds_max`` = C (``seeds_cap`` None: planned for C).
- ``capped``: the extension under ``seeds_cap`` = C fixed up front. Every run's looks are a
  prefix of the C-seed plan, so its stop should give today's answer (checked: ``agree``).
- ``replanned``: the naive extension, each rerun planned afresh for its own N (``seeds_cap``
  None, so the cap moves with every extension): α is spent again at each rerun.

Figures per fixture and family of sets (``disjoint``: independent; ``random``: overlapping
subsets, not independent, so their interval is nominal) and pooled over fixtures:
coverage (the plausible set holds a ground-truth optimum, as in bench_race: the exact solver's
for the toys, the best over the whole pool for a real env) with a 95 % Wilson interval; spend
(env steps trained over all of the policy's runs, against the full grid at C seeds); the seeds
at the stop (the policy's last N), the most seeds any candidate trained, how often the stop is
decisive, how often the stop's answer equals today's, and how often it makes a claim the whole
pool contradicts (:func:`wrong_claims`: a candidate dropped though its pool mean is within ε of
the pool's best, or settled though it trails by more than ε): where α inflation shows first.

    python benchmarks/bench_extend.py [--draws 200] [--cap 10] [--n0 N] [--quick]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
# benchmarks/ is not a package: its sibling script bench_race.py is imported by path.
import bench_race
from bench_race import (
    FIXTURES,
    Fixture,
    grid_winner,
    seed_sets,
    spec_race,
)

from adrl.sweep.decide.race import RaceResult, run_race
from adrl.sweep.decide.settings import RaceSettings, score_window, seed_blocks

CAP = bench_race.SEEDS_MAX  # C: the seeds the race is planned for (10, as bench_race judges)
DRAWS = 200  # random subsets per fixture (bench_race's n_sets); disjoint sets: all the pool has
QUICK_DRAWS = 6
POLICIES = ("today", "capped", "replanned")
COVERAGE = bench_race.COVERAGE  # 95 %


# ---------------------------------------------------------------------------- a. the policies
class Stop(NamedTuple):
    """Where a policy stopped on one seed set.

    Attributes:
        result: the race's answer at the stop (its last run).
        n: ``seeds_max`` of that run (the seeds the policy had extended to).
        runs: ``seeds_max`` of every run, in order.
        trained: (candidate, seed) → the furthest env step any run trained it to.
    """

    result: RaceResult
    n: int
    runs: tuple[int, ...]
    trained: dict[tuple[int, int], int]

    @property
    def env_steps(self) -> int:
        """Env steps the policy trained over all its runs (a trial's steps are trained once)."""
        return sum(self.trained.values())


def trained_by(settings: RaceSettings, res: RaceResult, seeds: Sequence[int]
               ) -> dict[tuple[int, int], int]:
    """(candidate, seed) → the env step the race trained it to (from its blocks' reach)."""
    blocks = seed_blocks(settings, seeds)
    return {(c, s): at for (c, b), at in res.block_reached.items() for s in blocks[b]}


def schedule(settings: RaceSettings, cap: int, n0: int | None = None) -> list[int]:
    """The policy's seed counts: N0 (default ``seeds_min``), then ``seeds_step`` more each
    time, the last one C. Starting at ``seeds_min`` keeps every run's blocks those of the C-seed
    run (the same cut), so each run's plan is a prefix of the cap's."""
    n = settings.seeds_min if n0 is None else n0
    if not settings.seeds_min <= n <= cap:
        raise ValueError(f"N0={n} must be in [seeds_min={settings.seeds_min}, cap={cap}]")
    out = [n]
    while out[-1] < cap:
        out.append(min(out[-1] + settings.seeds_step, cap))
    return out


def answer(res: RaceResult) -> tuple:
    """What a race answers: best, plausible set, settled, decisive, and what it trained."""
    return res.best, res.plausible, res.settled, res.decisive, res.env_steps


def race(settings: RaceSettings, cands: Sequence[int], seeds: Sequence[int],
         steps: Sequence[int], curves) -> RaceResult:
    res = run_race(settings, cands, list(seeds), list(steps), curves)
    if not res.finished:
        raise RuntimeError(f"the race on seeds {list(seeds)} wants data the fixture lacks: "
                           f"{res.pending[:1]}")
    return res


def today_policy(settings: RaceSettings, cands: Sequence[int], seeds: Sequence[int],
                 steps: Sequence[int], curves, cap: int) -> Stop:
    """One race with ``seeds_max`` = C, planned for C (``seeds_cap`` None)."""
    s = replace(settings, seeds_max=cap, seeds_cap=None)
    res = race(s, cands, seeds, steps, curves)
    return Stop(res, cap, (cap,), trained_by(s, res, seeds))


def extend_policy(settings: RaceSettings, cands: Sequence[int], seeds: Sequence[int],
                  steps: Sequence[int], curves, cap: int, n0: int | None = None,
                  replan: bool = False) -> Stop:
    """Extend until decisive or the cap: run at N0, then ``seeds_step`` more seeds at a time
    while the answer is not decisive. ``replan`` False: every run planned for C
    (``seeds_cap`` = C); True: each run planned for its own N (the cap moves)."""
    trained: dict[tuple[int, int], int] = {}
    runs: list[int] = []
    for n in schedule(settings, cap, n0):
        s = replace(settings, seeds_max=n, seeds_cap=None if replan else cap)
        res = race(s, cands, seeds, steps, curves)
        runs.append(n)
        for key, at in trained_by(s, res, seeds).items():
            trained[key] = max(trained.get(key, 0), at)
        if res.decisive:
            break
    return Stop(res, n, tuple(runs), trained)


def policies(settings: RaceSettings, cands: Sequence[int], seeds: Sequence[int],
             steps: Sequence[int], curves, cap: int, n0: int | None = None
             ) -> dict[str, Stop]:
    """The three policies on one seed set (``seeds``: C seed ids, in the race's order)."""
    return {"today": today_policy(settings, cands, seeds, steps, curves, cap),
            "capped": extend_policy(settings, cands, seeds, steps, curves, cap, n0),
            "replanned": extend_policy(settings, cands, seeds, steps, curves, cap, n0,
                                       replan=True)}


# ---------------------------------------------------------------------------- b. the figures
def wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """The Wilson score interval of k successes in n (95 % by default)."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    den = 1 + z * z / n
    mid = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, mid - half), min(1.0, mid + half)


class Figures(NamedTuple):
    """One policy on one family of seed sets (fractions in [0, 1])."""

    runs: int
    covered: int
    spend: float  # mean env steps trained / the full grid at C seeds
    spend_max: float
    seeds_at_stop: float  # mean of the policy's last N
    seeds_trained: float  # mean of the most seeds any candidate trained
    decisive: float
    agree: float  # stop's answer == today's on the same set
    wrong: float = 0.0  # sets with a claim the whole pool contradicts (:func:`wrong_claims`)

    @property
    def coverage(self) -> float:
        return self.covered / self.runs if self.runs else math.nan

    @property
    def interval(self) -> tuple[float, float]:
        return wilson(self.covered, self.runs)


def pool_gaps(curves, steps: Sequence[int], pool: Sequence[int], window: int
              ) -> dict[int, float]:
    """Candidate → how far its mean seed score over the whole pool trails the best's."""
    from adrl.results import seed_score

    mean = {c: float(np.mean([seed_score([curves[c][s][t] for t in steps], window)
                              for s in pool])) for c in sorted(curves)}
    top = max(mean.values())
    return {c: top - m for c, m in mean.items()}


def wrong_claims(res: RaceResult, gaps: dict[int, float], epsilon: float) -> int:
    """Claims the whole pool contradicts: a candidate dropped (shown worse by more than ε)
    whose pool mean trails the pool's best by at most ε, or one settled (shown within ε of the
    best) that trails it by more than ε."""
    return (sum(1 for c in res.dropped if c in gaps and gaps[c] <= epsilon)
            + sum(1 for c in res.settled if gaps[c] > epsilon))


def figures(stops: Sequence[dict[str, Stop]], optimal: frozenset[int], full_grid: int,
            gaps: dict[int, float] | None = None, epsilon: float = 0.0
            ) -> dict[str, Figures]:
    """Each policy's figures over the seed sets' stops (``full_grid``: steps at C seeds;
    ``gaps``: :func:`pool_gaps`, for the wrong-claim count)."""
    out = {}
    for p in POLICIES:
        rows = [(bool(optimal & set(st[p].result.plausible)), st[p].env_steps / full_grid,
                 st[p].n, max(sum(1 for (c, _s) in st[p].trained if c == c0)
                              for c0 in st[p].result.env_steps),
                 st[p].result.decisive, answer(st[p].result) == answer(st["today"].result),
                 bool(gaps is not None and wrong_claims(st[p].result, gaps, epsilon)))
                for st in stops]
        a = np.array(rows, dtype=float)
        out[p] = Figures(len(rows), int(a[:, 0].sum()), float(a[:, 1].mean()),
                         float(a[:, 1].max()), float(a[:, 2].mean()), float(a[:, 3].mean()),
                         float(a[:, 4].mean()), float(a[:, 5].mean()), float(a[:, 6].mean()))
    return out


def pooled(figs: Sequence[Figures]) -> Figures:
    """Figures over several families (means weighted by runs)."""
    n = sum(f.runs for f in figs)

    def mean(attr: str) -> float:
        return sum(getattr(f, attr) * f.runs for f in figs) / n

    return Figures(n, sum(f.covered for f in figs), mean("spend"),
                   max(f.spend_max for f in figs), mean("seeds_at_stop"),
                   mean("seeds_trained"), mean("decisive"), mean("agree"), mean("wrong"))


class FixtureRun(NamedTuple):
    fixture: Fixture
    settings: RaceSettings
    optimal: frozenset[int]
    pool: int
    figures: dict[str, dict[str, Figures]]  # kind → policy → figures
    stops: dict[str, list[dict[str, Stop]]]  # kind → per set: policy → stop


def bench_fixture(fixture: Fixture, draws: int = DRAWS, cap: int = CAP, n0: int | None = None,
                  kinds: Sequence[str] = ("disjoint", "random")) -> FixtureRun | None:
    """The three policies on one stored fixture (None: not stored, or partly)."""
    stored = bench_race.stored_curves(fixture)
    if stored is None:
        return None
    curves, steps, pool = stored
    if len(pool) < cap:
        print(f"{fixture.file}: {len(pool)} seeds, fewer than the cap {cap}; skipped")
        return None
    settings, _quick = spec_race(fixture, cap)
    cands = sorted(curves)
    window = score_window(settings, steps)
    optimal = fixture.optimal if fixture.optimal is not None else frozenset(
        {grid_winner(curves, cands, pool, steps, window)})
    sets = seed_sets(pool, cap, draws, 0)
    full_grid = len(cands) * cap * steps[-1]
    stops = {k: [policies(settings, cands, x, steps, curves, cap, n0) for x in sets[k]]
             for k in kinds if sets[k]}
    gaps = pool_gaps(curves, steps, pool, window)
    figs = {k: figures(v, optimal, full_grid, gaps, settings.epsilon) for k, v in stops.items()}
    return FixtureRun(fixture, settings, optimal, len(pool), figs, stops)


# ---------------------------------------------------------------------------- c. the table
def _row(name: str, kind: str, policy: str, f: Figures) -> str:
    lo, hi = f.interval
    return (f"| {name} | {kind} | {policy} | {f.runs} | {f.coverage:.1%} "
            f"[{lo:.1%}, {hi:.1%}] | {f.spend:.1%} (max {f.spend_max:.0%}) | "
            f"{f.seeds_at_stop:.2f} | {f.seeds_trained:.2f} | {f.decisive:.0%} | "
            f"{f.agree:.0%} | {f.wrong:.1%} |")


HEADER = ("| fixture | sets | policy | runs | coverage [95 % Wilson] | spend vs grid at C | "
          "N at stop | most seeds trained | decisive | = today | wrong claim |\n"
          "|---|---|---|---|---|---|---|---|---|---|---|")


def table(runs: Sequence[FixtureRun]) -> str:
    """The Markdown table: per fixture and family, then pooled over the fixtures."""
    lines = [HEADER]
    for r in runs:
        for kind, figs in r.figures.items():
            for p in POLICIES:
                lines.append(_row(r.fixture.file.removesuffix(".parquet"), kind, p, figs[p]))
    kinds = sorted({k for r in runs for k in r.figures})
    for kind in kinds:
        for p in POLICIES:
            lines.append(_row("**all fixtures**", kind, p,
                              pooled([r.figures[kind][p] for r in runs if kind in r.figures])))
    return "\n".join(lines)


def main(draws: int = DRAWS, cap: int = CAP, n0: int | None = None, quick: bool = False,
         fixtures: Sequence[Fixture] = FIXTURES) -> list[FixtureRun]:
    """Every stored fixture, the three policies; prints the table (judges nothing)."""
    t0 = time.perf_counter()
    kinds = ("random",) if quick else ("disjoint", "random")
    runs = []
    for f in fixtures:
        r = bench_fixture(f, draws, cap, n0, kinds)
        if r is None:
            continue
        s = r.settings
        print(f"{f.file}: {f.what}; {r.pool} seeds; truth Δτ {sorted(r.optimal)}; race "
              f"{s.spending}, rungs {list(s.rungs)}, ε={s.epsilon:g}, seeds_min {s.seeds_min}, "
              f"seeds_step {s.seeds_step}; C={cap}, N: {schedule(s, cap, n0)}")
        runs.append(r)
    print()
    print(table(runs))
    print(f"\nextension calibration: {len(runs)} fixtures, {draws} random draws each"
          f"{'' if quick else ' + the disjoint sets'}, in {time.perf_counter() - t0:.0f} s")
    return runs


def _cli(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--draws", type=int, default=None,
                    help=f"random seed subsets per fixture (default {DRAWS}; quick "
                         f"{QUICK_DRAWS})")
    ap.add_argument("--cap", type=int, default=CAP, help=f"C, the seeds planned for ({CAP})")
    ap.add_argument("--n0", type=int, default=None, help="first run's seeds (seeds_min)")
    ap.add_argument("--quick", action="store_true",
                    help="a few random draws, no disjoint sets (for the test)")
    args = ap.parse_args(argv)
    draws = args.draws if args.draws is not None else (QUICK_DRAWS if args.quick else DRAWS)
    main(draws, args.cap, args.n0, args.quick)


if __name__ == "__main__":
    _cli(sys.argv[1:])
