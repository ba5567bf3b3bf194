"""AD-DQN: update schedule and coin, behaviour rules, smoke run, reproducibility, resume."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from adrl.agents import ad_dqn
from adrl.agents import dqn_parts as dp
from adrl.config import TrialConfig
from adrl.envs import env_spaces, make_env
from adrl.replay import TrajectoryReplay
from adrl.trial import run_trial

torch.set_num_threads(1)  # as the trial runner does; two threads crawl on a busy machine
ENV = "Acrobot-v1"
SMALL = {"hidden": (32, 32), "batch_size": 32, "learning_starts": 100, "buffer_size": 2000,
         "train_freq": 5, "target_update_freq": 50}


def config(total_steps: int = 400, aux_delay: int = 0, behavior: str = "paper",
           seed: int = 0, **hparams: object) -> TrialConfig:
    return TrialConfig(algo="ad-dqn", env=ENV, delay=10, aux_delay=aux_delay, seed=seed,
                       total_steps=total_steps, behavior=behavior, eval_interval=total_steps,
                       eval_episodes=1, hparams={**SMALL, **hparams})


def filled_replay(steps: int, delay: int = 10) -> TrajectoryReplay:
    """A replay of random Acrobot steps."""
    spaces = env_spaces(ENV)
    env = make_env(ENV, delay=delay)
    replay = TrajectoryReplay(4 * steps, spaces, max_delay=delay)
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=0)
    state = info["state"]
    for _ in range(steps):
        a = int(rng.integers(3))
        _, r, term, trunc, info = env.step(a)
        replay.add(state, a, float(r), term, trunc, info["state"])
        state = info["state"]
        if term or trunc:
            _, info = env.reset(seed=1)
            state = info["state"]
    return replay


def test_update_schedule_coin_and_target_copies(monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = config(total_steps=2000)
    agent = ad_dqn.build(cfg, env_spaces(ENV))
    trained: list[str] = []
    real_fit = dp.fit

    def spy(q: dp.QNet, obs: torch.Tensor, action: torch.Tensor, target: torch.Tensor
            ) -> tuple[float, float]:
        trained.append("aux" if q is agent.q_aux else "q")
        # Each net trains on its own view: x^τ (S + Δτ·A = 6) or x (S + Δ·A = 36).
        assert obs.shape == (32, 6 if q is agent.q_aux else 36)
        return real_fit(q, obs, action, target)

    monkeypatch.setattr(ad_dqn, "fit", spy)
    replay = filled_replay(600)
    for step in range(1, 601):
        agent.update(replay, step)
    # Steps 100, 105, ..., 600: 101 batches, each trains exactly one net.
    assert len(trained) == 101
    assert 30 <= trained.count("aux") <= 71  # a fair coin (P(outside) < 1e-4)
    # The last step (600) is a target-copy step: both targets equal their nets.
    for q in (agent.q, agent.q_aux):
        assert all(torch.equal(a, b)
                   for a, b in zip(q.net.parameters(), q.target.parameters(), strict=True))
    m = agent.metrics()
    assert {"loss", "q_mean", "aux_loss", "aux_q_mean", "epsilon", "lr"} <= set(m)
    assert all(math.isfinite(v) for v in m.values())


def _tied_agent(behavior: str) -> ad_dqn.ADDQNAgent:
    """Q prefers action 2 everywhere; Q^τ ties all actions (so its argmax is 0)."""
    agent = ad_dqn.build(config(behavior=behavior), env_spaces(ENV))
    with torch.no_grad():
        for net, bias in ((agent.q.net, [0.0, 0.0, 1.0]), (agent.q_aux.net, [3.0, 3.0, 3.0])):
            net[-1].weight.zero_()
            net[-1].bias.copy_(torch.tensor(bias))
    return agent


def test_behaviour_paper_rule_vs_delayed_vs_evaluation() -> None:
    x, x_aux = np.zeros(36, np.float32), np.zeros(6, np.float32)
    paper = _tied_agent("paper")
    # Greedy actions: Q → 2, Q^τ → 0; Q^τ ties them, so the rule keeps the auxiliary one.
    assert paper.act(x, x_aux, explore=False) == 0
    assert paper.act(x, None, explore=False) == 2  # evaluation: Q(x_t) alone
    assert _tied_agent("delayed").act(x, x_aux, explore=False) == 2
    m = paper.metrics()
    assert m["disagree"] == 1.0 and m["aux_taken"] == 1.0  # one rule step, counted once
    assert "disagree" not in paper.metrics()  # counts reset per read


def test_exploration_follows_epsilon() -> None:
    agent = _tied_agent("delayed")
    x = np.zeros(36, np.float32)
    agent.step = 0  # ε = 1: uniform
    actions = [agent.act(x, None, explore=True) for _ in range(300)]
    assert set(actions) == {0, 1, 2}
    agent.step = 10**7  # ε = 0.05
    actions = [agent.act(x, None, explore=True) for _ in range(600)]
    assert 0.9 < actions.count(2) / 600 < 0.995


@pytest.mark.parametrize("aux_delay", [0, 5])
def test_smoke_acrobot_delay_10(aux_delay: int) -> None:
    cfg = config(total_steps=1500, aux_delay=aux_delay)
    cfg = cfg.replace(eval_interval=750)
    records = run_trial(cfg)
    assert [r.step for r in records] == [750, 1500]
    assert all(-500.0 <= r.return_mean <= 0.0 for r in records)
    assert {"loss", "aux_loss", "disagree"} <= set(records[-1].metrics)


def test_reproducible_with_a_seed() -> None:
    a = run_trial(config(total_steps=400, seed=3))
    b = run_trial(config(total_steps=400, seed=3))
    c = run_trial(config(total_steps=400, seed=4))
    assert a[-1].metrics == b[-1].metrics and a[-1].return_mean == b[-1].return_mean
    assert a[-1].metrics != c[-1].metrics


def test_state_dict_resumes_exactly() -> None:
    spaces = env_spaces(ENV)
    replay = filled_replay(300)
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
    x = np.ones(36, np.float32)
    assert [a.act(x, None, explore=True) for _ in range(20)] == [
        b.act(x, None, explore=True) for _ in range(20)]
