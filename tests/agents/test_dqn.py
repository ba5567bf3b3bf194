"""DQN: the delay-free reference (Δ forced to 0) — smoke run and input size."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from adrl.agents import a_dqn as dqn  # `--algo dqn` is a-dqn with Δ forced to 0
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from adrl.trial import Trial
from tests.agents import dqn_testing as dt

torch.set_num_threads(1)  # as the trial runner does; two threads crawl on a busy machine


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_runs_delay_free_on_a_delayed_task() -> None:
    cfg = TrialConfig(algo="dqn", env="Acrobot-v1", delay=10, seed=0, total_steps=1500,
                      eval_interval=750, eval_episodes=1,
                      hparams={"hidden": (32, 32), "batch_size": 32, "learning_starts": 100})
    assert cfg.effective_delay == 0
    agent = dqn.build(cfg, env_spaces("Acrobot-v1"))
    assert agent.q.net[0].weight.shape[1] == 6  # the true state s_t only
    trial = Trial(cfg.replace(hparams={**dataclasses.asdict(cfg.hparams), **dt.SMOKE_LR}))
    (records,) = trial.run()
    assert [r.step for r in records] == [750, 1500]
    assert {"loss", "q_mean"} <= set(records[-1].metrics)
    # The replay's Δ = 0 view is s_t; every reward is −1, so Q must have come down from its
    # ≈ 0 start without passing −1/(1 − γ) (dqn_testing.SMOKE_LR).
    s = trial.replay.sample(512, delay=0, rngs=[np.random.default_rng(0)]).obs
    assert s.shape == (1, 512, 6)
    assert dt.ACROBOT_Q_FLOOR < dt.mean_greedy_q(trial.agent.q.net, s) < -1.0  # type: ignore[attr-defined]
    assert dt.ACROBOT_Q_FLOOR < records[-1].metrics["q_mean"] < -1.0
