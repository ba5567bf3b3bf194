"""The race, calibrated on ground truth: replay it on every stored full grid.

A full grid (every Δτ × every seed of a pool, trained to the end with ``pruner: none``) is
stored under ``benchmarks/fixtures/`` — the toys by :func:`generate`, real environments by a
sweep of the spec in ``benchmarks/fixtures/specs/`` and :func:`store` (``python
benchmarks/bench_race.py store DIR``). :func:`bench_fixture` then draws seed sets from the pool
and calls :func:`adrl.sweep.decide.race.run_race` on each, which replays exactly what a sweep would
decide on those seeds (it reads only what it needs; ``spend`` counts only that), with the
fixture's spec's own race settings — and, on the same sets, *today's* race (before issue 20:
α split evenly over the looks, per pair, no pooling, futility from the first look).

Figures per fixture, at ``seeds_max`` = 10 and at the quick profile's size, on disjoint seed
sets (independent) and on random subsets (overlapping, so not independent), reported apart:
- coverage: the plausible set holds a ground-truth optimum (the exact solver's for the toys;
  for a real env, the best over all the fixture's seeds). Target ≥ 95 %.
- power: of the candidates trailing that best by more than ε and by at least one sd of the
  paired seed differences, the fraction excluded. Target ≥ 80 % at 10 seeds.
- spend: env steps trained as a fraction of the full grid. Target ≤ 45 % (toys) and ≤ 60 %
  (real envs) at 10 seeds; stretch 40 % everywhere.
- plausible-set size and how often the answer is decisive.

``make bench`` uses the stored fixtures and never regenerates them; a fixture not stored yet is
skipped with a note. ``python benchmarks/bench_race.py explore`` prints other settings
(spending × pooling × Holm × futility) on the toy for choosing the shipped one.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import NamedTuple

import numpy as np

HERE = Path(__file__).resolve().parent
FIXTURE = HERE / "fixtures" / "toy_tradeoff_d5_200k.parquet"
# A second setting with another optimal set: Δ = 4, where the exact solver rates Δτ = 3 alone
# optimal (100-step returns of the AD fixed points 71.14, 71.14, 74.71, 80.0 for Δτ 0..3).
FIXTURE_D4 = HERE / "fixtures" / "toy_tradeoff_d4_150k.parquet"
OPTIMAL_D4 = frozenset({3})
SPEC = HERE.parent / "sweeps" / "toy.yaml"
OPTIMAL = frozenset({3, 4})  # the exact solver's optimal Δτ on toy-tradeoff Δ=5
COLUMNS = ["aux_delay", "seed", "step", "return_mean"]


# ---------------------------------------------------------------------------- a. the full grid
def _toy(total_steps: int, eval_interval: int, eval_episodes: int, delay: int = 5):
    from adrl.sweep.spec import load_spec

    spec = load_spec(SPEC, {"profile": "quick", "delays": [delay]})
    spec = replace(spec, budget=replace(spec.budget, total_steps=total_steps,
                                        eval_interval=eval_interval,
                                        eval_episodes=eval_episodes))
    return spec, spec.groups[0]


def throughput(steps: int = 20_000) -> float:
    """Env steps/s of one short AD-QL(Δτ=4) trial on the toy (the largest table)."""
    from adrl.trial import run_trial

    spec, group = _toy(steps, steps, 1)
    t0 = time.perf_counter()
    run_trial(spec.trial_config(group, 4, 0))
    return steps / (time.perf_counter() - t0)


def generate(out_parquet: str | Path, seeds: Sequence[int], total_steps: int = 200_000,
             eval_interval: int = 10_000, eval_episodes: int = 10, delay: int = 5) -> Path:
    """Train every Δτ × seed of the toy in this process; store a tidy parquet.

    Columns ``aux_delay, seed, step, return_mean``. Resumable: each finished (Δτ, seed) is
    appended (the file is rewritten atomically), and pairs already stored are skipped. The
    order is seed-major, so an interrupted run leaves complete seeds for every Δτ.
    """
    import pandas as pd

    from adrl.trial import run_trial

    out = Path(out_parquet)
    out.parent.mkdir(parents=True, exist_ok=True)
    spec, group = _toy(total_steps, eval_interval, eval_episodes, delay)
    have = pd.read_parquet(out) if out.exists() else pd.DataFrame(columns=COLUMNS)
    done = set(zip(have["aux_delay"].astype(int), have["seed"].astype(int), strict=True))
    for seed in seeds:
        for aux in group.aux_delays:
            if (aux, seed) in done:
                continue
            rows: list[tuple[int, int, int, float]] = []
            t0 = time.perf_counter()
            run_trial(spec.trial_config(group, aux, seed),
                      lambda rec, _trial, a=aux, s=seed, out=rows: out.append(
                          (a, s, rec.step, float(rec.return_mean))))
            new = pd.DataFrame(rows, columns=COLUMNS)
            have = new if have.empty else pd.concat([have, new], ignore_index=True)
            have = have.astype({"aux_delay": "int16", "seed": "int16", "step": "int32",
                                "return_mean": "float32"})
            tmp = out.with_suffix(".tmp")
            have.to_parquet(tmp, index=False)
            os.replace(tmp, out)
            dt = time.perf_counter() - t0
            print(f"Δτ={aux} seed={seed}: final {rows[-1][3]:.1f} in {dt:.0f} s "
                  f"({total_steps / dt:.0f} steps/s)", flush=True)
    return out




# ---------------------------------------------------------------------------- b. calibration
def load_curves(fixture: str | Path) -> tuple[dict[int, dict[int, dict[int, float]]],
                                               list[int], list[int]]:
    """The fixture as ``curves`` (Δτ → seed → step → return), its eval steps and seed pool.

    The pool is the seeds stored for every Δτ with every evaluation (an interrupted
    generation leaves its last, partial seed out).
    """
    import pandas as pd

    df = pd.read_parquet(fixture).drop_duplicates(["aux_delay", "seed", "step"], keep="last")
    steps = sorted(int(s) for s in df["step"].unique())
    curves: dict[int, dict[int, dict[int, float]]] = {}
    for (aux, seed), g in df.groupby(["aux_delay", "seed"]):
        curves.setdefault(int(aux), {})[int(seed)] = dict(
            zip(g["step"].astype(int), g["return_mean"].astype(float), strict=True))
    cands = sorted(curves)
    pool = sorted(set.intersection(*(
        {s for s, c in curves[a].items() if len(c) == len(steps)} for a in cands)))
    return curves, steps, pool


class Calibration(NamedTuple):
    """What the race decided over many seed sets (fractions in [0, 1]).

    Attributes:
        runs: seed sets raced.
        plausible_opt: runs whose plausible set holds an optimal Δτ.
        best_opt: runs whose ``best`` is optimal.
        decisive: runs that ended decisive.
        spend_mean, spend_min, spend_max: env steps as a fraction of the full grid at
            ``seeds_max``.
        seeds_per_cand: mean over runs of the mean number of seeds a candidate trained.
        grid_best_opt: runs whose full-grid IQM winner (every candidate on all ``seeds_max``
            seeds, 100 % spend) is optimal.
        plausible_size: mean size of the plausible set.
        all_opt: runs whose plausible set holds every optimal Δτ (none wrongly dropped).
    """

    runs: int
    plausible_opt: float
    best_opt: float
    decisive: float
    spend_mean: float
    spend_min: float
    spend_max: float
    seeds_per_cand: float
    grid_best_opt: float
    plausible_size: float
    all_opt: float


def grid_winner(curves, cands: Sequence[int], seeds: Sequence[int], steps: Sequence[int],
                window: int) -> int:
    """The full grid's pick: highest IQM of seed scores at the budget (ties: smaller Δτ)."""
    from adrl.results import interquartile_mean, seed_score

    def iqm(c: int) -> float:
        return float(interquartile_mean(np.array(
            [seed_score([curves[c][s][t] for t in steps], window) for s in seeds])))

    return max(cands, key=lambda c: (iqm(c), -list(cands).index(c)))


