"""AD-SAC: one update by hand (both actors, both temperatures), views, behaviour rule (with
x^τ_t missing for some seeds of a block), a block of seeds against single seeds, smoke."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from adrl.agents import ad_sac
from adrl.cli import main as cli_main
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from adrl.trial import Trial, run_trial
from tests.agents.sac_testing import (
    ADAM_EPS,
    AUX_ALPHA0,
    FakeReplay,
    FixedCoin,
    adam_first_step,
    assert_both_sides_win,
    assert_grads,
    assert_params,
    batch_tensors_by_hand,
    check_block_equals_singles,
    check_block_state_dict_round_trip,
    fix_sample,
    fixed_noise,
    grads,
    hand_q,
    hand_sample,
    hand_set,
    loss_and_grads,
    params,
    polyak,
    seed_slices,
    tiny_config,
    value_batch,
    value_config,
    widths_seen,
)

S, A = 3, 1  # Pendulum-v1


def _agent(**kw):
    config = tiny_config("ad-sac", delay=3, aux_delay=1, **kw)
    return ad_sac.build(config, env_spaces("Pendulum-v1"))


def _value_agent(**kw):
    return ad_sac.build(value_config("ad-sac", delay=3, aux_delay=1, **kw),
                        env_spaces("Pendulum-v1"))


NETS = ("actor", "aux_actor", "critic", "critic_target")


@pytest.mark.parametrize("coin", [0.2, 0.8])  # < 0.5: the policy step updates π^τ, else π
def test_one_update_by_hand(coin, monkeypatch):
    """One ``update`` (actor_every = 1) of a hand-set agent, every number computed by hand:

        y = r^(n) + γ^m (1 − term) · min( Q̂^τ_1(x^τ_{t+m}, â^τ) − α^τ log π^τ(â^τ|x^τ_{t+m}),
                                          Q̂^τ_2(x^τ_{t+m}, â)   − α   log π(â|x_{t+m}) )
            with â^τ ~ π^τ(x^τ_{t+m}), â ~ π(x_{t+m});
        L_Q = Σ_i mean (Q^τ_i(x^τ_t, a_t) − y)²;
        then π^τ or π (the coin): mean[α^τ log π^τ(â|x^τ_t) − min_i Q^τ_i(x^τ_t, â)] or
        mean[α log π(â|x_t) − min_i Q^τ_i(x^τ_t, â)] (critics after their step), and that
        actor's own temperature; the other actor and temperature stay as they were;
        then the Polyak step of the target critics.

    α (0.2) and α^τ (0.7) start apart with autotune on; online and target critics differ.
    """
    agent = _value_agent()
    hand_set(agent)
    agent.coin = FixedCoin(coin)
    hp = agent.hp
    p0 = {name: params(getattr(agent, name)) for name in NETS}
    log_alpha0, log_aux_alpha0 = agent.alpha.log_alpha.item(), agent.aux_alpha.log_alpha.item()
    alpha, aux_alpha = math.exp(log_alpha0), math.exp(log_aux_alpha0)
    assert alpha == pytest.approx(0.2) and aux_alpha == pytest.approx(AUX_ALPHA0)
    batch = value_batch(S, A, 3, 1)
    replay = FakeReplay(batch)
    with fixed_noise(monkeypatch, agent.gens):
        agent.update(replay, 4)
    b = batch_tensors_by_hand(batch)
    x, xa, a, r = b["obs"], b["aux_obs"], b["action"], b["reward"]
    x2, xa2 = b["next_obs"], b["next_aux_obs"]
    (call,) = replay.calls
    assert (call["delay"], call["aux_delay"], call["n_step"], call["gamma"]) == (3, 1, 3, 0.9)

    # Target: each actor's soft value at x_{t+m} / x^τ_{t+m}, from the *target* critics.
    a2_aux, logp2_aux = hand_sample(p0["aux_actor"], xa2)
    a2, logp2 = hand_sample(p0["actor"], x2)
    v_aux = hand_q(p0["critic_target"], "q1", xa2, a2_aux) - aux_alpha * logp2_aux
    v = hand_q(p0["critic_target"], "q2", xa2, a2) - alpha * logp2
    assert_both_sides_win(v_aux, v, "target min")
    y = r + b["discount"] * (1.0 - b["terminated"]) * torch.minimum(v_aux, v)

    def critic_loss(p):
        return sum(((hand_q(p, h, xa, a) - y) ** 2).mean() for h in ("q1", "q2"))

    loss_q, g_q = loss_and_grads(p0["critic"], critic_loss)
    assert agent.metrics()[0]["critic_loss"] == pytest.approx(loss_q, rel=1e-5)
    assert_grads(grads(agent.critic), g_q, "critic")
    q_after = adam_first_step(p0["critic"], g_q, hp.critic_lr)
    assert_params(params(agent.critic), q_after, "critic")

    # The policy step the coin chose, against the updated critics on x^τ_t.
    aux_step = coin < 0.5
    name, view, temp, log_temp0, lr_key = (
        ("aux_actor", xa, aux_alpha, log_aux_alpha0, "aux_alpha") if aux_step
        else ("actor", x, alpha, log_alpha0, "alpha"))
    a_new, _ = hand_sample(p0[name], view)
    assert_both_sides_win(hand_q(q_after, "q1", xa, a_new), hand_q(q_after, "q2", xa, a_new),
                          "policy min")

    def actor_loss(p):
        a_hat, logp = hand_sample(p, view)
        q = torch.minimum(hand_q(q_after, "q1", xa, a_hat), hand_q(q_after, "q2", xa, a_hat))
        return (temp * logp - q).mean()

    loss_pi, g_pi = loss_and_grads(p0[name], actor_loss)
    metric = "aux_actor_loss" if aux_step else "actor_loss"
    other_metric = "actor_loss" if aux_step else "aux_actor_loss"
    assert agent.metrics()[0][metric] == pytest.approx(loss_pi, rel=1e-5)
    assert other_metric not in agent.metrics()[0]
    assert_grads(grads(getattr(agent, name)), g_pi, name)
    assert_params(params(getattr(agent, name)), adam_first_step(p0[name], g_pi, hp.actor_lr),
                  name)
    other = "actor" if aux_step else "aux_actor"
    assert_params(params(getattr(agent, other)), p0[other], other, atol=0.0)
    assert all(g is None for g in grads(getattr(agent, other)).values())

    # That actor's temperature: d J / d log α = −α · mean(log π + H̄), H̄ = −|A|; the other
    # temperature keeps its value.
    _, logp = hand_sample(p0[name], view)
    g_temp = -temp * (logp - A).mean()
    log_temp1 = (log_temp0 - hp.alpha_lr * g_temp / (g_temp.abs() + ADAM_EPS)).item()
    other_key, other_log0 = ("alpha", log_alpha0) if aux_step else ("aux_alpha", log_aux_alpha0)
    assert getattr(agent, lr_key).log_alpha.grad.item() == pytest.approx(g_temp.item(), rel=1e-5)
    assert getattr(agent, lr_key).log_alpha.item() == pytest.approx(log_temp1, abs=1e-6)
    assert getattr(agent, other_key).log_alpha.item() == other_log0
    assert getattr(agent, other_key).log_alpha.grad is None
    assert agent.metrics()[0][lr_key] == pytest.approx(math.exp(log_temp1), rel=1e-5)
    assert agent.metrics()[0][other_key] == pytest.approx(math.exp(other_log0), rel=1e-6)

    assert_params(params(agent.critic_target), polyak(p0["critic_target"], q_after, hp.tau),
                  "critic_target")


def test_autotune_off_keeps_both_temperatures(monkeypatch):
    agent = _value_agent(autotune=False, init_alpha=0.35)
    hand_set(agent)  # α^τ = 0.7 by hand, α = 0.35
    for coin in (0.2, 0.8):
        agent.coin = FixedCoin(coin)
        with fixed_noise(monkeypatch, agent.gens):
            agent.update(FakeReplay(value_batch(S, A, 3, 1)), 4)
    assert agent.alpha.log_alpha.item() == pytest.approx(math.log(0.35))
    assert agent.aux_alpha.log_alpha.item() == pytest.approx(math.log(AUX_ALPHA0))
    assert agent.alpha.log_alpha not in agent.actor_opt.state  # no Adam step taken
    assert agent.aux_alpha.log_alpha not in agent.aux_actor_opt.state
    assert agent.alpha.log_alpha.grad is None and agent.aux_alpha.log_alpha.grad is None
    assert agent.metrics()[0]["alpha"] == pytest.approx(0.35)
    assert agent.metrics()[0]["aux_alpha"] == pytest.approx(AUX_ALPHA0)


def test_critic_gets_no_gradient_from_the_policy_step():
    agent = _agent(actor_every=1)
    replay = FakeReplay(value_batch(S, A, 3, 1))
    before = [p.detach().clone() for p in agent.critic.parameters()]
    agent.critic_opt.step = lambda *a, **k: None  # freeze the critic's own step
    agent.update(replay, 6)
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
                                (agent.actor, agent.aux_actor, agent.critic.net))
    agent.update(trial.replay, 14)  # even: critic and actor steps
    env = trial.envs[0]
    agent.act(env.view(delay)[None], env.view(aux_delay)[None], explore=True)
    assert set(actor_w) == {S + delay * A}
    assert set(aux_w) == {S + aux_delay * A}
    assert set(critic_w) == {S + aux_delay * A + A}
    trial.close()


def _linear_critic(agent, sign: float) -> None:
    """Q_1 = Q_2 = sign · (a + 1) for every seed: only the action input matters."""
    net = agent.critic.net  # members: Q_1 of each seed, then Q_2 of each seed
    with torch.no_grad():
        for p in net.parameters():
            p.zero_()
        net[0].weight[:, -1, 0] = 1.0  # (2K, D + A, hidden): the action's weight on unit 0
        net[0].bias[:, 0, 0] = 1.0
        net[2].weight[:, 0, 0] = 1.0
        net[2].bias[:, 0, 0] = 1.0
        net[4].weight[:, 0, 0] = sign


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
    a = agent.act(np.zeros((1, S + 3 * A), np.float32), np.zeros((1, S + A), np.float32),
                  explore=True)
    assert a.dtype == np.float32 and a.shape == (1, A)
    assert a[0, 0] == pytest.approx(expected)


def _block(seeds=(5, 6, 7), **kw):
    """A block acting by the paper's rule (these tests exercise it; ad-sac's default is
    ``delayed``)."""
    config = tiny_config("ad-sac", delay=3, aux_delay=1, **kw).replace(behavior="paper")
    return ad_sac.build(config, env_spaces("Pendulum-v1"), seeds)


def test_behaviour_rule_per_seed_acts_with_pi_where_x_aux_has_not_arrived():
    """Rows of x_aux that are all NaN: x^τ_t has not arrived for that seed (random delays);
    it acts with π(x_t) alone, the others keep the paper's rule, nothing turns NaN."""
    agent = _block()
    agent.step = 100
    fix_sample(agent.actor, 0.5, 0.0)
    fix_sample(agent.aux_actor, -0.5, 0.0)
    _linear_critic(agent, 1.0)  # the rule keeps the lower-valued a^τ = −0.5 where it can
    x = np.zeros((3, S + 3 * A), np.float32)
    x_aux = np.zeros((3, S + A), np.float32)
    x_aux[1] = np.nan
    a = agent.act(x, x_aux, explore=True)
    assert a.shape == (3, A) and np.isfinite(a).all()
    np.testing.assert_allclose(a[:, 0], [-0.5, 0.5, -0.5])
    x_aux[:] = np.nan  # none arrived: π for every seed
    np.testing.assert_allclose(agent.act(x, x_aux, explore=True)[:, 0], [0.5, 0.5, 0.5])


