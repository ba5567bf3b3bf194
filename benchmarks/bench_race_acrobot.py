"""The race on a real environment: replayed on a stored AD-DQN Acrobot full grid.

The fixture (``benchmarks/fixtures/acrobot_d10_p0.1_100k.parquet``): AD-DQN on stochastic
Acrobot-v1 (p = 0.1), Δ = 10, Δτ ∈ {0, 2, 5, 8}, 10 seeds each, 100k env steps (the
``acrobot.yaml`` quick profile's hyper-parameters), evaluations every 10k with 5 episodes —
computed once in full with ``pruner: none`` (command below) and stored as (aux_delay, seed,
step, return_mean) rows. There is no exact answer here, so the reference is the full grid's
own pick on all 10 seeds (highest IQM of the seeds' scores, the report's rule) together with
the candidates its intervals cannot separate from it.

Each replay draws a random subset of ``SEEDS_MAX`` seeds (overlapping subsets: not
independent) and runs :func:`adrl.sweep.race.run_race` with the shipped spec's race settings
on it. Figures: how often the full grid's Δτ_best is in the plausible set, how often the race's
best is it, how often the answer is decisive, and the spend against that subset's full grid.
No target: the issue asks for these figures, not a threshold.

    adrl sweep --spec acrobot --pruner none --aux-delays 0,2,5,8 --seeds 10 --workers 2 \\
        --no-probe --no-report --out runs/acro-full     # ≈ 40 min on one busy core here
    python benchmarks/bench_race_acrobot.py store runs/acro-full   # → the fixture
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
FIXTURE = HERE / "fixtures" / "acrobot_d10_p0.1_100k.parquet"
SPEC = HERE.parent / "sweeps" / "acrobot.yaml"
SEEDS_MAX = 6
N_SETS = 200


def store(sweep_dir: str | Path, out: Path = FIXTURE) -> Path:
    """Keep a finished full-grid sweep's returns as the fixture (a few KB)."""
    from adrl.results import read_table

    table = read_table(sweep_dir)
    if set(table["trial_state"]) != {"COMPLETE"}:
        raise SystemExit(f"{sweep_dir}: not a finished full grid ({set(table['trial_state'])})")
    cols = ["aux_delay", "seed", "step", "return_mean"]
    out.parent.mkdir(parents=True, exist_ok=True)
    table[cols].astype({"aux_delay": "int64"}).sort_values(cols[:3]).to_parquet(out, index=False)
    return out


def settings(seeds_max: int = SEEDS_MAX):
    """The acrobot spec's race settings, capped at ``seeds_max`` seeds."""
    from dataclasses import replace

    from adrl.sweep.spec import load_spec

    race = load_spec(SPEC, {"profile": "paper"}).race
    return replace(race, seeds_max=seeds_max, seeds_min=min(race.seeds_min, seeds_max))


def main(fixture: Path = FIXTURE) -> bool:
    if str(HERE) not in sys.path:  # benchmarks/run.py loads this file by path
        sys.path.insert(0, str(HERE))
    from bench_race import grid_winner, load_curves

    from adrl.report import stats
    from adrl.results import interquartile_mean, seed_score
    from adrl.sweep.race import run_race, score_window

    if not fixture.exists():
        print(f"no fixture at {fixture} (see this file's docstring); nothing to replay")
        return True
    curves, steps, pool = load_curves(fixture)
    cands = sorted(curves)
    race = settings()
    window = score_window(race, steps)
    best = grid_winner(curves, cands, pool, steps, window)
    scores = {c: np.array([seed_score([curves[c][s][t] for t in steps], window) for s in pool])
              for c in cands}
    rng = np.random.default_rng(0)
    lo_hi = {c: stats.stratified_bootstrap_ci([scores[c]], rng, n_boot=2000) for c in cands}
    tied = [c for c in cands if c != best and stats.intervals_overlap(lo_hi[best], lo_hi[c])]
    print(f"fixture {fixture.name}: AD-DQN Acrobot-v1 p=0.1 Δ=10, Δτ {cands}, {len(pool)} seeds, "
          f"{steps[-1]} steps; full-grid IQM per Δτ "
          + ", ".join(f"{c}: {float(interquartile_mean(scores[c])):.1f}" for c in cands)
          + f"; Δτ_best = {best}, its 95 % interval overlaps Δτ {tied or 'none'}")
    print(f"race settings: rungs {list(race.rungs)}, ε={race.epsilon:g}, confidence "
          f"{race.confidence:g}, seeds {race.seeds_min}+{race.seeds_step} up to {race.seeds_max}")
    sets = [sorted(rng.choice(pool, size=SEEDS_MAX, replace=False).tolist())
            for _ in range(N_SETS)]
    rows = []
    for seeds in sets:
        res = run_race(race, cands, seeds, steps, curves)
        rows.append((best in res.plausible, res.best == best, res.decisive, res.spend,
                     len(res.plausible), set(tied) | {best} >= set(res.plausible)))
    a = np.array(rows, dtype=float)
    print(f"{N_SETS} random subsets of {SEEDS_MAX} seeds (overlapping, not independent): full "
          f"grid's Δτ_best in the plausible set {a[:, 0].mean():.0%}; race's best = it "
          f"{a[:, 1].mean():.0%}; decisive {a[:, 2].mean():.0%}; plausible set size "
          f"{a[:, 4].mean():.2f}, inside the full grid's tied set {a[:, 5].mean():.0%}; spend "
          f"{a[:, 3].mean():.0%} (min {a[:, 3].min():.0%}, max {a[:, 3].max():.0%}) of the "
          f"subset's full grid")
    return True


if __name__ == "__main__":
    sys.path.insert(0, str(HERE))
    if len(sys.argv) == 3 and sys.argv[1] == "store":
        print(store(sys.argv[2]))
    else:
        main()