def seed_sets(pool: Sequence[int], seeds_max: int, n_sets: int, rng_seed: int
              ) -> dict[str, list[list[int]]]:
    """``disjoint``: the pool shuffled and cut into pool // seeds_max independent sets;
    ``random``: ``n_sets`` random subsets of size ``seeds_max`` (overlapping: not independent),
    each in random order (the order decides the race's seed blocks)."""
    rng = np.random.default_rng(rng_seed)
    perm = [int(s) for s in rng.permutation(np.asarray(pool))]
    k = len(pool) // seeds_max
    disjoint = [perm[i * seeds_max:(i + 1) * seeds_max] for i in range(k)]
    rand = [[int(s) for s in rng.choice(np.asarray(pool), seeds_max, replace=False)]
            for _ in range(n_sets)]
    return {"disjoint": disjoint, "random": rand}


def calibrate(settings, curves, steps: Sequence[int], sets: Sequence[Sequence[int]],
              optimal: frozenset[int] = OPTIMAL) -> Calibration:
    """Race every seed set (``run_race`` on stored curves) and count what it decided."""
    from adrl.sweep.decide.race import run_race
    from adrl.sweep.decide.settings import score_window

    cands = sorted(curves)
    window = score_window(settings, steps)
    rows = []
    for seeds in sets:
        res = run_race(settings, cands, list(seeds), list(steps), curves)
        if not res.finished:
            raise RuntimeError(f"the race on seeds {list(seeds)} wants data the fixture "
                               f"lacks: {res.pending[:1]}")
        used = [len(res.seeds_used[c]) for c in cands]
        rows.append((bool(optimal & set(res.plausible)), res.best in optimal, res.decisive,
                     res.spend, float(np.mean(used)),
                     grid_winner(curves, cands, seeds, steps, window) in optimal,
                     len(res.plausible), optimal <= set(res.plausible)))
    a = np.array(rows, dtype=float)
    m, lo, hi = a.mean(axis=0).tolist(), a.min(axis=0).tolist(), a.max(axis=0).tolist()
    return Calibration(len(rows), m[0], m[1], m[2], m[3], lo[3], hi[3], m[4], m[5], m[6], m[7])


