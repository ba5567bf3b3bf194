"""AD-DQN: update schedule and coin, behaviour rules, smoke run, reproducibility, resume."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from adrl.agents import ad_dqn
from adrl.agents import dqn_parts as dp
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from adrl.trial import run_trial
from tests.agents import dqn_testing as dt

torch.set_num_threads(1)  # as the trial runner does; two threads crawl on a busy machine
ENV = "Acrobot-v1"
SMALL = {"hidden": (32, 32), "batch_size": 32, "learning_starts": 100, "buffer_size": 2000,
         "train_freq": 5, "target_update_freq": 50}


def config(total_steps: int = 400, aux_delay: int = 0, behavior: str = "paper",
           seed: int = 0, **hparams: object) -> TrialConfig:
    return TrialConfig(algo="ad-dqn", env=ENV, delay=10, aux_delay=aux_delay, seed=seed,
                       total_steps=total_steps, behavior=behavior, eval_interval=total_steps,
                       eval_episodes=1, hparams={**SMALL, **hparams})


def test_update_schedule_coin_and_target_copies(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = config(total_steps=2000)
    agent = ad_dqn.build(cfg, env_spaces(ENV))
    trained: list[str] = []
    real_fit = dp.fit

    def spy(q: dp.QNet, obs: torch.Tensor, action: torch.Tensor, target: torch.Tensor
            ) -> tuple[np.ndarray, np.ndarray]:
        trained.append("aux" if q is agent.q_aux else "q")
        # Each net trains on its own view: x^τ (S + Δτ·A = 6) or x (S + Δ·A = 36); K = 1.
        assert obs.shape == (1, 32, 6 if q is agent.q_aux else 36)
        return real_fit(q, obs, action, target)

    monkeypatch.setattr(ad_dqn, "fit", spy)
    replay = dt.filled_replay(600)
    for step in range(1, 601):
        agent.update(replay, step)
    # Steps 100, 105, ..., 600: 101 batches, each trains exactly one net.
    assert len(trained) == 101
    assert 30 <= trained.count("aux") <= 71  # a fair coin (P(outside) < 1e-4)
    # The last step (600) is a target-copy step: both targets equal their nets.
    for q in (agent.q, agent.q_aux):
        assert all(torch.equal(a, b)
                   for a, b in zip(q.net.parameters(), q.target.parameters(), strict=True))
    (m,) = agent.metrics()
    assert {"loss", "q_mean", "aux_loss", "aux_q_mean", "epsilon", "lr"} <= set(m)
    assert all(math.isfinite(v) for v in m.values())


def _tied_agent(behavior: str) -> ad_dqn.ADDQNAgent:
    """Q prefers action 2 everywhere; Q^τ ties all actions (so its argmax is 0)."""
    agent = ad_dqn.build(config(behavior=behavior), env_spaces(ENV))
    with torch.no_grad():
        for net, bias in ((agent.q.net, [0.0, 0.0, 1.0]), (agent.q_aux.net, [3.0, 3.0, 3.0])):
            net[-1].weight.zero_()
            net[-1].bias.copy_(torch.tensor(bias).view(1, 1, 3))
    return agent


def test_behaviour_paper_rule_vs_delayed_vs_evaluation() -> None:
    x, x_aux = np.zeros((1, 36), np.float32), np.zeros((1, 6), np.float32)
    paper = _tied_agent("paper")
    # Greedy actions: Q → 2, Q^τ → 0; Q^τ ties them, so the rule keeps the auxiliary one.
    assert paper.act(x, x_aux, explore=False).tolist() == [0]
    assert paper.act(x, None, explore=False).tolist() == [2]  # evaluation: Q(x_t) alone
    assert _tied_agent("delayed").act(x, x_aux, explore=False).tolist() == [2]
    (m,) = paper.metrics()
    assert m["disagree"] == 1.0 and m["aux_taken"] == 1.0  # one rule step, counted once
    again = paper.metrics()[0]  # counts reset per read: no rule step since, 0
    assert again["disagree"] == 0.0 and again["aux_taken"] == 0.0
    assert "disagree" not in _tied_agent("delayed").metrics()[0]  # no rule, no count


def test_paper_rule_falls_back_to_q_for_a_seed_whose_aux_view_has_not_arrived() -> None:
    """Random delays: a NaN row of x^τ means "not arrived": that seed acts on Q(x_t) alone,
    the other seeds of the block still follow the rule."""
    agent = ad_dqn.build(config(behavior="paper"), env_spaces(ENV), seeds=(0, 1))
    with torch.no_grad():
        for net, bias in ((agent.q.net, [0.0, 0.0, 1.0]), (agent.q_aux.net, [3.0, 3.0, 3.0])):
            net[-1].weight.zero_()
            net[-1].bias.copy_(torch.tensor(bias).view(1, 1, 3).expand(2, 1, 3))
    x = np.zeros((2, 36), np.float32)
    x_aux = np.zeros((2, 6), np.float32)
    x_aux[1] = np.nan
    assert agent.act(x, x_aux, explore=False).tolist() == [0, 2]


def test_exploration_follows_epsilon() -> None:
    agent = _tied_agent("delayed")
    x = np.zeros((1, 36), np.float32)
    agent.step = 0  # ε = 1: uniform
    actions = [int(agent.act(x, None, explore=True)[0]) for _ in range(300)]
    assert set(actions) == {0, 1, 2}
    agent.step = 10**7  # ε = 0.05
    actions = [int(agent.act(x, None, explore=True)[0]) for _ in range(600)]
    assert 0.9 < actions.count(2) / 600 < 0.995


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize("aux_delay", [0, 5])
def test_smoke_acrobot_delay_10(aux_delay: int) -> None:
    from adrl.trial import Trial

    cfg = config(total_steps=1500, aux_delay=aux_delay, **dt.SMOKE_LR)
    trial = Trial(cfg.replace(eval_interval=750))
    (records,) = trial.run()
    assert [r.step for r in records] == [750, 1500]
    m = records[-1].metrics
    assert {"loss", "aux_loss", "disagree"} <= set(m)
    # Every reward is −1: both Q (bootstrapping on Q^τ) and Q^τ must have come down from
    # their ≈ 0 start without passing −1/(1 − γ) (dqn_testing.SMOKE_LR).
    b = trial.replay.sample(512, delay=10, aux_delay=aux_delay, rngs=[np.random.default_rng(0)])
    agent = trial.agent
    assert isinstance(agent, ad_dqn.ADDQNAgent) and b.aux_obs is not None
    assert dt.ACROBOT_Q_FLOOR < dt.mean_greedy_q(agent.q.net, b.obs) < -1.0
    assert dt.ACROBOT_Q_FLOOR < dt.mean_greedy_q(agent.q_aux.net, b.aux_obs) < -1.0
    assert dt.ACROBOT_Q_FLOOR < min(m["q_mean"], m["aux_q_mean"])
    assert max(m["q_mean"], m["aux_q_mean"]) < -1.0


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_reproducible_with_a_seed() -> None:
    (a,) = run_trial(config(total_steps=400, seed=3))
    (b,) = run_trial(config(total_steps=400, seed=3))
    (c,) = run_trial(config(total_steps=400, seed=4))
    assert a[-1].metrics == b[-1].metrics and a[-1].return_mean == b[-1].return_mean
    assert a[-1].metrics != c[-1].metrics


def test_state_dict_resumes_exactly() -> None:
    spaces = env_spaces(ENV)
    replay = dt.filled_replay(300)
    a = ad_dqn.build(config(), spaces)
    for step in range(1, 201):
        a.update(replay, step)
    b = ad_dqn.build(config(seed=9), spaces)  # different init: everything must come over
    b.load_state_dict(a.state_dict())
    for step in range(201, 301):
        a.update(replay, step)
        b.update(replay, step)
    for qa, qb in ((a.q, b.q), (a.q_aux, b.q_aux)):
        for pa, pb in zip(qa.net.parameters(), qb.net.parameters(), strict=True):
            assert torch.equal(pa, pb)
    x = np.ones((1, 36), np.float32)
    assert [int(a.act(x, None, explore=True)[0]) for _ in range(20)] == [
        int(b.act(x, None, explore=True)[0]) for _ in range(20)]


# ----------------------------------------------------------------------------- values by hand
# One update on a hand-built batch (tests/agents/dqn_testing.py): x (Δ = 2, 7 inputs),
# x' , x^τ (Δτ = 1, 4 inputs) and x^τ' all differ, as do the rewards; the four nets (Q, Q̂,
# Q^τ, Q̂^τ) carry different hand-set weights, so every mix-up of view or net changes a target.
def _value_agent(monkeypatch: pytest.MonkeyPatch, train_aux: bool
                 ) -> tuple[ad_dqn.ADDQNAgent, dict[str, dt.Params], dt.FakeReplay]:
    # The coin: P(train Q^τ) = 1 or 0 makes the branch certain.
    monkeypatch.setattr(ad_dqn, "AUX_UPDATE_PROB", 1.0 if train_aux else 0.0)
    cfg = TrialConfig(algo="ad-dqn", env=ENV, delay=2, aux_delay=1, seed=0,
                      total_steps=dt.TOTAL_STEPS, hparams=dt.HPARAMS)
    agent = ad_dqn.build(cfg, dt.SPACES)
    d, d_aux = dt.SPACES.obs_dim(2), dt.SPACES.obs_dim(1)
    params = {"q": dt.draw_params(d, 1), "q_target": dt.draw_params(d, 2),
              "aux": dt.draw_params(d_aux, 3), "aux_target": dt.draw_params(d_aux, 4)}
    for name, net in (("q", agent.q.net), ("q_target", agent.q.target),
                      ("aux", agent.q_aux.net), ("aux_target", agent.q_aux.target)):
        dt.write_params(net, params[name])
    params = {k: dt.as_f32(v) for k, v in params.items()}
    replay = dt.FakeReplay({2: dt.views(d, 10), 1: dt.views(d_aux, 11)}, dt.ACTION, dt.REWARD,
                           dt.DISCOUNT, dt.TERMINATED)
    return agent, params, replay


def _f64(x: np.ndarray) -> np.ndarray:
    return x.astype(np.float64)


def test_q_update_by_hand_bootstraps_on_the_aux_target_net_at_the_next_aux_view(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """y = r + γ(1 − term)·Q̂^τ(x^τ', argmax_a Q̂(x', a)); one Adam step on mean (Q(x, a) − y)²."""
    agent, p, replay = _value_agent(monkeypatch, train_aux=False)
    (x, x1), (xa, xa1) = (tuple(map(_f64, replay.views[k])) for k in (2, 1))
    r, a = _f64(dt.REWARD), dt.ACTION
    cont = dt.GAMMA * (1.0 - _f64(dt.TERMINATED))
    rows = np.arange(len(a))

    def target(q_pick: dt.Params, x_pick: np.ndarray, q_value: dt.Params, x_value: np.ndarray,
               bootstrap: np.ndarray = cont) -> np.ndarray:
        a_next = dt.forward(q_pick, x_pick).argmax(1)
        return r + bootstrap * dt.forward(q_value, x_value)[rows, a_next]

    y = target(p["q_target"], x1, p["aux_target"], xa1)
    dt.assert_each_differs(y, {
        "online nets in the target": target(p["q"], x1, p["aux"], xa1),
        "current views in the target": target(p["q_target"], x, p["aux_target"], xa),
        "online nets and current views (the issue's copy)": target(p["q"], x, p["aux"], xa),
        "online Q picks a' (double-DQN style)": target(p["q"], x1, p["aux_target"], xa1),
        "online Q^τ values a'": target(p["q_target"], x1, p["aux"], xa1),
        "Q̂ values its own a' (plain DQN on x)": target(p["q_target"], x1, p["q_target"], x1),
        "max of Q̂^τ instead of Q̂'s argmax": r + cont * dt.forward(p["aux_target"], xa1).max(1),
        "no termination mask": target(p["q_target"], x1, p["aux_target"], xa1,
                                      np.full(6, dt.GAMMA)),
        "γ² instead of γ": target(p["q_target"], x1, p["aux_target"], xa1, cont * dt.GAMMA),
        "sign of the bootstrap": target(p["q_target"], x1, p["aux_target"], xa1, -cont),
    })
    loss, q_mean, grad = dt.td_loss_and_grad(p["q"], x, a, y)
    grads = dt.capture_grads(agent.q.optimizer, agent.q.net)
    aux_steps = dt.capture_grads(agent.q_aux.optimizer, agent.q_aux.net)

    agent.update(replay, dt.STEP)  # type: ignore[arg-type]

    assert replay.calls == [{"batch_size": 6, "delay": 2, "aux_delay": 1, "n_step": 1,
                             "gamma": dt.GAMMA}]
    (m,) = agent.metrics()
    assert m["loss"] == pytest.approx(loss, rel=1e-5)
    assert m["q_mean"] == pytest.approx(q_mean, rel=1e-5)
    assert "aux_loss" not in m and aux_steps == []  # Q^τ took no step
    assert len(grads) == 1
    dt.assert_params_close(grads[0], grad, atol=1e-5)
    assert agent.q.optimizer.param_groups[0]["lr"] == pytest.approx(dt.LR_AT_STEP)
    # One Adam step down the gradient (the first: θ − lr·g/(|g| + ε)) ...
    dt.assert_params_close(dt.read_params(agent.q.net),
                           dt.adam_first_step(p["q"], grad, dt.LR_AT_STEP))
    # ... and nothing else moved.
    for name, net in (("q_target", agent.q.target), ("aux", agent.q_aux.net),
                      ("aux_target", agent.q_aux.target)):
        dt.assert_params_close(dt.read_params(net), p[name], atol=0.0)


def test_aux_update_by_hand_is_dqn_on_the_aux_views(monkeypatch: pytest.MonkeyPatch) -> None:
    """y^τ = r + γ(1 − term)·max_a Q̂^τ(x^τ', a); one Adam step on mean (Q^τ(x^τ, a) − y^τ)²."""
    agent, p, replay = _value_agent(monkeypatch, train_aux=True)
    (_x, x1), (xa, xa1) = (tuple(map(_f64, replay.views[k])) for k in (2, 1))
    r, a = _f64(dt.REWARD), dt.ACTION
    cont = dt.GAMMA * (1.0 - _f64(dt.TERMINATED))
    rows = np.arange(len(a))
    y = r + cont * dt.forward(p["aux_target"], xa1).max(1)
    a_delayed = dt.forward(p["q_target"], x1).argmax(1)
    dt.assert_each_differs(y, {
        "online Q^τ in the target": r + cont * dt.forward(p["aux"], xa1).max(1),
        "current aux view in the target": r + cont * dt.forward(p["aux_target"], xa).max(1),
        "Q̂'s action (the Δ target) instead of the max":
            r + cont * dt.forward(p["aux_target"], xa1)[rows, a_delayed],
        "no termination mask": r + dt.GAMMA * dt.forward(p["aux_target"], xa1).max(1),
        "γ² instead of γ": r + cont * dt.GAMMA * dt.forward(p["aux_target"], xa1).max(1),
    })
    loss, q_mean, grad = dt.td_loss_and_grad(p["aux"], xa, a, y)
    grads = dt.capture_grads(agent.q_aux.optimizer, agent.q_aux.net)
    q_steps = dt.capture_grads(agent.q.optimizer, agent.q.net)

    agent.update(replay, dt.STEP)  # type: ignore[arg-type]

    # The aux batch is built at Δτ alone: obs = x^τ_t, next_obs = x^τ_{t+1}.
    assert replay.calls == [{"batch_size": 6, "delay": 1, "aux_delay": None, "n_step": 1,
                             "gamma": dt.GAMMA}]
    (m,) = agent.metrics()
    assert m["aux_loss"] == pytest.approx(loss, rel=1e-5)
    assert m["aux_q_mean"] == pytest.approx(q_mean, rel=1e-5)
    assert "loss" not in m and q_steps == []
    assert len(grads) == 1
    dt.assert_params_close(grads[0], grad, atol=1e-5)
    assert agent.q_aux.optimizer.param_groups[0]["lr"] == pytest.approx(dt.LR_AT_STEP)
    dt.assert_params_close(dt.read_params(agent.q_aux.net),
                           dt.adam_first_step(p["aux"], grad, dt.LR_AT_STEP))
    for name, net in (("q", agent.q.net), ("q_target", agent.q.target),
                      ("aux_target", agent.q_aux.target)):
        dt.assert_params_close(dt.read_params(net), p[name], atol=0.0)


def test_target_copies_follow_the_update_at_a_copy_step(monkeypatch: pytest.MonkeyPatch) -> None:
    """At a step that is both a train and a copy step, the copy takes the *updated* nets."""
    agent, p, replay = _value_agent(monkeypatch, train_aux=False)
    agent.hp = dp.Hyperparams(**{**dt.HPARAMS, "target_update_freq": dt.STEP})
    agent.update(replay, dt.STEP)  # type: ignore[arg-type]
    moved = dt.read_params(agent.q.net)
    assert np.max(np.abs(moved["W2"] - p["q"]["W2"])) > 1e-3
    dt.assert_params_close(dt.read_params(agent.q.target), moved, atol=0.0)
    dt.assert_params_close(dt.read_params(agent.q_aux.target), p["aux"], atol=0.0)


# ----------------------------------------------------------------------------- a block of seeds
@pytest.mark.parametrize("train_aux", [False, True])
def test_a_block_update_is_its_seeds_updates(monkeypatch: pytest.MonkeyPatch,
                                             train_aux: bool) -> None:
    """From identical state, one update of a K = 3 block equals three single-seed updates on
    each seed's own batch: nothing in the stacked nets, the losses or Adam mixes seeds."""
    monkeypatch.setattr(ad_dqn, "AUX_UPDATE_PROB", 1.0 if train_aux else 0.0)
    cfg = TrialConfig(algo="ad-dqn", env=ENV, delay=2, aux_delay=1, seed=0,
                      total_steps=dt.TOTAL_STEPS, hparams=dt.HPARAMS)
    seeds = (4, 5, 6)
    block = ad_dqn.build(cfg, dt.SPACES, seeds=seeds)
    singles = [ad_dqn.build(cfg, dt.SPACES, seeds=(s,)) for s in seeds]
    d, d_aux = dt.SPACES.obs_dim(2), dt.SPACES.obs_dim(1)
    per_seed = [{2: dt.views(d, 10 + k), 1: dt.views(d_aux, 20 + k)} for k in range(3)]
    rng = np.random.default_rng(0)
    actions = rng.integers(0, 3, (3, 6))
    rewards = rng.normal(size=(3, 6)).astype(np.float32)

    def stacked(delay: int, i: int) -> np.ndarray:
        return np.stack([v[delay][i] for v in per_seed])

    block_replay = dt.FakeReplay({k: (stacked(k, 0), stacked(k, 1)) for k in (1, 2)},
                                 actions, rewards, np.tile(dt.DISCOUNT, (3, 1)),
                                 np.tile(dt.TERMINATED, (3, 1)), n_seeds=3)
    block.update(block_replay, dt.STEP)  # type: ignore[arg-type]
    for k, single in enumerate(singles):
        replay = dt.FakeReplay(per_seed[k], actions[k], rewards[k], dt.DISCOUNT, dt.TERMINATED)
        single.update(replay, dt.STEP)  # type: ignore[arg-type]
        for net_b, net_s in ((block.q.net, single.q.net), (block.q_aux.net, single.q_aux.net),
                             (block.q.target, single.q.target)):
            dt.assert_params_close(dt.read_params(net_b, k), dt.read_params(net_s), atol=1e-6)
        name = "aux_loss" if train_aux else "loss"
        assert block.metrics()[k][name] == pytest.approx(single.metrics()[0][name], rel=1e-5)
    # The seeds really learned different things (their batches differ).
    assert not np.allclose(dt.read_params(block.q.net, 0)["W2"],
                           dt.read_params(block.q.net, 1)["W2"])


def test_a_seed_explores_the_same_alone_or_in_a_block() -> None:
    """ε draws come from each seed's own generator: seed 5's actions in a block (4, 5) equal
    its actions alone; the block's networks of seed 5 are its networks alone."""
    spaces = env_spaces(ENV)
    alone = ad_dqn.build(config(behavior="delayed"), spaces, seeds=(5,))
    block = ad_dqn.build(config(behavior="delayed"), spaces, seeds=(4, 5))
    for mine, theirs in zip(alone.q.net.parameters(), block.q.net.parameters(), strict=True):
        assert torch.equal(mine[0], theirs[1])
    x = np.random.default_rng(1).standard_normal((2, 36)).astype(np.float32)
    alone.step = block.step = 100_000  # ε ≈ 0.5: both exploration and greedy steps
    got = [int(block.act(x, None, explore=True)[1]) for _ in range(200)]
    want = [int(alone.act(x[1:], None, explore=True)[0]) for _ in range(200)]
    assert got == want


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_a_seeds_values_are_its_own_whatever_its_block_mates_and_cuts(tmp_path) -> None:
    """The trial layer (issue 31): seed 6 trained alone, in the block (5, 6, 7), in the block
    (6, 9), and in (6, 9) cut and restored at two evaluation steps gets the very same records,
    value for value (every loss and Q statistic too); its block mates' differ. This needs the
    coin to be a schedule every seed shares: seeded by the block's seeds, seed 6's updates
    would follow its mates' coin."""
    from adrl.trial import Trial
    from tests.resume_contract import values

    cfg = TrialConfig(algo="ad-dqn", env="CartPole-v1", delay=4, aux_delay=1, seed=0,
                      total_steps=600, eval_interval=150, eval_episodes=2,
                      hparams={**SMALL, "learning_starts": 50, "train_freq": 1})
    alone = values(run_trial(cfg, seeds=(6,)))
    three = values(run_trial(cfg, seeds=(5, 6, 7)))
    two = values(run_trial(cfg, seeds=(6, 9)))
    trial = Trial(cfg, (6, 9))
    for i, at in enumerate((150, 450)):  # a rung's cut, then another
        trial.run(stop_at=at)
        trial.save(tmp_path / f"ck{i}")
        trial = Trial.restore(cfg, tmp_path / f"ck{i}", (6, 9))
    cut = values(trial.run())
    assert three[1] == alone[0] and two[0] == alone[0] and cut[0] == alone[0]
    assert cut[1] == two[1]
    assert three[0] != alone[0] and two[1] != alone[0]
    assert any(r[4] for r in alone[0])  # the records carry the agent's metrics
