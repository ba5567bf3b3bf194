"""DC/AC: the critic target and actor loss by hand on a hand-built replay, resampling, blocks of
seeds, resume, validation, smoke."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import torch

from adrl.agents import dcac
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from adrl.errors import ConfigError
from adrl.replay import TrajectoryReplay
from adrl.trial import Trial, run_trial
from tests.agents.sac_testing import (
    assert_same_seed,
    check_block_state_dict_round_trip,
    check_block_trial_matches_alone,
    seed_slices,
    tiny_config,
    value_config,
)

S, A = 3, 1  # Pendulum-v1
GAMMA = 0.9  # sac_testing.VALUE_HP


# ----------------------------------------------------------------------------- a hand-built replay
def _s(i: int) -> np.ndarray:
    return np.array([0.1 * i, 1.0 - 0.07 * i, 0.3 * math.sin(i)], np.float32)


# Row i: (state, action, reward, terminated, truncated). Episode A: rows 0-4, terminated at 4
# (end row 5 holds s_5); episode B: rows 6-9, truncated at 9 (end row 10 holds s_10); episode
# C: rows 11-12, running.
ROWS = {i: (_s(i), 0.25 * i - 1.1, -0.6 * i + 0.35 * (i % 3)) for i in range(13)}
ENDS = {4: (True, False), 9: (False, True)}


def _replay() -> TrajectoryReplay:
    replay = TrajectoryReplay(32, env_spaces("Pendulum-v1"), max_delay=2)
    for i in (0, 1, 2, 3, 4, 6, 7, 8, 9, 11, 12):
        s, a, r = ROWS[i]
        term, trunc = ENDS.get(i, (False, False))
        replay.add(s[None], np.array([[a]], np.float32), np.array([r]), np.array([term]),
                   np.array([trunc]), _s(i + 1)[None])
    assert replay.total[0] == 13 and replay.is_end[0, 5] and replay.is_end[0, 10]
    return replay


class FixedRows:
    """A replay whose ``sample_rows`` returns fixed rows (everything else is the real one)."""

    def __init__(self, replay: TrajectoryReplay, rows: list[int]):
        self._replay, self.rows = replay, np.array([rows])

    def __getattr__(self, name):
        return getattr(self._replay, name)

    def sample_rows(self, batch_size, n_step, rngs):
        assert n_step == 1 and batch_size == self.rows.shape[1] and len(rngs) == 1
        return self.rows, np.ones_like(self.rows)


# Stubs: π's draw and log-density, and the target critics, as simple functions of x.
def pi_action(x):
    return 0.3 * x.sum(-1, keepdim=True) - 0.1


def pi_log_prob(x):
    return 0.2 * x[..., 0] - 0.5 * x[..., -1] + 0.05


W1 = torch.tensor([0.5, -0.2, 0.3, 0.7, -0.4])
W2 = torch.tensor([-0.1, 0.6, 0.2, -0.5, 0.8])


def v_hat(x):
    return torch.minimum(x @ W1 + 0.1, x @ W2 - 0.2)


def _stubbed_agent(monkeypatch, **hp):
    agent = dcac.build(value_config("dcac", delay=2, batch_size=6, **hp),
                       env_spaces("Pendulum-v1"))
    real = agent.actor.sample

    def sample(x, generators, draw=None):  # keeps the graph to the actor's weights
        a, lp = real(x, generators, draw)
        return pi_action(x) + 0.0 * a, pi_log_prob(x) + 0.0 * lp

    agent.actor.sample = sample
    agent.critic_target.forward = lambda x, a: (x @ W1 + 0.1, x @ W2 - 0.2)
    seen = {}
    real_loss = dcac.critic_loss

    def spy(v1, v2, y):
        seen["y"] = y.detach().clone()
        return real_loss(v1, v2, y)

    monkeypatch.setattr(dcac, "critic_loss", spy)
    return agent, seen


def _t(*parts) -> torch.Tensor:
    return torch.cat([torch.as_tensor(np.atleast_1d(p), dtype=torch.float32).reshape(-1)
                      for p in parts])


def _hand_case(x_j, view1, s_j, rewards, terminated, alpha):
    """Δ = 2 by hand: a*_j ~ π(x_j), x*_{j+1} = (view(j, 1), a*_j), a*_{j+1} ~ π(x*_{j+1}),
    x*_{j+2} = (s_j, a*_j, a*_{j+1}); y = r^d_j − α lp_0 + γ (r^d_{j+1} − α lp_1) + γ² (1 − d) V̂."""
    a0 = pi_action(x_j)
    x1 = torch.cat([view1, a0])
    a1 = pi_action(x1)
    x2 = torch.cat([s_j, a0, a1])
    lp0, lp1 = pi_log_prob(x_j), pi_log_prob(x1)
    y = (rewards[0] - alpha * lp0 + GAMMA * (rewards[1] - alpha * lp1)
         + GAMMA**2 * (1.0 - terminated) * v_hat(x2))
    entropy_part = -alpha * lp0 - GAMMA * alpha * lp1
    return y, x2, entropy_part


def _cases():
    """The sampled rows t and, by hand, x_j, view(j, 1), s_j, (r^d_j, r^d_{j+1}), terminated."""
    s = {i: ROWS[i][0] for i in ROWS}
    a = {i: ROWS[i][1] for i in ROWS}
    r = {i: ROWS[i][2] for i in ROWS}
    s[5], s[10] = _s(5), _s(10)  # the end rows' final states
    return [
        # t = 0, episode start: x_1 = (s_0, 0, a_0) padded; r^d_1 = 0 (before the episode).
        (0, _t(s[0], 0.0, a[0]), _t(s[0], a[0]), _t(s[1]), (0.0, r[0]), 0.0),
        # t = 2, mid-episode: x_3 = (s_1, a_1, a_2), r^d = (r_1, r_2).
        (2, _t(s[1], a[1], a[2]), _t(s[2], a[2]), _t(s[3]), (r[1], r[2]), 0.0),
        # t = 4 terminated: x_5 (the end row) = (s_3, a_3, a_4), rewards r_3, r_4, no bootstrap.
        (4, _t(s[3], a[3], a[4]), _t(s[4], a[4]), _t(s[5]), (r[3], r[4]), 1.0),
        # t = 9 truncated: x_10 = (s_8, a_8, a_9); bootstraps from (s_10, a*, a*).
        (9, _t(s[8], a[8], a[9]), _t(s[9], a[9]), _t(s[10]), (r[8], r[9]), 0.0),
        # t = 6, episode B's start (the ring's previous episode is not read).
        (6, _t(s[6], 0.0, a[6]), _t(s[6], a[6]), _t(s[7]), (0.0, r[6]), 0.0),
        # t = 7: x_8 = (s_6, a_6, a_7), the first full window of episode B.
        (7, _t(s[6], a[6], a[7]), _t(s[7], a[7]), _t(s[8]), (r[6], r[7]), 0.0),
    ]


def test_critic_target_and_actor_loss_by_hand(monkeypatch):
    """y = Σ_{i<Δ} γ^i (r^d_{j+i} − α log π(a*_{j+i}|x*_{j+i})) + γ^Δ (1 − d_t) min V̂(x*_{j+Δ})
    for six rows (padded starts, terminated, truncated, mid-episode), with π and V̂ stubbed;
    the actor loss is −mean[entropy terms + γ^Δ (1 − d_t) min V(x*_{j+Δ})] with the online
    critics before their step."""
    agent, seen = _stubbed_agent(monkeypatch)
    critic_before = copy.deepcopy(agent.critic)
    alpha = agent.alpha.alpha.item()
    cases = _cases()
    agent.update(FixedRows(_replay(), [c[0] for c in cases]), 4)
    want_y, want_obj = [], []
    for _, x_j, view1, s_j, rewards, term in cases:
        y, x_end, entropy = _hand_case(x_j, view1, s_j, rewards, term, alpha)
        want_y.append(y.item())
        v_now = torch.minimum(*critic_before(x_end[None, None], x_end[None, None, :0]))
        want_obj.append((entropy + GAMMA**2 * (1.0 - term) * v_now.squeeze()).item())
    np.testing.assert_allclose(seen["y"][0].numpy(), want_y, rtol=1e-5, atol=1e-6)
    assert agent.metrics()[0]["actor_loss"] == pytest.approx(-np.mean(want_obj), rel=1e-5)


def test_critic_regresses_x_j_of_the_next_row(monkeypatch):
    """The critics' inputs are x_{t+1} (padded at an episode start, an end row's view)."""
    agent, _ = _stubbed_agent(monkeypatch)
    inputs = []
    agent.critic.net.register_forward_pre_hook(lambda _m, args: inputs.append(args[0].clone()))
    cases = _cases()
    agent.update(FixedRows(_replay(), [c[0] for c in cases]), 4)
    regressed = [x for x in inputs if x.requires_grad is False and x.shape[-1] == S + 2 * A]
    want = torch.stack([c[1] for c in cases])
    assert any(torch.allclose(x[0], want) for x in regressed)


def test_resampled_slots_carry_the_gradient_to_the_actor():
    """x*_{j+Δ} = (s_j, a*_j, …, a*_{j+Δ−1}): the view's state and the draws, not detached."""
    agent = dcac.build(tiny_config("dcac", delay=3), env_spaces("Pendulum-v1"))
    replay = _replay_block(1, delay=3)
    rows, _ = replay.sample_rows(4, 1, agent.rngs)
    seg = dcac.stretch(replay, rows, 3)
    assert [v.shape[-1] for v in seg.views] == [S + 3 * A, S + 2 * A, S + A, S]
    x_end, log_probs = dcac.resample(agent.actor, seg.views, agent.gens)
    assert x_end.shape == (1, 4, S + 3 * A) and log_probs.shape == (1, 4, 3)
    torch.testing.assert_close(x_end[..., :S], seg.views[3])
    grads = torch.autograd.grad(x_end[..., S:].sum(), list(agent.actor.parameters()),
                                allow_unused=True)
    assert all(g is not None and g.abs().sum() > 0 for g in grads[:2])
    # The first draw reads x_j itself; the second reads (view(j, 2), a*_j).
    assert not torch.equal(x_end[..., S:S + A], x_end[..., S + A:S + 2 * A])