def test_aux_taken_counts_the_rule_steps_that_executed_pi_tau_per_seed():
    """``aux_taken`` = executed π^τ candidates / rule steps since the last read, per seed;
    a seed whose x^τ_t had not arrived counts no rule step; reads reset the counts, and the
    "delayed" behaviour reports none."""
    agent = _block(seeds=(5, 6))
    agent.step = 100
    fix_sample(agent.actor, 0.5, 0.0)
    fix_sample(agent.aux_actor, -0.5, 0.0)
    x = np.zeros((2, S + 3 * A), np.float32)
    x_aux = np.zeros((2, S + A), np.float32)
    _linear_critic(agent, 1.0)  # Q grows with a: the lower-valued a^τ = −0.5 is executed
    agent.act(x, x_aux, explore=True)
    x_aux[1] = np.nan  # seed 6: not arrived, acts with π, no rule step
    agent.act(x, x_aux, explore=True)
    _linear_critic(agent, -1.0)  # Q falls with a: π's 0.5 is the lower-valued one
    x_aux[1] = 0.0
    agent.act(x, x_aux, explore=True)
    m = agent.metrics()
    assert m[0]["aux_taken"] == pytest.approx(2 / 3)  # 2 of seed 5's 3 rule steps took π^τ
    assert m[1]["aux_taken"] == pytest.approx(1 / 2)  # seed 6: 1 of its 2 rule steps
    assert agent.metrics()[0]["aux_taken"] == 0.0  # counts reset per read: no rule step
    delayed = ad_sac.build(tiny_config("ad-sac", delay=3, aux_delay=1).replace(
        behavior="delayed"), env_spaces("Pendulum-v1"))
    delayed.step = 100
    delayed.act(x[:1], x_aux[:1], explore=True)
    assert "aux_taken" not in delayed.metrics()[0]


