"""Slow tier: the paper's Figure 3a claim on deterministic Acrobot, Δ=10, at 100k steps.

AD-DQN(Δτ=0) must beat A-DQN on the mean (over 3 seeds) final evaluation return. The run is
a fifth of the paper's 500k steps, so two budget-tied defaults change: ε decays over 40k steps
(the reference code's 40% of the run) instead of 200k, and the learning rate stays constant
(the reference code anneals it over 500k steps, so in its first 100k it stays ≥ 80% of the
start; annealing to 0 within 100k quarters it by step 75k). Everything else is the default
(docs/dqn.md).
Run: ``pytest -m slow tests/agents/test_dqn_learning.py -s`` (prints the figures).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from adrl.config import TrialConfig
from adrl.trial import run_trial

SEEDS = (0, 1, 2)
STEPS = 100_000
HPARAMS = {"eps_decay_steps": 40_000, "lr_anneal": False}


def final_returns(algo: str, aux_delay: int | None) -> list[float]:
    """Final evaluation return (10 episodes) of each seed."""
    out = []
    for seed in SEEDS:
        cfg = TrialConfig(algo=algo, env="Acrobot-v1", delay=10, aux_delay=aux_delay, seed=seed,
                          total_steps=STEPS, eval_interval=STEPS // 4, eval_episodes=10,
                          hparams=HPARAMS)
        t0 = time.perf_counter()
        records = run_trial(cfg)
        curve = [round(r.return_mean, 1) for r in records]
        print(f"{algo} seed={seed}: evals {curve} ({time.perf_counter() - t0:.0f} s)",
              flush=True)
        out.append(records[-1].return_mean)
    return out


@pytest.mark.slow
def test_ad_dqn_beats_a_dqn_on_delayed_acrobot() -> None:
    ad = final_returns("ad-dqn", 0)
    aug = final_returns("a-dqn", None)
    print(f"final return mean±std over seeds: AD-DQN(Δτ=0) {np.mean(ad):.1f}±{np.std(ad):.1f}, "
          f"A-DQN {np.mean(aug):.1f}±{np.std(aug):.1f}")
    assert np.mean(ad) > np.mean(aug)
