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
    FakeReplay,
    batch_tensors_by_hand,
    check_block_equals_singles,
    check_block_state_dict_round_trip,
    check_block_trial_matches_alone,
    check_sac_update,
    fixed_noise,
    hand_set,
    params,
    seed_slices,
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
    with fixed_noise(monkeypatch, agent.gens):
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
    x, s, s2 = b["obs"], b["aux_obs"], b["next_aux_obs"]
    assert x.shape[-1] == S + 3 * A and s.shape[-1] == S
    (call,) = replay.calls
    assert (call["delay"], call["aux_delay"], call["n_step"], call["gamma"]) == (
        3, 0, hp.n_step, 0.9)

    check_sac_update(agent, p0, b, log_alpha0, s, s2, A)  # the critics read s_t, s_{t+m}


def test_autotune_off_keeps_alpha_and_takes_no_temperature_step(monkeypatch):
    agent, _, _, log_alpha0, _ = _hand_update(monkeypatch, autotune=False, init_alpha=0.35)
    assert agent.alpha.log_alpha.item() == log_alpha0 == pytest.approx(math.log(0.35))
    assert agent.alpha.log_alpha.grad is None
    assert agent.alpha.log_alpha not in agent.actor_opt.state  # no Adam step taken
    assert agent.metrics()[0]["alpha"] == pytest.approx(0.35)


@pytest.mark.parametrize("delay", [1, 4])
def test_networks_read_the_right_views(delay):
    config = TrialConfig(algo="bpql", env="Pendulum-v1", delay=delay, seed=0, total_steps=12,
                         eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    trial = Trial(config)
    trial.run()
    actor_w, critic_w = widths_seen(trial.agent.actor), widths_seen(trial.agent.critic.net)
    trial.agent.update(trial.replay, 14)
    trial.agent.act(trial.envs[0].view(trial.delay)[None], None, explore=True)
    assert set(actor_w) == {S + delay * A}
    assert set(critic_w) == {S + A}
    trial.close()


def test_evaluation_is_deterministic_unless_eval_sample():
    x = np.linspace(-1, 1, S + 3 * A).astype(np.float32)[None]
    agent = _agent()
    assert np.array_equal(agent.act(x, None, explore=False), agent.act(x, None, explore=False))
    sampler = bpql.build(tiny_config("bpql", delay=3).replace(eval_sample=True),
                          env_spaces("Pendulum-v1"))
    assert not np.array_equal(sampler.act(x, None, explore=False),
                              sampler.act(x, None, explore=False))


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize(("env", "delay"), [("Pendulum-v1", 5), ("InvertedPendulum-v4", 3)])
def test_smoke(env, delay):
    config = TrialConfig(algo="bpql", env=env, delay=delay, seed=2, total_steps=200,
                         eval_interval=200, eval_episodes=1,
                         hparams={"learning_starts": 100, "batch_size": 32, "hidden": (32, 32)})
    ((record,),) = run_trial(config)
    assert record.step == 200 and np.isfinite(record.return_mean)
    assert {"critic_loss", "q_mean", "actor_loss", "alpha"} <= set(record.metrics)


def test_bpql_takes_no_aux_delay_and_acts_on_x_alone():
    from adrl.errors import ConfigError

    with pytest.raises(ConfigError, match="aux_delay=0 is only used by AD algorithms"):
        tiny_config("bpql", aux_delay=0)
    agent = _agent()
    agent.step = 100
    a = agent.act(np.zeros((1, S + 3 * A), np.float32), None, explore=True)
    assert a.shape == (1, A) and -2.0 <= a[0, 0] <= 2.0


# ----------------------------------------------------------------------------- blocks of seeds
def test_a_seeds_initial_weights_are_its_own_in_a_block():
    """Block [5, 6, 7] vs [6] alone: seed 6's weights, temperature and Adam states are the same
    whatever its block mates."""
    spaces = env_spaces("Pendulum-v1")
    config = tiny_config("bpql", delay=3)
    block, alone = bpql.build(config, spaces, (5, 6, 7)), bpql.build(config, spaces, (6,))
    got, want = seed_slices(block, 1), seed_slices(alone, 0)
    assert got.keys() == want.keys() and all(torch.equal(got[n], want[n]) for n in want)
    assert not torch.equal(got["critic.net.0.weight"], seed_slices(block, 0)["critic.net.0.weight"])


@pytest.mark.parametrize("actor_every", [1, 2])
def test_block_update_equals_single_seed_updates(actor_every):
    """A K = 3 block updated on its per-seed batches = three single-seed agents on theirs."""
    config = value_config("bpql", delay=3, hidden=(8, 8), actor_every=actor_every)
    check_block_equals_singles(bpql, config, aux_delay=0)


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_block_trial_trains_each_seed_as_alone():
    check_block_trial_matches_alone("bpql")


def test_state_dict_round_trip_of_a_block_resumes_exactly():
    check_block_state_dict_round_trip(bpql, "bpql", aux_delay=None)
