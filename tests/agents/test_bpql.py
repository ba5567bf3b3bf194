"""BPQL: actor on x_t, critic on s_t — one update by hand, views, smoke."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from adrl.agents import bpql
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from adrl.trial import Trial, run_trial
from tests.agents.sac_testing import (
    ADAM_EPS,
    FakeReplay,
    adam_first_step,
    assert_both_sides_win,
    assert_grads,
    assert_params,
    batch_tensors_by_hand,
    fixed_noise,
    grads,
    hand_q,
    hand_sample,
    hand_set,
    loss_and_grads,
    params,
    polyak,
    tiny_config,
    value_batch,
    value_config,
    widths_seen,
)

S, A = 3, 1  # Pendulum-v1


def _agent(**kw):
    return bpql.build(tiny_config("bpql", delay=3, **kw), env_spaces("Pendulum-v1"))


def _hand_update(monkeypatch, **hp):
    """One update of a hand-set agent on the value batch, and that batch as tensors."""
    agent = bpql.build(value_config("bpql", delay=3, **hp), env_spaces("Pendulum-v1"))
    hand_set(agent)
    before = {name: params(getattr(agent, name)) for name in ("actor", "critic", "critic_target")}
    log_alpha0 = agent.alpha.log_alpha.item()
    batch = value_batch(S, A, 3, 0)  # aux views at delay 0: the true states s_t, s_{t+m}
    replay = FakeReplay(batch)
    with fixed_noise(monkeypatch, agent.gen):
        agent.update(replay, 4)
    return agent, replay, before, log_alpha0, batch_tensors_by_hand(batch)


def test_one_update_by_hand(monkeypatch):
    """Target, critic loss and gradients, critic step, actor loss and gradients, actor step,
    α step and Polyak update of one ``update`` (actor_every = 1), all computed by hand:

        y = r^(n) + γ^m (1 − term) · (min_i Q̂_i(s_{t+m}, â') − α log π(â'|x_{t+m})),
            â' ~ π(x_{t+m})
        L_Q = Σ_i mean (Q_i(s_t, a_t) − y)²
        L_π = mean[α log π(â|x_t) − min_i Q_i(s_t, â)]   (Q after its step),  â ~ π(x_t)
        J(log α) = mean[−α (log π(â|x_t) − |A|)]
    """
    agent, replay, p0, log_alpha0, b = _hand_update(monkeypatch)
    hp = agent.hp
    x, s, a, r = b["obs"], b["aux_obs"], b["action"], b["reward"]
    x2, s2 = b["next_obs"], b["next_aux_obs"]
    assert x.shape[-1] == S + 3 * A and s.shape[-1] == S
    alpha = hp.init_alpha
    (call,) = replay.calls
    assert (call["delay"], call["aux_delay"], call["n_step"], call["gamma"]) == (
        3, 0, hp.n_step, 0.9)

    # Target critics on the true next state s_{t+m}; the next action from π on x_{t+m}.
    a2, logp2 = hand_sample(p0["actor"], x2)
    qt1, qt2 = (hand_q(p0["critic_target"], h, s2, a2) for h in ("q1", "q2"))
    assert_both_sides_win(qt1, qt2, "target min")
    y = r + b["discount"] * (1.0 - b["terminated"]) * (torch.minimum(qt1, qt2) - alpha * logp2)

    def critic_loss(p):
        return sum(((hand_q(p, h, s, a) - y) ** 2).mean() for h in ("q1", "q2"))

    loss_q, g_q = loss_and_grads(p0["critic"], critic_loss)
    assert agent.metrics()["critic_loss"] == pytest.approx(loss_q, rel=1e-5)
    assert_grads(grads(agent.critic), g_q, "critic")
    q_after = adam_first_step(p0["critic"], g_q, hp.critic_lr)
    assert_params(params(agent.critic), q_after, "critic")

    # Actor on x_t, judged by the updated online critics on s_t.
    a_new, _ = hand_sample(p0["actor"], x)
    assert_both_sides_win(hand_q(q_after, "q1", s, a_new), hand_q(q_after, "q2", s, a_new),
                          "actor min")

    def actor_loss(p):
        a_hat, logp = hand_sample(p, x)
        q = torch.minimum(hand_q(q_after, "q1", s, a_hat), hand_q(q_after, "q2", s, a_hat))
        return (alpha * logp - q).mean()

    loss_pi, g_pi = loss_and_grads(p0["actor"], actor_loss)
    assert agent.metrics()["actor_loss"] == pytest.approx(loss_pi, rel=1e-5)
    assert_grads(grads(agent.actor), g_pi, "actor")
    assert_params(params(agent.actor), adam_first_step(p0["actor"], g_pi, hp.actor_lr), "actor")

    # Temperature: d J / d log α = −α · mean(log π + H̄) with H̄ = −|A|, one Adam step.
    _, logp = hand_sample(p0["actor"], x)
    g_alpha = -alpha * (logp - A).mean()
    log_alpha1 = log_alpha0 - hp.alpha_lr * g_alpha / (g_alpha.abs() + ADAM_EPS)
    assert agent.alpha.log_alpha.grad.item() == pytest.approx(g_alpha.item(), rel=1e-5)
    assert agent.alpha.log_alpha.item() == pytest.approx(log_alpha1.item(), abs=1e-6)
    assert agent.metrics()["alpha"] == pytest.approx(math.exp(log_alpha1.item()), rel=1e-5)

    assert_params(params(agent.critic_target), polyak(p0["critic_target"], q_after, hp.tau),
                  "critic_target")


def test_autotune_off_keeps_alpha_and_takes_no_temperature_step(monkeypatch):
    agent, _, _, log_alpha0, _ = _hand_update(monkeypatch, autotune=False, init_alpha=0.35)
    assert agent.alpha.log_alpha.item() == log_alpha0 == pytest.approx(math.log(0.35))
    assert agent.alpha.log_alpha.grad is None and not agent.alpha_opt.state
    assert agent.metrics()["alpha"] == pytest.approx(0.35)


@pytest.mark.parametrize("delay", [1, 4])
def test_networks_read_the_right_views(delay):
    config = TrialConfig(algo="bpql", env="Pendulum-v1", delay=delay, seed=0, total_steps=12,
                         eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    trial = Trial(config)
    trial.run()
    actor_w, critic_w = widths_seen(trial.agent.actor), widths_seen(trial.agent.critic.q1)
    trial.agent.update(trial.replay, 14)
    trial.agent.act(trial.env.view(trial.delay), None, explore=True)
    assert set(actor_w) == {S + delay * A}
    assert set(critic_w) == {S + A}
    trial.close()


def test_evaluation_is_deterministic_unless_eval_sample():
    x = np.linspace(-1, 1, S + 3 * A).astype(np.float32)
    agent = _agent()
    assert np.array_equal(agent.act(x, None, explore=False), agent.act(x, None, explore=False))
    sampler = bpql.build(tiny_config("bpql", delay=3).replace(eval_sample=True),
                          env_spaces("Pendulum-v1"))
    assert not np.array_equal(sampler.act(x, None, explore=False),
                              sampler.act(x, None, explore=False))


@pytest.mark.parametrize(("env", "delay"), [("Pendulum-v1", 5), ("InvertedPendulum-v4", 3)])
def test_smoke(env, delay):
    config = TrialConfig(algo="bpql", env=env, delay=delay, seed=2, total_steps=200,
                         eval_interval=200, eval_episodes=1,
                         hparams={"learning_starts": 100, "batch_size": 32, "hidden": (32, 32)})
    (record,) = run_trial(config)
    assert record.step == 200 and np.isfinite(record.return_mean)
    assert {"critic_loss", "q_mean", "actor_loss", "alpha"} <= set(record.metrics)


def test_bpql_takes_no_aux_delay_and_acts_on_x_alone():
    from adrl.errors import ConfigError

    with pytest.raises(ConfigError, match="aux_delay=0 is only used by AD algorithms"):
        tiny_config("bpql", aux_delay=0)
    agent = _agent()
    agent.step = 100
    a = agent.act(np.zeros(S + 3 * A, np.float32), None, explore=True)
    assert a.shape == (A,) and -2.0 <= a[0] <= 2.0
