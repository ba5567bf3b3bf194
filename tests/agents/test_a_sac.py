"""A-SAC (and ``sac``, the same module at Δ = 0): one update by hand, views, smoke."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from adrl.agents import a_sac
from adrl.algos import ALGOS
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
    return a_sac.build(tiny_config("a-sac", delay=3, **kw), env_spaces("Pendulum-v1"))


def _hand_update(algo, monkeypatch, **hp):
    """One update of a hand-set agent on the value batch, and that batch as tensors."""
    agent = a_sac.build(value_config(algo, delay=3, **hp), env_spaces("Pendulum-v1"))
    hand_set(agent)
    before = {name: params(getattr(agent, name)) for name in ("actor", "critic", "critic_target")}
    log_alpha0 = agent.alpha.log_alpha.item()
    batch = value_batch(S, A, agent.delay, None)
    replay = FakeReplay(batch)
    with fixed_noise(monkeypatch, agent.gens):
        agent.update(replay, 4)
    return agent, replay, before, log_alpha0, batch_tensors_by_hand(batch)


@pytest.mark.parametrize("algo", [n for n, s in ALGOS.items() if s.module == a_sac.__name__])
def test_one_update_by_hand(algo, monkeypatch):
    """Target, critic loss and gradients, critic step, actor loss and gradients, actor step,
    α step and Polyak update of one ``update`` (actor_every = 1), all computed by hand:

        y = r^(n) + γ^m (1 − term) · (min_i Q̂_i(x_{t+m}, â') − α log π(â'|x_{t+m})),
            â' ~ π(x_{t+m})
        L_Q = Σ_i mean (Q_i(x_t, a_t) − y)²
        L_π = mean[α log π(â|x_t) − min_i Q_i(x_t, â)]   (Q after its step),  â ~ π(x_t)
        J(log α) = mean[−α (log π(â|x_t) − |A|)]
    """
    agent, replay, p0, log_alpha0, b = _hand_update(algo, monkeypatch)
    hp = agent.hp
    x, x2 = b["obs"], b["next_obs"]
    assert x.shape[-1] == S + agent.delay * A and agent.delay == (3 if algo == "a-sac" else 0)
    (call,) = replay.calls
    assert (call["delay"], call.get("aux_delay"), call["n_step"], call["gamma"]) == (
        agent.delay, None, hp.n_step, 0.9)

    check_sac_update(agent, p0, b, log_alpha0, x, x2, A)  # the critics read x_t, x_{t+m}


def test_autotune_off_keeps_alpha_and_takes_no_temperature_step(monkeypatch):
    agent, _, _, log_alpha0, _ = _hand_update("a-sac", monkeypatch, autotune=False,
                                              init_alpha=0.35)
    assert agent.alpha.log_alpha.item() == log_alpha0 == pytest.approx(math.log(0.35))
    assert agent.alpha.log_alpha.grad is None
    assert agent.alpha.log_alpha not in agent.actor_opt.state  # no Adam step taken
    assert agent.metrics()[0]["alpha"] == pytest.approx(0.35)


@pytest.mark.parametrize("delay", [1, 4])
def test_networks_read_the_right_views(delay):
    config = TrialConfig(algo="a-sac", env="Pendulum-v1", delay=delay, seed=0, total_steps=12,
                         eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    trial = Trial(config)
    trial.run()
    actor_w, critic_w = widths_seen(trial.agent.actor), widths_seen(trial.agent.critic.net)
    trial.agent.update(trial.replay, 14)
    trial.agent.act(trial.envs[0].view(trial.delay)[None], None, explore=True)
    assert set(actor_w) == {S + delay * A}
    assert set(critic_w) == {S + delay * A + A}
    trial.close()


def test_evaluation_is_deterministic_unless_eval_sample():
    x = np.linspace(-1, 1, S + 3 * A).astype(np.float32)[None]
    agent = _agent()
    assert np.array_equal(agent.act(x, None, explore=False), agent.act(x, None, explore=False))
    sampler = a_sac.build(tiny_config("a-sac", delay=3).replace(eval_sample=True),
                          env_spaces("Pendulum-v1"))
    assert not np.array_equal(sampler.act(x, None, explore=False),
                              sampler.act(x, None, explore=False))


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize(("env", "delay"), [("Pendulum-v1", 5), ("InvertedPendulum-v4", 3)])
def test_smoke(env, delay):
    config = TrialConfig(algo="a-sac", env=env, delay=delay, seed=2, total_steps=200,
                         eval_interval=200, eval_episodes=1,
                         hparams={"learning_starts": 100, "batch_size": 32, "hidden": (32, 32)})
    ((record,),) = run_trial(config)
    assert record.step == 200 and np.isfinite(record.return_mean)
    assert {"critic_loss", "q_mean", "actor_loss", "alpha"} <= set(record.metrics)


# ----------------------------------------------------------------------------- blocks of seeds
def test_a_seeds_initial_weights_are_its_own_in_a_block():
    """Block [5, 6, 7] vs [6] alone: seed 6's weights, temperature and Adam states are the same
    whatever its block mates."""
    spaces = env_spaces("Pendulum-v1")
    config = tiny_config("a-sac", delay=3)
    block, alone = a_sac.build(config, spaces, (5, 6, 7)), a_sac.build(config, spaces, (6,))
    got, want = seed_slices(block, 1), seed_slices(alone, 0)
    assert got.keys() == want.keys() and all(torch.equal(got[n], want[n]) for n in want)
    assert not torch.equal(got["critic.net.0.weight"], seed_slices(block, 0)["critic.net.0.weight"])


@pytest.mark.parametrize("actor_every", [1, 2])
def test_block_update_equals_single_seed_updates(actor_every):
    """A K = 3 block updated on its per-seed batches = three single-seed agents on theirs."""
    config = value_config("a-sac", delay=3, hidden=(8, 8), actor_every=actor_every)
    check_block_equals_singles(a_sac, config, aux_delay=None)


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_block_trial_trains_each_seed_as_alone():
    check_block_trial_matches_alone("a-sac")


def test_state_dict_round_trip_of_a_block_resumes_exactly():
    check_block_state_dict_round_trip(a_sac, "a-sac", aux_delay=None)
