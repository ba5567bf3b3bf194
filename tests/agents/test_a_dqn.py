"""A-DQN: DQN on the augmented state x_t (input size, acting, smoke run, resume)."""

from __future__ import annotations

import numpy as np
import torch

from adrl.agents import a_dqn
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from adrl.trial import run_trial

torch.set_num_threads(1)  # as the trial runner does; two threads crawl on a busy machine
SMALL = {"hidden": (32, 32), "batch_size": 32, "learning_starts": 100, "buffer_size": 2000,
         "target_update_freq": 50}


def config(total_steps: int = 1500, seed: int = 0) -> TrialConfig:
    return TrialConfig(algo="a-dqn", env="Acrobot-v1", delay=10, seed=seed,
                       total_steps=total_steps, eval_interval=750, eval_episodes=1,
                       hparams=SMALL)


def test_acts_on_the_augmented_state() -> None:
    agent = a_dqn.build(config(), env_spaces("Acrobot-v1"))
    assert agent.q.net[0].in_features == 6 + 10 * 3  # S + Δ·A
    x = np.random.default_rng(0).standard_normal(36).astype(np.float32)
    with torch.no_grad():
        expected = int(agent.q.net(torch.from_numpy(x)[None]).argmax())
    assert agent.act(x, None, explore=False) == expected
    agent.step = 0  # ε = 1
    assert {agent.act(x, None, explore=True) for _ in range(200)} == {0, 1, 2}


def test_smoke_acrobot_delay_10() -> None:
    records = run_trial(config())
    assert [r.step for r in records] == [750, 1500]
    assert all(-500.0 <= r.return_mean <= 0.0 for r in records)
    m = records[-1].metrics
    assert {"loss", "q_mean", "epsilon", "lr"} <= set(m)
    assert m["epsilon"] < 1.0 and m["loss"] >= 0.0


def test_resumes_from_a_checkpoint(tmp_path) -> None:  # type: ignore[no-untyped-def]
    from adrl.trial import Trial

    cfg = config(total_steps=600, seed=5).replace(eval_interval=300)

    def save_first(record, trial):  # type: ignore[no-untyped-def]
        if record.step == 300:
            trial.save(tmp_path / "ckpt")

    run_trial(cfg, save_first)
    resumed = Trial.restore(cfg, tmp_path / "ckpt")
    assert resumed.agent.step == 300  # type: ignore[attr-defined]
    records = resumed.run()
    assert [r.step for r in records] == [300, 600]