def test_missing_x_aux_draws_the_same_noise_as_the_seed_alone():
    """A seed whose x^τ_t has not arrived draws no π^τ noise, in a block as alone; the block's
    actions are the seeds' actions alone."""
    seeds = (5, 6, 7)
    block = _block(seeds)
    singles = [_block((s,)) for s in seeds]
    rng = np.random.default_rng(0)
    for agent in (block, *singles):
        agent.step = 100
    for missing in ([1], [0, 2], [], [0, 1, 2]):
        x = rng.normal(size=(3, S + 3 * A)).astype(np.float32)
        x_aux = rng.normal(size=(3, S + A)).astype(np.float32)
        x_aux[missing] = np.nan
        actions = block.act(x, x_aux, explore=True)
        for k, single in enumerate(singles):
            np.testing.assert_allclose(actions[k], single.act(x[k:k + 1], x_aux[k:k + 1],
                                                              explore=True)[0], rtol=1e-6)
            assert torch.equal(block.gens[k].get_state(), single.gens[0].get_state())
    # Sanity: a seed with x^τ_t draws twice (π, π^τ), one without once.
    fresh = _block((6,))
    fresh.step = 100
    before = fresh.gens[0].get_state()
    fresh.act(x[:1], np.full((1, S + A), np.nan, np.float32), explore=True)
    once = fresh.gens[0].get_state()
    fresh.gens[0].set_state(before)
    fresh.act(x[:1], np.zeros((1, S + A), np.float32), explore=True)
    assert not torch.equal(once, fresh.gens[0].get_state())