def replay_calibration(fixture, settings, n_sets: int = 200, seeds_max: int = 10,
                       rng_seed: int = 0, optimal: frozenset[int] = OPTIMAL
                       ) -> dict[str, Calibration]:
    """Replay the race on seed sets of ``seeds_max`` drawn from a stored full grid.

    Args:
        fixture: tidy parquet (aux_delay, seed, step, return_mean) or the
            (curves, steps, pool) triple of :func:`load_curves`.
        settings: a RaceSettings; its ``seeds_max`` is replaced by ``seeds_max``.
        n_sets: random subsets to race (disjoint sets: as many as the pool holds).
        optimal: the Δτ the ground truth rates optimal.

    Returns:
        ``{"disjoint": …, "random": …}``: disjoint sets are independent; random subsets
        overlap (not independent, but many more of them).
    """
    curves, steps, pool = fixture if isinstance(fixture, tuple) else load_curves(fixture)
    if len(pool) < seeds_max:
        raise ValueError(f"the pool holds {len(pool)} seeds, fewer than seeds_max={seeds_max}")
    settings = replace(settings, seeds_max=seeds_max,
                       seeds_min=min(settings.seeds_min, seeds_max))
    sets = seed_sets(pool, seeds_max, n_sets, rng_seed)
    return {kind: calibrate(settings, curves, steps, s, optimal) for kind, s in sets.items()}


# ---------------------------------------------------------------------------- c. the bench
SEEDS_MAX = 10
TARGETS = {"plausible_opt": 0.95, "best_opt": 0.80, "spend_mean": 0.40}  # the toy-only bench
STRETCH_SPEND = 0.25
# Issue 20's targets, judged at seeds_max = 10 on every fixture with its spec's own race:
COVERAGE = 0.95  # plausible set ∋ a ground-truth optimum (also at the quick profile's size)
POWER = 0.80  # clear losers (trail by > ε and by ≥ 1 sd of the paired differences) excluded
SPEND = {"toy": 0.45, "real": 0.60}  # mean spend; stretch 0.40 everywhere
SPEND_STRETCH = 0.40
ACROBOT_SPEC = HERE.parent / "sweeps" / "acrobot.yaml"


class Fixture(NamedTuple):
    """A stored full grid and whose race settings replay on it.

    ``optimal`` is the exact solver's optimal set (toys); None for a real environment, whose
    ground truth is the pool's own pick (highest IQM over every stored seed).
    """

    file: str
    what: str
    spec: Path
    overrides: dict
    optimal: frozenset[int] | None
    today: tuple = ()  # (key, value) race settings the spec had before issue 20, if they differ
    candidates: tuple[int, ...] = ()  # the grid's Δτ (a partly stored grid is skipped)
    blocks: tuple | str = ()  # DQN_BLOCKS-like pairs, TABULAR, or () where not measured


