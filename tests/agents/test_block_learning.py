"""Slow tier: a seed learns the same in a block as alone (statistically — the AD agents' coin
is one draw per block, and stacked matmuls round differently from single ones).

AD-DQN(Δτ=0) on CartPole-v1 with Δ=2: seeds 0–3 as one 4-seed block and as four single-seed
runs. Both sets must learn (well above a random policy's ≈ 22) and their mean final returns
must agree within their 95 % intervals (overlapping t intervals over the 4 seeds).
Run: ``pytest -m slow tests/agents/test_block_learning.py -s`` (prints the figures).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from adrl.config import TrialConfig
from adrl.trial import run_trial

SEEDS = (0, 1, 2, 3)
STEPS = 20_000
HPARAMS = {"learning_starts": 1000, "eps_decay_steps": 8000, "lr": 1e-3, "lr_anneal": False,
           "target_update_freq": 250, "buffer_size": 20_000, "train_freq": 2}


def _config(seed: int) -> TrialConfig:
    return TrialConfig(algo="ad-dqn", env="CartPole-v1", delay=2, aux_delay=0, seed=seed,
                       total_steps=STEPS, eval_interval=STEPS // 2, eval_episodes=10,
                       hparams=HPARAMS)


def _interval(values: list[float]) -> tuple[float, float]:
    mean, sem = float(np.mean(values)), float(stats.sem(values))
    half = float(stats.t.ppf(0.975, len(values) - 1)) * sem
    return mean - half, mean + half


@pytest.mark.slow
def test_a_block_learns_like_its_seeds_alone() -> None:
    block = [r[-1].return_mean for r in run_trial(_config(SEEDS[0]), seeds=SEEDS)]
    alone = [run_trial(_config(s))[0][-1].return_mean for s in SEEDS]
    lo_b, hi_b = _interval(block)
    lo_a, hi_a = _interval(alone)
    print(f"block {np.round(block, 1)} → [{lo_b:.1f}, {hi_b:.1f}]; "
          f"alone {np.round(alone, 1)} → [{lo_a:.1f}, {hi_a:.1f}]")
    assert min(np.mean(block), np.mean(alone)) > 60.0  # both learned (random ≈ 22)
    assert lo_b <= hi_a and lo_a <= hi_b  # the intervals overlap