def test_a_seeds_initial_weights_are_its_own_in_a_block():
    """Block [5, 6, 7] vs [6] alone (and [7, 5]): seed 6's weights, temperatures and Adam
    states are the same whatever its block mates."""
    block, alone, other = _block((5, 6, 7)), _block((6,)), _block((7, 6))
    for got in (seed_slices(block, 1), seed_slices(other, 1)):
        want = seed_slices(alone, 0)
        assert got.keys() == want.keys()
        assert all(torch.equal(got[n], want[n]) for n in want)
    assert not torch.equal(seed_slices(block, 0)["actor.body.0.weight"],
                           seed_slices(block, 1)["actor.body.0.weight"])


@pytest.mark.parametrize("actor_every", [1, 2])
def test_block_update_equals_single_seed_updates(actor_every):
    """One block of K = 3 seeds updated on its per-seed batches = three single-seed agents
    updated on theirs (same coin sequence): parameters, Adam states, α, α^τ, metrics, noise."""
    config = value_config("ad-sac", delay=3, aux_delay=1, hidden=(8, 8),
                          actor_every=actor_every)
    block, _ = check_block_equals_singles(ad_sac, config, aux_delay=1)
    m = block.metrics()[0]
    assert {"actor_loss", "aux_actor_loss", "alpha", "aux_alpha"} <= set(m)  # both branches