# The specs' race settings before issue 20 (cc3537a), for *today*'s figures; seeds_step None
# is parse_race's default at the set's size (min(seeds_min, seeds_max − seeds_min)).
TOY_THEN = (("rungs", (0.5, 0.75, 1.0)), ("seeds_step", 2))
ACROBOT_THEN = (("rungs", (0.5, 1.0)), ("seeds_step", None))

# What a seed block saves (aggregate env steps per CPU second of a k-seed block over one
# seed's: ``bench_batched.compare_blocks``, AD-DQN Acrobot-v1 Δ=10, 3000 steps after a 1000-step
# warm-up, median of 3, one torch thread, the other core busy; 2026-12-17). Spend counts
# env steps; a race trains later blocks of few seeds, the full grid one block of seeds_max,
# so for a batched agent its CPU share is larger than its env-step share. The tabular
# learners step each seed on its own (``Trial._per_seed_stepper``): no saving, either way.
DQN_BLOCKS = ((1, 1.0), (3, 1.70), (10, 2.35))
TABULAR = "tabular"

FIXTURES = (
    Fixture("toy_tradeoff_d5_200k.parquet", "AD-QL toy-tradeoff Δ=5 (q=0.1)", SPEC,
            {"profile": "quick"}, OPTIMAL, TOY_THEN, blocks=TABULAR),
    Fixture("toy_tradeoff_d4_150k.parquet", "AD-QL toy-tradeoff Δ=4 (q=0.1)", SPEC,
            {"profile": "quick"}, OPTIMAL_D4, TOY_THEN, blocks=TABULAR),
    Fixture("acrobot_d10_p0.1_100k.parquet", "AD-DQN Acrobot-v1 p=0.1 Δ=10, 100k",
            ACROBOT_SPEC, {"profile": "quick"}, None, ACROBOT_THEN, blocks=DQN_BLOCKS),
    Fixture("acrobot_d10_p0.1_300k.parquet", "AD-DQN Acrobot-v1 p=0.1 Δ=10, 300k",
            ACROBOT_SPEC, {"profile": "quick"}, None, ACROBOT_THEN, candidates=(0, 2, 5, 8),
            blocks=DQN_BLOCKS),
    # No shipped CartPole spec: AD-DQN's (acrobot.yaml's) race, ε in CartPole's return units.
    Fixture("cartpole_d4_p0.1_150k.parquet", "AD-DQN CartPole-v1 p=0.1 Δ=4, 150k",
            ACROBOT_SPEC, {"profile": "quick"}, None, ACROBOT_THEN, candidates=(0, 1, 2, 3),
            blocks=DQN_BLOCKS),
)


def spec_race(fixture: Fixture, seeds_max: int):
    """The fixture's spec's race settings at ``seeds_max`` seeds, and its quick seed count."""
    from adrl.sweep.decide.settings import parse_race
    from adrl.sweep.spec import load_spec

    spec = load_spec(fixture.spec, fixture.overrides)
    return parse_race(dict(spec.pruner_args), seeds_max, spec.score_window), len(spec.seeds)


def today(settings, **spec_then):
    """The race before issue 20 (α split evenly over the looks, per pair, futility from the
    first look, the spec's settings of then): printed first, beside the shipped race, on the
    same seed sets."""
    if spec_then.get("seeds_step", 0) is None:
        spec_then["seeds_step"] = max(1, min(settings.seeds_min,
                                             settings.seeds_max - settings.seeds_min))
    return replace(settings, spending="bonferroni", holm=False, pool=False,
                   futility_min_seeds=2, futility_spread="point", **spec_then)