def test_actor_gradient_flows_through_the_resampled_slots():
    """The actor's gradient is that of −mean[Σ γ^i (−α lp_i) + γ^Δ (1 − d) min V(x*_{j+Δ})]
    with x*_{j+Δ} built from the (not detached) draws; the V term contributes."""
    agent = dcac.build(value_config("dcac", delay=2, batch_size=6), env_spaces("Pendulum-v1"))
    actor, critic = copy.deepcopy(agent.actor), copy.deepcopy(agent.critic)
    gen = torch.Generator()
    gen.set_state(agent.gens[0].get_state())
    alpha = agent.alpha.alpha.item()
    replay, rows = _replay(), [c[0] for c in _cases()]
    agent.update(FixedRows(replay, rows), 4)
    seg = dcac.stretch(replay, np.array([rows]), 2)
    x_end, lp = dcac.resample(actor, seg.views, [gen])
    v = torch.minimum(*critic(x_end, x_end[..., :0]))
    entropy = -alpha * lp[..., 0] - GAMMA * alpha * lp[..., 1]
    params = list(actor.parameters())
    want = torch.autograd.grad(-(entropy + GAMMA**2 * (1 - seg.terminated) * v).mean(), params,
                               retain_graph=True)
    without_v = torch.autograd.grad(-entropy.mean(), params)
    for got, w in zip(agent.actor.parameters(), want, strict=True):
        torch.testing.assert_close(got.grad, w, rtol=1e-4, atol=1e-6)
    assert any(not torch.allclose(w, wo) for w, wo in zip(want, without_v, strict=True))


