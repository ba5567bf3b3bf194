"""The race, calibrated on ground truth: replay it on a stored full grid of the tabular toy.

The toy (``sweeps/toy.yaml``): AD-QL on toy-tradeoff, Δ=5, Δτ ∈ {0..4}; the exact solver
(docs/tabular.md) rates Δτ ∈ {3, 4} optimal (fixed-point value 80). A full grid (every Δτ ×
every seed of a pool) is trained once with :func:`generate` and stored under
``benchmarks/fixtures/``; :func:`replay_calibration` then draws seed sets of ``seeds_max``
from the pool and calls :func:`adrl.sweep.race.run_race` on each, which replays exactly what a
sweep would decide on those seeds (it reads only what it needs; ``spend`` counts only that).

Figures (per race setting, on disjoint seed sets — truly independent — and on random subsets
of the pool — overlapping, so not independent; reported apart):
- plausible ∋ opt: fraction of runs whose plausible set holds a solver-optimal Δτ.
  Target ≥ 95 %. (pl ⊇ opt, printed beside it: holds both, i.e. no optimum was dropped.)
- best opt: fraction whose ``best`` is solver-optimal. Target ≥ 80 %.
- spend: env steps trained as a fraction of the full grid at ``seeds_max`` (mean/min/max).
  Target mean ≤ 40 % (stretch 25 %).
- decisive, seeds per candidate (mean), and the full-grid IQM winner of each seed set for
  comparison (what a sweep without the race would pick, at 100 % spend).

The shipped setting (sweeps/toy.yaml's pruner at ``seeds_max`` = 10) decides met/missed;
the other rows are for choosing settings. ``make bench`` uses the stored fixture and never
regenerates it; regenerate with ``python benchmarks/bench_race.py generate``.
"""

from __future__ import annotations

import argparse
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
    from adrl.sweep.race import run_race, score_window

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
TARGETS = {"plausible_opt": 0.95, "best_opt": 0.80, "spend_mean": 0.40}
STRETCH_SPEND = 0.25


def shipped_settings(seeds_max: int = SEEDS_MAX):
    """sweeps/toy.yaml's race (rungs, confidence, ε; default seed blocks) at ``seeds_max``."""
    from adrl.sweep.race import parse_race
    from adrl.sweep.spec import load_spec

    spec = load_spec(SPEC, {"profile": "quick"})
    return parse_race(dict(spec.pruner_args), seeds_max, spec.score_window)


def variants(base) -> list[tuple[str, object]]:
    """The settings tried beside the shipped one: rungs × ε × seed blocks."""
    out = []
    for rungs in ((0.75, 1.0), (0.5, 1.0), (0.5, 0.75, 1.0)):
        for eps in (0.0, 1.0, 2.0):
            for step in (2, 3):
                out.append((f"rungs {list(rungs)} ε={eps:g} seeds 3+{step}",
                            replace(base, rungs=rungs, epsilon=eps, seeds_min=3,
                                    seeds_step=step)))
    # Bigger first blocks (3 seeds give t with 2 df: no look can decide) and a lower confidence.
    for rungs, eps, smin, step, conf in (((0.5, 1.0), 2.0, 5, 5, 0.95),
                                         ((0.75, 1.0), 2.0, 5, 5, 0.95),
                                         ((0.5, 1.0), 0.0, 5, 5, 0.95),
                                         ((0.5, 1.0), 2.0, 4, 3, 0.95),
                                         ((0.5, 1.0), 2.0, 3, 2, 0.80),
                                         ((0.75, 1.0), 2.0, 3, 3, 0.80)):
        conf_s = "" if conf == 0.95 else f" conf {conf:g}"
        out.append((f"rungs {list(rungs)} ε={eps:g} seeds {smin}+{step}{conf_s}",
                    replace(base, rungs=rungs, epsilon=eps, seeds_min=smin, seeds_step=step,
                            confidence=conf)))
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