def clear_losers(curves, steps: Sequence[int], pool: Sequence[int], best: int,
                 epsilon: float, window: int) -> dict[int, tuple[float, float]]:
    """Candidates trailing ``best`` over the whole pool by > ε and by ≥ one sd of the paired
    seed differences (effect size ≥ 1): candidate → (mean difference, its sd)."""
    from adrl.results import seed_score

    def scores(c: int) -> np.ndarray:
        return np.array([seed_score([curves[c][s][t] for t in steps], window) for s in pool])

    out = {}
    for c in sorted(curves):
        if c == best:
            continue
        d = scores(best) - scores(c)
        mean, sd = float(d.mean()), float(d.std(ddof=1))
        if mean > epsilon and mean >= sd:
            out[c] = (mean, sd)
    return out


class Figures(NamedTuple):
    """One race setting on one family of seed sets (fractions in [0, 1])."""

    runs: int
    coverage: float
    power: float  # NaN when the fixture has no clear loser
    spend: float
    spend_max: float
    plausible_size: float
    decisive: float
    cpu_spend: float = math.nan  # CPU against the full grid's (NaN: block gains not measured)


def block_gain(blocks: tuple | str, k: int) -> float:
    """Aggregate env steps per CPU second of a k-seed block over one seed's (NaN: unknown)."""
    if blocks == TABULAR:
        return 1.0
    return dict(blocks).get(k, math.nan)  # type: ignore[arg-type]


def cpu_spend(settings, res, seeds: Sequence[int], total: int, blocks: tuple | str) -> float:
    """CPU of the race's blocks against the full grid's (every candidate one block of all
    ``seeds_max`` seeds), each env step of a k-seed block costing 1 / block_gain(k)."""
    from adrl.sweep.decide.settings import seed_blocks

    cut = seed_blocks(settings, seeds)
    cost = sum(at * len(cut[b]) / block_gain(blocks, len(cut[b]))
               for (_, b), at in res.block_reached.items())
    full = len(res.env_steps) * settings.seeds_max * total / block_gain(blocks,
                                                                       settings.seeds_max)
    return cost / full


def figures(settings, curves, steps: Sequence[int], sets: Sequence[Sequence[int]],
            optimal: frozenset[int], losers: Sequence[int], blocks: tuple | str = ()
            ) -> Figures:
    from adrl.sweep.decide.race import run_race

    cands = sorted(curves)
    cov, excl, spend, size, dec, cpu = [], [], [], [], [], []
    for seeds in sets:
        res = run_race(settings, cands, list(seeds), list(steps), curves)
        if not res.finished:
            raise RuntimeError(f"the race on seeds {list(seeds)} wants data the fixture "
                               f"lacks: {res.pending[:1]}")
        cov.append(bool(optimal & set(res.plausible)))
        excl += [c not in res.plausible for c in losers]
        spend.append(res.spend)
        size.append(len(res.plausible))
        dec.append(res.decisive)
        cpu.append(cpu_spend(settings, res, seeds, steps[-1], blocks))
    return Figures(len(sets), float(np.mean(cov)), float(np.mean(excl)) if excl else math.nan,
                   float(np.mean(spend)), float(np.max(spend)), float(np.mean(size)),
                   float(np.mean(dec)), float(np.mean(cpu)))


def _fig_row(label: str, smax: int, kind: str, f: Figures) -> str:
    power = "   -" if math.isnan(f.power) else f"{f.power:>4.0%}"
    cpu = "   -" if math.isnan(f.cpu_spend) else f"{f.cpu_spend:>4.0%}"
    return (f"  {label:<8} seeds {smax:>2} {kind:<8} {f.runs:>4} runs: coverage {f.coverage:>4.0%}"
            f"  power {power}  spend {f.spend:>4.0%} (max {f.spend_max:>4.0%}, CPU {cpu})"
            f"  |plausible| {f.plausible_size:.2f}  decisive {f.decisive:>4.0%}")


def stored_curves(fixture: Fixture) -> tuple[dict[int, dict[int, dict[int, float]]],
                                            list[int], list[int]] | None:
    """The fixture's curves, steps and seed pool (:func:`load_curves`), or None, said in one
    line, while it is not stored or holds only some of its candidates."""
    path = HERE / "fixtures" / fixture.file
    if not path.exists():
        print(f"{fixture.file}: not stored (see benchmarks/fixtures/specs/); skipped")
        return None
    curves, steps, pool = load_curves(path)
    if fixture.candidates and tuple(sorted(curves)) != fixture.candidates:
        print(f"{fixture.file}: Δτ {sorted(curves)} of {list(fixture.candidates)} stored so far "
              "(see benchmarks/fixtures/specs/); skipped")
        return None
    return curves, steps, pool