# ----------------------------------------------------------------------------- blocks of seeds
def _replay_block(n_seeds: int, delay: int, steps: int = 60) -> TrajectoryReplay:
    """Random episodes (terminations and truncations at different steps per seed)."""
    rng = np.random.default_rng(17)
    replay = TrajectoryReplay(100, env_spaces("Pendulum-v1"), max_delay=delay, n_seeds=n_seeds)
    state = rng.normal(size=(n_seeds, S)).astype(np.float32)
    for _ in range(steps):
        nxt = rng.normal(size=(n_seeds, S)).astype(np.float32)
        term = rng.random(n_seeds) < 0.06
        trunc = ~term & (rng.random(n_seeds) < 0.06)
        replay.add(state, rng.uniform(-2, 2, (n_seeds, A)).astype(np.float32),
                   rng.normal(size=n_seeds), term, trunc, nxt)
        state = nxt
    return replay


def test_block_update_equals_single_seed_updates():
    """A K = 3 block on its replay = three single-seed agents, each on its seed's ring (the same
    rows, by the seeds' own generators): parameters, Adam moments, metrics, noise streams."""
    config = value_config("dcac", delay=3, hidden=(8, 8), batch_size=5)
    spaces = env_spaces("Pendulum-v1")
    seeds = (5, 6, 7)
    block = dcac.build(config, spaces, seeds)
    singles = [dcac.build(config, spaces, (s,)) for s in seeds]
    for k, single in enumerate(singles):
        assert_same_seed(seed_slices(block, k), seed_slices(single, 0), "init", exact=True)
    replay = _replay_block(3, delay=3)
    for step in (4, 5, 6, 7, 8):
        block.update(replay, step)
        for k, single in enumerate(singles):
            single.update(replay.seed(k), step)
    metrics = block.metrics()
    for k, single in enumerate(singles):
        assert_same_seed(seed_slices(block, k), seed_slices(single, 0), f"seed {seeds[k]}")
        (alone,) = single.metrics()
        assert metrics[k] == pytest.approx(alone, rel=1e-5, abs=1e-6)
        assert torch.equal(block.gens[k].get_state(), single.gens[0].get_state())
        assert block.rngs[k].bit_generator.state == single.rngs[0].bit_generator.state
    assert metrics[0]["critic_loss"] != metrics[1]["critic_loss"]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_block_trial_trains_each_seed_as_alone():
    check_block_trial_matches_alone("dcac")


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_state_dict_round_trip_of_a_block_resumes_exactly():
    check_block_state_dict_round_trip(dcac, "dcac", aux_delay=None)


