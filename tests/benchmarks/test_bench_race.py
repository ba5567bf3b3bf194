"""benchmarks/bench_race.py's counting, on tiny synthetic full grids built here."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from adrl.results import eval_steps
from adrl.sweep.decide.race import run_race
from adrl.sweep.decide.settings import RaceSettings
from tests.benchmarks import load

STEPS = eval_steps(100, 10)


@pytest.fixture(scope="module")
def bench():
    return load("bench_race")


def _fixture(path: Path, means: dict[int, float], n_seeds: int, noise: float,
             seed: int = 0) -> Path:
    """A tidy full grid: return = mean + per-(Δτ, seed) offset + per-eval noise, flat in t."""
    rng = np.random.default_rng(seed)
    rows = []
    for aux, m in means.items():
        for s in range(n_seeds):
            off = rng.normal(0.0, noise)
            rows += [(aux, s, t, m + off + rng.normal(0.0, noise / 4)) for t in STEPS]
    pd.DataFrame(rows, columns=["aux_delay", "seed", "step", "return_mean"]).to_parquet(path)
    return path


def test_clear_winner_is_always_plausible_and_cheap(bench, tmp_path):
    fx = _fixture(tmp_path / "clear.parquet", {0: 50.0, 1: 60.0, 2: 90.0}, 12, 1.0)
    settings = RaceSettings(rungs=(0.5, 1.0), epsilon=0.0, seeds_min=3, seeds_step=2,
                            seeds_max=6)
    out = bench.replay_calibration(fx, settings, n_sets=7, seeds_max=6, rng_seed=1,
                                   optimal=frozenset({2}))
    d, r = out["disjoint"], out["random"]
    assert (d.runs, r.runs) == (2, 7)  # 12 // 6 independent sets; 7 random subsets
    for cal in (d, r):
        assert cal.plausible_opt == cal.best_opt == cal.grid_best_opt == cal.decisive == 1.0
        assert cal.plausible_size == cal.all_opt == 1.0
        # Gaps of 30 and 40 with sd ≈ 1.4, on the first block (3 seeds): Δτ=1 drops at half
        # the budget, Δτ=0 (protected until the last rung) at the end, so the race stops
        # after one block: spend = 3 seeds × (100 + 100 + 50) / (3 × 6 × 100) = 5/12.
        for spend in (cal.spend_mean, cal.spend_min, cal.spend_max):
            assert spend == pytest.approx(5 / 12)
        assert cal.seeds_per_cand == 3.0


def test_counts_match_run_race_by_hand(bench, tmp_path):
    # Two candidates 0.5 apart under noise 3: the race often cannot separate them.
    fx = _fixture(tmp_path / "close.parquet", {0: 70.0, 1: 70.5, 2: 40.0}, 9, 3.0, seed=3)
    curves, steps, pool = bench.load_curves(fx)
    assert (sorted(curves), steps, pool) == ([0, 1, 2], STEPS, list(range(9)))
    settings = RaceSettings(rungs=(1.0,), epsilon=0.0, seeds_min=2, seeds_step=1,
                            seeds_max=3)
    sets = bench.seed_sets(pool, 3, 5, rng_seed=2)
    assert len(sets["disjoint"]) == 3
    assert sorted(s for x in sets["disjoint"] for s in x) == pool  # a partition of the pool
    assert all(len(set(x)) == 3 for x in sets["random"])
    for kind, chosen in sets.items():
        cal = bench.calibrate(settings, curves, steps, chosen, optimal=frozenset({1}))
        results = [run_race(settings, [0, 1, 2], x, steps, curves) for x in chosen]
        n = len(chosen)
        assert cal.runs == n, kind
        assert cal.plausible_opt == sum(1 in r.plausible for r in results) / n
        assert cal.best_opt == sum(r.best == 1 for r in results) / n
        assert cal.decisive == sum(r.decisive for r in results) / n
        assert cal.spend_mean == pytest.approx(np.mean([r.spend for r in results]))
        assert cal.spend_max == max(r.spend for r in results)
        assert cal.plausible_size == np.mean([len(r.plausible) for r in results])
        assert cal.all_opt == cal.plausible_opt  # one optimal candidate: ∋ and ⊇ agree
    # The replay uses the same draws as seed_sets for the same rng seed.
    out = bench.replay_calibration(fx, settings, n_sets=5, seeds_max=3, rng_seed=2,
                                   optimal=frozenset({1}))
    assert out["random"] == bench.calibrate(settings, curves, steps, sets["random"],
                                            optimal=frozenset({1}))


def test_partial_seed_is_left_out_of_the_pool(bench, tmp_path):
    fx = _fixture(tmp_path / "partial.parquet", {0: 1.0, 1: 2.0}, 4, 1.0)
    df = pd.read_parquet(fx)
    df = df[~((df["aux_delay"] == 1) & (df["seed"] == 3))]  # an interrupted (Δτ=1, seed 3)
    df.to_parquet(fx)
    assert bench.load_curves(fx)[2] == [0, 1, 2]
    with pytest.raises(ValueError, match="fewer than seeds_max"):
        bench.replay_calibration(fx, RaceSettings(seeds_max=3), seeds_max=4)


def test_cpu_spend_weighs_each_block_by_its_measured_gain(bench, tmp_path):
    # The clear winner of the first test: the race stops after its first block (3 seeds), Δτ=1
    # at half the budget, Δτ=0 and 2 at the end: 3 × (100 + 50 + 100) env steps in blocks of 3.
    fx = _fixture(tmp_path / "clear.parquet", {0: 50.0, 1: 60.0, 2: 90.0}, 6, 1.0)
    curves, steps, pool = bench.load_curves(fx)
    settings = RaceSettings(rungs=(0.5, 1.0), epsilon=0.0, seeds_min=3, seeds_step=2,
                            seeds_max=6)
    res = run_race(settings, [0, 1, 2], pool, steps, curves)
    assert res.spend == pytest.approx(750 / 1800)
    # A 3-seed block trains 2× as fast per seed as one seed, a 6-seed block 4×: the race pays
    # 750 / 2 CPU units, the full grid 3 × 6 × 100 / 4.
    gains = ((1, 1.0), (3, 2.0), (6, 4.0))
    assert bench.cpu_spend(settings, res, pool, 100, gains) == pytest.approx(375 / 450)
    assert bench.cpu_spend(settings, res, pool, 100, bench.TABULAR) == pytest.approx(res.spend)
    assert np.isnan(bench.cpu_spend(settings, res, pool, 100, ((1, 1.0),)))  # 3 not measured