def bench_fixture(fixture: Fixture, n_sets: int = 200) -> bool | None:
    """Print today's race and the shipped one on one fixture; whether the targets hold
    (None: the fixture is not stored)."""
    from adrl.sweep.decide.settings import score_window

    stored = stored_curves(fixture)
    if stored is None:
        return None
    curves, steps, pool = stored
    base, quick = spec_race(fixture, min(SEEDS_MAX, len(pool)))
    window = score_window(base, steps)
    best = grid_winner(curves, sorted(curves), pool, steps, window)
    optimal = fixture.optimal if fixture.optimal is not None else frozenset({best})
    losers = clear_losers(curves, steps, pool, best, base.epsilon, window)
    real = fixture.optimal is None
    print(f"{fixture.file}: {fixture.what}; Δτ {sorted(curves)}, {len(pool)} seeds, "
          f"{steps[-1]} steps; ground truth Δτ {sorted(optimal)} "
          f"({'best over all seeds' if real else 'exact solver'}); clear losers "
          + (", ".join(f"{c} (trails by {m:.1f} ± {sd:.1f})" for c, (m, sd) in losers.items())
             or "none")
          + f"; race: {base.spending}, Holm {base.holm}, pool {base.pool}, rungs "
            f"{list(base.rungs)}, ε={base.epsilon:g}, seeds {base.seeds_min}+{base.seeds_step}")
    ok = True
    for smax in sorted({min(SEEDS_MAX, len(pool)), min(quick, len(pool))}, reverse=True):
        new, _ = spec_race(fixture, smax)
        sets = seed_sets(pool, smax, n_sets, 0)
        for kind in ("disjoint", "random"):
            if not sets[kind]:
                continue
            old = figures(today(new, **dict(fixture.today)), curves, steps, sets[kind],
                          optimal, list(losers), fixture.blocks)
            now = figures(new, curves, steps, sets[kind], optimal, list(losers),
                          fixture.blocks)
            print(_fig_row("today", smax, kind, old))
            print(_fig_row("shipped", smax, kind, now))
            ok = ok and now.coverage >= COVERAGE
            # A pool of exactly seeds_max seeds has one disjoint set, and its "random
            # subsets" are that set in other orders: not evidence about other seeds (issue 20:
            # 10 seeds leave 10-seed subsets meaningless), so they are printed, not judged.
            judged = kind == "disjoint" or len(pool) > smax
            if smax == SEEDS_MAX and judged:
                ok = ok and (math.isnan(now.power) or now.power >= POWER)
                ok = ok and now.spend <= SPEND["real" if real else "toy"]
            elif smax == SEEDS_MAX:
                print(f"  (random subsets of a {len(pool)}-seed pool are its seeds reordered:"
                      " not judged)")
    print(f"  → targets {'met' if ok else 'missed'} (coverage ≥ {COVERAGE:.0%}; at "
          f"{SEEDS_MAX} seeds power ≥ {POWER:.0%}, spend ≤ "
          f"{SPEND['real' if real else 'toy']:.0%})")
    return ok


def main(n_sets: int = 200) -> bool:
    """Every stored fixture, today's race beside the shipped one; all targets must hold."""
    t0 = time.perf_counter()
    results = [bench_fixture(f, n_sets) for f in FIXTURES]
    print(f"race calibration: {sum(r is not None for r in results)} fixtures in "
          f"{time.perf_counter() - t0:.0f} s; 'disjoint' sets are independent, 'random' "
          f"subsets overlap (not independent)")
    return all(r is not False for r in results)


def explore(fixture: Fixture = FIXTURES[0], n_sets: int = 200) -> None:
    """Other race settings on one fixture, for choosing the shipped one (not a target)."""
    data = load_curves(HERE / "fixtures" / fixture.file)
    base, _ = spec_race(fixture, SEEDS_MAX)
    optimal = fixture.optimal or frozenset({grid_winner(data[0], sorted(data[0]), data[2],
                                                        data[1], 1)})
    for name, settings in variants(base):
        for kind, cal in replay_calibration(data, settings, n_sets, SEEDS_MAX,
                                            optimal=optimal).items():
            print(_row(name, kind, cal))


