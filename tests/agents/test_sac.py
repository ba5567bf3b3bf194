"""Delay-free SAC: Δ forced to 0 — hand-checked target and loss, views, smoke."""

from __future__ import annotations

import numpy as np
import pytest

from adrl.agents import a_sac as sac  # `--algo sac` is a-sac with Δ forced to 0
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from adrl.trial import Trial, run_trial
from tests.agents.sac_testing import (
    FakeReplay,
    fix_sample,
    hand_batch,
    make_constant,
    tiny_config,
    widths_seen,
)

S, A = 3, 1  # Pendulum-v1


def _agent(**kw):
    return sac.build(tiny_config("sac", delay=3, **kw), env_spaces("Pendulum-v1"))


def test_td_target_hand_numbers():
    # v = min(5, 3) − 0.2·2 = 2.6 → y = (1 + 0.9·2.6, 2) (second terminated); Q ≡ 0 → 2·mean(y²)
    agent = _agent()
    fix_sample(agent.actor, 0.0, 2.0)
    make_constant(agent.critic_target, 5.0, 3.0)
    make_constant(agent.critic, 0.0, 0.0)
    replay = FakeReplay(hand_batch(S, A, delay=0, aux_delay=None))
    agent.update(replay, 5)
    assert agent.metrics()["critic_loss"] == pytest.approx(3.34**2 + 4.0, rel=1e-5)
    assert "actor_loss" not in agent.metrics()
    call = replay.calls[0]
    assert (call["delay"], call.get("aux_delay"), call["n_step"]) == (0, None, 3)


def test_actor_loss_uses_min_of_twin_critics():
    # 0.2·2 − min(5, 3) = −2.6
    agent = _agent(actor_every=1, critic_lr=1e-12, actor_lr=1e-12)
    fix_sample(agent.actor, 0.0, 2.0)
    make_constant(agent.critic, 5.0, 3.0)
    agent.update(FakeReplay(hand_batch(S, A, delay=0, aux_delay=None)), 5)
    assert agent.metrics()["actor_loss"] == pytest.approx(-2.6, rel=1e-5)
    assert agent.metrics()["alpha"] == pytest.approx(0.2)


@pytest.mark.parametrize("delay", [1, 4])
def test_networks_read_the_right_views(delay):
    config = TrialConfig(algo="sac", env="Pendulum-v1", delay=delay, seed=0, total_steps=12,
                         eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    trial = Trial(config)
    trial.run()
    actor_w, critic_w = widths_seen(trial.agent.actor), widths_seen(trial.agent.critic.q1)
    trial.agent.update(trial.replay, 14)
    trial.agent.act(trial.env.view(trial.delay), None, explore=True)
    assert set(actor_w) == {S}
    assert set(critic_w) == {S + A}
    trial.close()


def test_evaluation_is_deterministic_unless_eval_sample():
    x = np.linspace(-1, 1, S + 0 * A).astype(np.float32)
    agent = _agent()
    assert np.array_equal(agent.act(x, None, explore=False), agent.act(x, None, explore=False))
    sampler = sac.build(tiny_config("sac", delay=3).replace(eval_sample=True),
                          env_spaces("Pendulum-v1"))
    assert not np.array_equal(sampler.act(x, None, explore=False),
                              sampler.act(x, None, explore=False))


@pytest.mark.parametrize(("env", "delay"), [("Pendulum-v1", 5), ("InvertedPendulum-v4", 3)])
def test_smoke(env, delay):
    config = TrialConfig(algo="sac", env=env, delay=delay, seed=2, total_steps=200,
                         eval_interval=200, eval_episodes=1,
                         hparams={"learning_starts": 100, "batch_size": 32, "hidden": (32, 32)})
    (record,) = run_trial(config)
    assert record.step == 200 and np.isfinite(record.return_mean)
    assert {"critic_loss", "q_mean", "actor_loss", "alpha"} <= set(record.metrics)


def test_runs_delay_free_whatever_the_tasks_delay():
    config = tiny_config("sac", delay=7)
    assert config.effective_delay == 0
    trial = Trial(config)
    assert trial.env.observation_space.shape == (S,)
    assert trial.agent.actor.body[0].in_features == S
    trial.close()