def main(n_sets: int = 200) -> bool:
    """Both ground-truth settings; the targets must hold on each."""
    ok = True
    for fixture, optimal, delay in ((FIXTURE, OPTIMAL, 5), (FIXTURE_D4, OPTIMAL_D4, 4)):
        ok = calibrate_fixture(fixture, optimal, delay, n_sets) and ok
    return ok


def calibrate_fixture(fixture: str | Path = FIXTURE, optimal: frozenset[int] = OPTIMAL,
                      delay: int = 5, n_sets: int = 200) -> bool:
    """Print the calibration table of one stored grid; whether the shipped race meets it."""
    if not Path(fixture).exists():
        print(f"no fixture at {fixture}: run `python benchmarks/bench_race.py generate` "
              "(≈ 30 min on one core); target missed")
        return False
    data = load_curves(fixture)
    curves, steps, pool = data
    cands = sorted(curves)
    from adrl.sweep.race import score_window

    base = shipped_settings()
    window = score_window(base, steps)
    pool_best = grid_winner(curves, cands, pool, steps, window)
    print(f"fixture {Path(fixture).name}: AD-QL toy-tradeoff Δ={delay}, Δτ {cands}, "
          f"{len(pool)} seeds, {steps[-1]} steps, eval every {steps[1] - steps[0]}; "
          f"solver-optimal Δτ {sorted(optimal)}; full-pool IQM winner Δτ={pool_best}")
    print(f"seed sets of {SEEDS_MAX}: 'disjoint' = {len(pool) // SEEDS_MAX} independent sets; "
          f"'random' = {n_sets} random subsets (overlapping, not independent)")
    print(f"{'setting':<45} {'sets':<8} {'runs':>4} {'pl∋opt':>7} {'pl⊇opt':>7} {'best':>6} "
          f"{'grid':>6} "
          f"{'decis':>6} {'|pl|':>5} {'spend':>6} {'min':>5} {'max':>5} {'seeds':>5}")
    t0 = time.perf_counter()
    shipped = replay_calibration(data, base, n_sets, SEEDS_MAX, optimal=optimal)
    name = (f"shipped: rungs {list(base.rungs)} ε={base.epsilon:g} seeds "
            f"{base.seeds_min}+{base.seeds_step}")
    for kind, cal in shipped.items():
        print(_row(name, kind, cal))
    for vname, settings in variants(base):
        for kind, cal in replay_calibration(data, settings, n_sets, SEEDS_MAX,
                                            optimal=optimal).items():
            print(_row(vname, kind, cal))
    print(f"(pl∋opt / pl⊇opt: plausible set holds one of / all of Δτ {sorted(optimal)}; "
          f"best/grid: the race's / the full grid's IQM pick is optimal; "
          f"spend: of the full grid at {SEEDS_MAX} seeds; "
          f"seeds: per candidate; {time.perf_counter() - t0:.0f} s)")
    ok = all(meets(c) for c in shipped.values())
    d, r = shipped["disjoint"], shipped["random"]
    print(f"Δ={delay}, shipped race at seeds_max={SEEDS_MAX}: plausible ∋ optimal "
          f"{d.plausible_opt:.0%} disjoint / {r.plausible_opt:.0%} random (target ≥ 95 %); "
          f"best optimal "
          f"{d.best_opt:.0%} / {r.best_opt:.0%} (target ≥ 80 %); mean spend {d.spend_mean:.0%} / "
          f"{r.spend_mean:.0%} (target ≤ 40 %, stretch ≤ 25 %: "
          f"{'met' if max(d.spend_mean, r.spend_mean) <= STRETCH_SPEND else 'missed'}) — "
          f"targets {'met' if ok else 'missed'} (judged on both kinds of sets)")
    return ok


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
    args = ap.parse_args(argv)
    if args.cmd == "generate":
        generate(args.out, range(args.seeds), args.total_steps, args.eval_interval,
                 args.eval_episodes, args.delay)
    elif args.cmd == "throughput":
        print(f"{throughput():.0f} env steps/s")
    else:
        sys.exit(0 if main() else 1)


if __name__ == "__main__":
    _cli(sys.argv[1:])
