"""DQN: the delay-free reference (Δ forced to 0) — smoke run and input size."""

from __future__ import annotations

import torch

from adrl.agents import a_dqn as dqn  # `--algo dqn` is a-dqn with Δ forced to 0
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from adrl.trial import run_trial

torch.set_num_threads(1)  # as the trial runner does; two threads crawl on a busy machine


def test_runs_delay_free_on_a_delayed_task() -> None:
    cfg = TrialConfig(algo="dqn", env="Acrobot-v1", delay=10, seed=0, total_steps=1500,
                      eval_interval=750, eval_episodes=1,
                      hparams={"hidden": (32, 32), "batch_size": 32, "learning_starts": 100})
    assert cfg.effective_delay == 0
    agent = dqn.build(cfg, env_spaces("Acrobot-v1"))
    assert agent.q.net[0].in_features == 6  # the true state s_t only
    records = run_trial(cfg)
    assert [r.step for r in records] == [750, 1500]
    assert all(-500.0 <= r.return_mean <= 0.0 for r in records)
    assert {"loss", "q_mean"} <= set(records[-1].metrics)
