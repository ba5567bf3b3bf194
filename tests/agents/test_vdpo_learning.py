"""Slow tier: VDPO learns Pendulum-v1 with Δ = 5 (``make test-slow``), next to DIDA's check.

One block of 3 seeds, ``ADRL_VDPO_STEPS`` env steps (default 10k), every one counted once: the
reference SAC on s_t and π_D share them (the trial's budget). The configuration is the parity
run's against the authors' code (docs/evidence/sac-parity.md): VDPO's defaults
but a narrower belief (E = 64; the authors' 256 costs about ten times more per step) and a
1k-step warm-up. That run, ``adrl train --algo vdpo --env Pendulum-v1 --delay 5 --steps 10000
--seeds 0,1,2 --set embedding_dim=64 --set learning_starts=1000 --eval-interval 2500
--eval-episodes 10``, gave π_D −127.5, −158.8, −171.2 (mean −152.5) at 10k against
``random``'s −1227.0 (1916 s wall for the block, under load); this test gave the same figures
(1920 s, 2026-12-17). Checks: π_D's final return on x_t
(the delayed task) clearly beats ``random``'s. Figures are printed (run with ``-s``) and written
to ``$ADRL_LEARNING_OUT`` if set.
"""

from __future__ import annotations

import json
import os
import time

import numpy as np
import pytest

ENV, DELAY, SEEDS, EPISODES = "Pendulum-v1", 5, (0, 1, 2), 10
STEPS = int(os.environ.get("ADRL_VDPO_STEPS", "10000"))
HPARAMS = {"learning_starts": 1000, "embedding_dim": 64}
MARGIN = 500.0  # "clearly beats" random (about -1200 on Pendulum; solved: -150 to -300)


@pytest.fixture(scope="module")
def returns() -> dict[str, list[float]]:
    import torch

    from adrl.config import TrialConfig
    from adrl.trial import run_trial

    torch.set_num_threads(1)
    t0 = time.perf_counter()
    config = TrialConfig(algo="vdpo", env=ENV, delay=DELAY, seed=SEEDS[0], total_steps=STEPS,
                         eval_interval=STEPS // 4, eval_episodes=EPISODES, hparams=HPARAMS)
    records = run_trial(config, seeds=SEEDS)
    out = {"vdpo": [mine[-1].return_mean for mine in records],
           "vdpo_curve": [float(np.mean([mine[i].return_mean for mine in records]))
                          for i in range(len(records[0]))],
           "kl_loss": [mine[-1].metrics.get("kl_loss", float("nan")) for mine in records],
           "belief_loss": [mine[-1].metrics["belief_loss"] for mine in records],
           "reference_taken": [mine[-1].metrics.get("reference_taken", float("nan"))
                               for mine in records],
           "vdpo_wall_s": [time.perf_counter() - t0]}
    rand = TrialConfig(algo="random", env=ENV, delay=DELAY, seed=SEEDS[0], total_steps=STEPS,
                       eval_interval=STEPS, eval_episodes=EPISODES)
    out["random"] = [mine[-1].return_mean for mine in run_trial(rand, seeds=SEEDS)]
    for name, values in out.items():
        print(f"{name:15s} per point {np.round(values, 3).tolist()} mean {np.mean(values):.1f}")
    if os.environ.get("ADRL_LEARNING_OUT"):
        with open(os.environ["ADRL_LEARNING_OUT"], "w") as f:
            json.dump(out, f, indent=2)
    return out


@pytest.mark.slow
@pytest.mark.timeout(7200)
def test_vdpo_clearly_beats_random(returns: dict[str, list[float]]) -> None:
    assert np.mean(returns["vdpo"]) > np.mean(returns["random"]) + MARGIN
