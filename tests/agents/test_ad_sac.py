"""AD-SAC: TD target and policy losses on hand-built batches, views, behaviour rule, smoke."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest
import torch

from adrl.agents import ad_sac
from adrl.cli import main as cli_main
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
    config = tiny_config("ad-sac", delay=3, aux_delay=1, **kw)
    return ad_sac.build(config, env_spaces("Pendulum-v1"))


@pytest.mark.parametrize(
    ("q1", "q2", "expected"),
    [
        # v^τ = 5 − 0.2·1 = 4.8, v = 3 − 0.2·2 = 2.6 → min 2.6; y = (1 + 0.9·2.6, 2) = (3.34, 2)
        # (the second transition terminated); Q ≡ 0 → loss = 2 · mean(y²) = 3.34² + 2².
        (5.0, 3.0, 3.34**2 + 4.0),
        # v^τ = 1 − 0.2 = 0.8 is now the min: y = (1 + 0.9·0.8, 2) = (1.72, 2).
        (1.0, 3.0, 1.72**2 + 4.0),
    ],
)
def test_td_target_takes_min_of_both_actors_soft_values(q1, q2, expected):
    agent = _agent()
    fix_sample(agent.aux_actor, 0.0, 1.0)  # log π^τ(â^τ|x^τ_{t+m}) = 1
    fix_sample(agent.actor, 0.0, 2.0)  # log π(â|x_{t+m}) = 2
    make_constant(agent.critic_target, q1, q2)
    make_constant(agent.critic, 0.0, 0.0)
    replay = FakeReplay(hand_batch(S, A, delay=3, aux_delay=1))
    agent.update(replay, 5)  # step 5: first update, odd → critic only
    assert agent.metrics()["critic_loss"] == pytest.approx(expected, rel=1e-5)
    assert "actor_loss" not in agent.metrics() and "aux_actor_loss" not in agent.metrics()
    call = replay.calls[0]
    assert (call["delay"], call["aux_delay"], call["n_step"], call["gamma"]) == (3, 1, 3, 0.99)


def test_policy_losses_use_min_of_both_critics():
    # Q^τ_1 ≡ 5, Q^τ_2 ≡ 3: both actors must see min = 3 (the reference code's Q_1-twice would
    # give 5). π loss = 0.2·2 − 3 = −2.6; π^τ loss = 0.2·1 − 3 = −2.8.
    agent = _agent(actor_every=1, critic_lr=1e-12, actor_lr=1e-12)
    fix_sample(agent.aux_actor, 0.0, 1.0)
    fix_sample(agent.actor, 0.0, 2.0)
    make_constant(agent.critic, 5.0, 3.0)
    replay = FakeReplay(hand_batch(S, A, delay=3, aux_delay=1))
    seen = {"actor_loss": set(), "aux_actor_loss": set()}
    for step in range(5, 25):
        agent.update(replay, step)
        for key in seen:
            if key in agent.metrics():
                seen[key].add(round(agent.metrics()[key], 4))
    assert seen == {"actor_loss": {-2.6}, "aux_actor_loss": {-2.8}}
    assert agent.metrics()["alpha"] == pytest.approx(0.2)  # autotune off keeps α


def test_critic_gets_no_gradient_from_the_policy_step():
    agent = _agent(actor_every=1)
    replay = FakeReplay(hand_batch(S, A, delay=3, aux_delay=1))
    before = [p.detach().clone() for p in agent.critic.parameters()]
    agent.critic_opt.step = lambda *a, **k: None  # freeze the critic's own step
    agent.update(replay, 5)
    for b, p in zip(before, agent.critic.parameters(), strict=True):
        assert torch.equal(b, p)
        assert p.requires_grad


@pytest.mark.parametrize(("delay", "aux_delay"), [(1, 0), (3, 1), (5, 4), (6, 0)])
def test_each_network_reads_its_own_view(delay, aux_delay):
    config = TrialConfig(algo="ad-sac", env="Pendulum-v1", delay=delay, aux_delay=aux_delay,
                         seed=0, total_steps=12, eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    trial = Trial(config)
    trial.run()
    agent = trial.agent
    actor_w, aux_w, critic_w = (widths_seen(m) for m in
                                (agent.actor, agent.aux_actor, agent.critic.q1))
    agent.update(trial.replay, 14)  # even: critic and actor steps
    agent.act(trial.env.view(delay), trial.env.view(aux_delay), explore=True)
    assert set(actor_w) == {S + delay * A}
    assert set(aux_w) == {S + aux_delay * A}
    assert set(critic_w) == {S + aux_delay * A + A}
    trial.close()


def _linear_critic(agent, sign: float) -> None:
    """Q_1 = Q_2 = sign · (a + 1): only the action input matters."""
    with torch.no_grad():
        for q in (agent.critic.q1, agent.critic.q2):
            for p in q.parameters():
                p.zero_()
            q[0].weight[0, -1] = 1.0
            q[0].bias[0] = 1.0
            q[2].weight[0, 0] = 1.0
            q[2].bias[0] = 1.0
            q[4].weight[0, 0] = sign


@pytest.mark.parametrize(("behavior", "sign", "expected"),
                         [("paper", 1.0, -0.5), ("paper", -1.0, 0.5),
                          ("delayed", 1.0, 0.5), ("delayed", -1.0, 0.5)])
def test_behaviour_rule_keeps_the_lower_valued_action(behavior, sign, expected):
    agent = ad_sac.build(
        tiny_config("ad-sac", delay=3, aux_delay=1).replace(behavior=behavior),
        env_spaces("Pendulum-v1"))
    agent.step = 100  # past the warm-up
    fix_sample(agent.actor, 0.5, 0.0)
    fix_sample(agent.aux_actor, -0.5, 0.0)
    _linear_critic(agent, sign)
    a = agent.act(np.zeros(S + 3 * A, np.float32), np.zeros(S + A, np.float32), explore=True)
    assert a.dtype == np.float32 and a.shape == (A,)
    assert a[0] == pytest.approx(expected)


def test_warm_up_is_uniform_and_touches_no_network():
    agent = _agent()
    calls = widths_seen(agent.actor) + widths_seen(agent.aux_actor)
    actions = np.array([agent.act(np.zeros(S + 3 * A, np.float32), np.zeros(S + A, np.float32),
                                  explore=True) for _ in range(200)])
    assert calls == [] and actions.min() >= -2.0 and actions.max() <= 2.0
    assert actions.std() > 0.9  # uniform on [-2, 2] has std 1.15


def test_evaluation_uses_the_delayed_actor_only():
    agent = _agent()
    aux_calls = widths_seen(agent.aux_actor)
    x = np.linspace(-1, 1, S + 3 * A).astype(np.float32)
    a1, a2 = (agent.act(x, None, explore=False) for _ in range(2))
    expected = agent.actor.mode(torch.as_tensor(x)[None]).detach().numpy()[0]
    np.testing.assert_allclose(a1, expected, rtol=1e-6)
    np.testing.assert_array_equal(a1, a2)
    sampler = ad_sac.build(tiny_config("ad-sac", delay=3, aux_delay=1).replace(eval_sample=True),
                           env_spaces("Pendulum-v1"))
    s1, s2 = (sampler.act(x, None, explore=False) for _ in range(2))
    assert not np.array_equal(s1, s2)
    assert aux_calls == []


def test_state_dict_round_trip_resumes_exactly():
    config = TrialConfig(algo="ad-sac", env="Pendulum-v1", delay=2, aux_delay=1, seed=3,
                         total_steps=40, eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    trial = Trial(config)
    trial.run()
    state = copy.deepcopy(trial.agent.state_dict())  # as a checkpoint file would hold it
    twin = ad_sac.build(config, trial.spaces)
    twin.load_state_dict(state)
    x, xa = trial.env.view(2), trial.env.view(1)
    np.testing.assert_array_equal(trial.agent.act(x, xa, explore=True),
                                  twin.act(x, xa, explore=True))
    trial.agent.update(trial.replay, 42)  # same replay, same agent RNGs → identical update
    twin.update(trial.replay, 42)
    for p, q in zip(trial.agent.actor.parameters(), twin.actor.parameters(), strict=True):
        assert torch.equal(p, q)
    trial.close()


# ----------------------------------------------------------------------------- smoke
SMOKE = {"learning_starts": 100, "batch_size": 32, "hidden": (32, 32)}


def test_smoke_pendulum_is_reproducible():
    config = TrialConfig(algo="ad-sac", env="Pendulum-v1", delay=5, aux_delay=0, seed=1,
                         total_steps=200, eval_interval=100, eval_episodes=1, hparams=SMOKE)
    first, second = run_trial(config), run_trial(config)
    assert [r.step for r in first] == [100, 200]
    assert [r.return_mean for r in first] == [r.return_mean for r in second]
    assert {"critic_loss", "q_mean", "alpha", "aux_alpha"} <= set(first[-1].metrics)


def test_smoke_mujoco():
    config = TrialConfig(algo="ad-sac", env="InvertedPendulum-v4", delay=4, aux_delay=2, seed=1,
                         total_steps=200, eval_interval=200, eval_episodes=1, hparams=SMOKE)
    (record,) = run_trial(config)
    assert record.step == 200 and np.isfinite(record.return_mean)
    assert np.isfinite(record.metrics["critic_loss"])


def test_cli_records_the_behaviour_rule(tmp_path):
    out = tmp_path / "run"
    rc = cli_main(["train", "--algo", "ad-sac", "--env", "Pendulum-v1", "--delay", "3",
                   "--aux-delay", "1", "--steps", "200", "--eval-interval", "100",
                   "--eval-episodes", "1", "--behavior", "delayed", "--quiet",
                   "--set", "learning_starts=100", "--set", "batch_size=16",
                   "--set", "hidden=16,16", "--out", str(out)])
    assert rc == 0
    meta = json.loads((out / "config.json").read_text())
    assert meta["behavior"] == "delayed" and meta["config"]["hparams"]["hidden"] == [16, 16]
    assert len((out / "evals.csv").read_text().splitlines()) == 3  # header + 2 evaluations


def test_checkpoint_resume_through_the_trial(tmp_path):
    config = TrialConfig(algo="ad-sac", env="Pendulum-v1", delay=2, aux_delay=1, seed=4,
                         total_steps=150, eval_interval=50, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 20})
    saved = tmp_path / "ckpt"

    def save_at_100(record, trial):
        if record.step == 100:
            trial.save(saved)

    run_trial(config, save_at_100)
    restored = Trial.restore(config, saved)
    assert restored.step == 100 and restored.agent.step == 100
    records = restored.run()
    assert [r.step for r in records] == [50, 100, 150]
    restored.close()