def test_a_seeds_initial_weights_are_its_own_and_the_global_rng_is_untouched():
    spaces = env_spaces("Pendulum-v1")
    config = tiny_config("dcac", delay=3)
    before = torch.get_rng_state()
    block, alone = dcac.build(config, spaces, (5, 6, 7)), dcac.build(config, spaces, (6,))
    assert torch.equal(torch.get_rng_state(), before)
    got, want = seed_slices(block, 1), seed_slices(alone, 0)
    assert got.keys() == want.keys() and all(torch.equal(got[n], want[n]) for n in want)


# ----------------------------------------------------------------------------- config
def test_defaults_are_the_authors():
    hp = dcac.Hyperparams()
    assert (hp.batch_size, hp.actor_lr, hp.critic_lr, hp.gamma, hp.tau) == (
        128, 3e-4, 3e-4, 0.99, 5e-3)
    assert (hp.autotune, hp.init_alpha, hp.learning_starts, hp.actor_every, hp.n_step) == (
        False, 0.2, 10_000, 1, 1)
    assert hp.hidden == (256, 256)


@pytest.mark.parametrize(("field", "value"), [("n_step", 3), ("actor_every", 2),
                                              ("batch_size", 0), ("tau", 0.0),
                                              ("learning_starts", 1)])
def test_bad_hyperparams_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        dcac.Hyperparams(**{field: value})


def test_no_delay_is_refused_naming_delay():
    config = tiny_config("dcac", delay=0)
    with pytest.raises(ConfigError, match="delay"):
        dcac.build(config, env_spaces("Pendulum-v1"))


# ----------------------------------------------------------------------------- acting, smoke
def test_acting_shapes_bounds_and_evaluation():
    agent = dcac.build(tiny_config("dcac", delay=3), env_spaces("Pendulum-v1"), (0, 1))
    agent.step = 10  # past the warm-up
    x = np.linspace(-1, 1, 2 * (S + 3 * A)).astype(np.float32).reshape(2, -1)
    a = agent.act(x, None, explore=True)
    assert a.shape == (2, A) and a.dtype == np.float32 and (np.abs(a) <= 2.0).all()
    assert np.array_equal(agent.act(x, None, explore=False), agent.act(x, None, explore=False))
    assert not np.array_equal(a, agent.act(x, None, explore=True))


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_smoke():
    config = TrialConfig(algo="dcac", env="Pendulum-v1", delay=4, seed=2, total_steps=200,
                         eval_interval=200, eval_episodes=1,
                         hparams={"learning_starts": 100, "batch_size": 32, "hidden": (32, 32)})
    ((record,),) = run_trial(config)
    assert record.step == 200 and np.isfinite(record.return_mean)
    assert {"critic_loss", "v_mean", "actor_loss", "alpha"} <= set(record.metrics)


def test_networks_read_x_t():
    config = TrialConfig(algo="dcac", env="Pendulum-v1", delay=2, seed=0, total_steps=12,
                         eval_interval=100, eval_episodes=1,
                         hparams={"hidden": (8, 8), "batch_size": 4, "learning_starts": 5})
    trial = Trial(config)
    trial.run()
    assert trial.agent.actor.body[0].weight.shape[-2] == S + 2 * A
    assert trial.agent.critic.net[0].weight.shape[-2] == S + 2 * A  # no action input
    trial.close()