def test_warm_up_is_uniform_and_touches_no_network():
    agent = _block((5, 6, 7))
    calls = widths_seen(agent.actor) + widths_seen(agent.aux_actor)
    actions = np.array([agent.act(np.zeros((3, S + 3 * A), np.float32),
                                  np.zeros((3, S + A), np.float32), explore=True)
                        for _ in range(200)])  # (200, K, A)
    assert calls == [] and actions.min() >= -2.0 and actions.max() <= 2.0
    assert actions.std() > 0.9  # uniform on [-2, 2] has std 1.15
    assert not np.array_equal(actions[:, 0], actions[:, 1])  # each seed its own draws
    alone = _block((6,))
    np.testing.assert_array_equal(
        actions[:, 1], [alone.act(np.zeros((1, S + 3 * A), np.float32), None,
                                  explore=True)[0] for _ in range(200)])


def test_evaluation_uses_the_delayed_actor_only():
    agent = _agent()
    aux_calls = widths_seen(agent.aux_actor)
    x = np.linspace(-1, 1, S + 3 * A).astype(np.float32)[None]
    a1, a2 = (agent.act(x, None, explore=False) for _ in range(2))
    assert a1.shape == (1, A)
    expected = agent.actor.mode(torch.as_tensor(x)[None]).detach().numpy()[0]
    np.testing.assert_allclose(a1, expected, rtol=1e-6)
    np.testing.assert_array_equal(a1, a2)
    sampler = ad_sac.build(tiny_config("ad-sac", delay=3, aux_delay=1).replace(eval_sample=True),
                           env_spaces("Pendulum-v1"))
    s1, s2 = (sampler.act(x, None, explore=False) for _ in range(2))
    assert not np.array_equal(s1, s2)
    assert aux_calls == []


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_state_dict_round_trip_of_a_block_resumes_exactly():
    check_block_state_dict_round_trip(ad_sac, "ad-sac", aux_delay=1)


# ----------------------------------------------------------------------------- smoke
SMOKE = {"learning_starts": 100, "batch_size": 32, "hidden": (32, 32)}


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_smoke_pendulum_is_reproducible():
    config = TrialConfig(algo="ad-sac", env="Pendulum-v1", delay=5, aux_delay=0, seed=1,
                         total_steps=200, eval_interval=100, eval_episodes=1, hparams=SMOKE)
    (first,), (second,) = run_trial(config), run_trial(config)
    assert [r.step for r in first] == [100, 200]
    assert [r.return_mean for r in first] == [r.return_mean for r in second]
    assert {"critic_loss", "q_mean", "alpha", "aux_alpha"} <= set(first[-1].metrics)


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_smoke_mujoco():
    config = TrialConfig(algo="ad-sac", env="InvertedPendulum-v4", delay=4, aux_delay=2, seed=1,
                         total_steps=200, eval_interval=200, eval_episodes=1, hparams=SMOKE)
    ((record,),) = run_trial(config)
    assert record.step == 200 and np.isfinite(record.return_mean)
    assert np.isfinite(record.metrics["critic_loss"])


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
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