def variants(base) -> list[tuple[str, object]]:
    """Settings tried beside the shipped one: spending × pooling × Holm × futility."""
    out = []
    for spending in ("pocock", "obf", "bonferroni"):
        for pool in (True, False):
            for holm in (True, False):
                for fmin in (None, base.seeds_min):
                    out.append((f"{spending} pool={pool} holm={holm} fmin={fmin}",
                                replace(base, spending=spending, pool=pool, holm=holm,
                                        futility_min_seeds=fmin)))
    return out


def meets(cal: Calibration) -> bool:
    return (cal.plausible_opt >= TARGETS["plausible_opt"] and cal.best_opt >= TARGETS["best_opt"]
            and cal.spend_mean <= TARGETS["spend_mean"])


def _row(name: str, kind: str, c: Calibration) -> str:
    return (f"{name:<45} {kind:<8} {c.runs:>4} {c.plausible_opt:>7.0%} {c.all_opt:>7.0%} "
            f"{c.best_opt:>6.0%} "
            f"{c.grid_best_opt:>6.0%} {c.decisive:>6.0%} {c.plausible_size:>5.2f} "
            f"{c.spend_mean:>6.0%} {c.spend_min:>5.0%} {c.spend_max:>5.0%} "
            f"{c.seeds_per_cand:>5.1f}  {'met' if meets(c) else '-'}")


def store(sweep_dir: str | Path, out: Path | None = None) -> Path:
    """Keep a full-grid sweep's finished candidates in a fixture (a few KB), named after it.

    A candidate is kept once every one of its trials is COMPLETE; candidates already in the
    fixture are replaced, others kept, so a grid can be generated a candidate at a time
    (``adrl sweep --spec benchmarks/fixtures/specs/X.yaml --aux-delays 2`` into another
    directory, then ``store`` again) and survives a session that ends mid-grid.
    """
    import pandas as pd

    from adrl.results import read_table

    table = read_table(sweep_dir)
    done = [a for a, g in table.groupby("aux_delay") if set(g["trial_state"]) == {"COMPLETE"}]
    if not done:
        raise SystemExit(f"{sweep_dir}: no candidate has finished every trial yet")
    new = table[table["aux_delay"].isin(done)][COLUMNS].astype({"aux_delay": "int64"})
    out = out or HERE / "fixtures" / f"{Path(sweep_dir).name}.parquet"
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.exists():
        old = pd.read_parquet(out)
        new = pd.concat([old[~old["aux_delay"].isin(done)], new], ignore_index=True)
    tmp = out.with_suffix(".tmp")
    new.sort_values(COLUMNS[:3]).to_parquet(tmp, index=False)
    os.replace(tmp, out)
    print(f"{out}: candidates {sorted(int(a) for a in new['aux_delay'].unique())} stored "
          f"({', '.join(str(int(a)) for a in done)} from {sweep_dir})")
    return out


def _cli(argv: list[str]) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd")
    g = sub.add_parser("generate", help="train the full grid into the fixture (resumable)")
    g.add_argument("--out", default=str(FIXTURE))
    g.add_argument("--seeds", type=int, default=20)
    g.add_argument("--total-steps", type=int, default=200_000)
    g.add_argument("--eval-interval", type=int, default=10_000)
    g.add_argument("--eval-episodes", type=int, default=10)
    g.add_argument("--delay", type=int, default=5)
    sub.add_parser("throughput", help="env steps/s of one short trial")
    st = sub.add_parser("store", help="keep a finished full-grid sweep as a fixture")
    st.add_argument("sweep_dir")
    st.add_argument("--out", type=Path, default=None,
                    help="fixture file (default: benchmarks/fixtures/<sweep dir name>.parquet)")
    sub.add_parser("explore", help="other race settings on the toy fixture")
    args = ap.parse_args(argv)
    if args.cmd == "store":
        store(args.sweep_dir, args.out)
    elif args.cmd == "explore":
        explore()
    elif args.cmd == "generate":
        generate(args.out, range(args.seeds), args.total_steps, args.eval_interval,
                 args.eval_episodes, args.delay)
    elif args.cmd == "throughput":
        print(f"{throughput():.0f} env steps/s")
    else:
        sys.exit(0 if main() else 1)


if __name__ == "__main__":
    _cli(sys.argv[1:])
