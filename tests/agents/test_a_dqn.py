"""A-DQN: DQN on the augmented state x_t (input size, acting, smoke run, values by hand; the
resume contract is tests/resume_contract.py's, run for every algorithm by tests/test_trial.py)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from adrl.agents import a_dqn
from adrl.algos import ALGOS
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from tests.agents import dqn_testing as dt

torch.set_num_threads(1)  # as the trial runner does; two threads crawl on a busy machine
SMALL = {"hidden": (32, 32), "batch_size": 32, "learning_starts": 100, "buffer_size": 2000,
         "target_update_freq": 50}


def config(total_steps: int = 1500, seed: int = 0, **hparams: object) -> TrialConfig:
    return TrialConfig(algo="a-dqn", env="Acrobot-v1", delay=10, seed=seed,
                       total_steps=total_steps, eval_interval=750, eval_episodes=1,
                       hparams={**SMALL, **hparams})


def test_acts_on_the_augmented_state() -> None:
    agent = a_dqn.build(config(), env_spaces("Acrobot-v1"))
    assert agent.q.net[0].weight.shape == (1, 6 + 10 * 3, 32)  # (K, S + Δ·A, hidden)
    x = np.random.default_rng(0).standard_normal((1, 36)).astype(np.float32)
    with torch.no_grad():
        expected = int(agent.q.net(torch.from_numpy(x)[:, None]).argmax())
    assert agent.act(x, None, explore=False).tolist() == [expected]
    agent.step = 0  # ε = 1
    assert {int(agent.act(x, None, explore=True)[0]) for _ in range(200)} == {0, 1, 2}


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_smoke_acrobot_delay_10() -> None:
    from adrl.trial import Trial

    trial = Trial(config(**dt.SMOKE_LR))
    (records,) = trial.run()
    assert [r.step for r in records] == [750, 1500]
    m = records[-1].metrics
    assert {"loss", "q_mean", "epsilon", "lr"} <= set(m)
    assert m["epsilon"] == pytest.approx(1.0 - 0.95 * 1500 / 200_000)  # the linear schedule
    assert m["lr"] == 1e-3
    # Every reward is −1: Q must have come down from its ≈ 0 start (by well over one reward)
    # without passing the floor −1/(1 − γ). Gradient ascent, or a target with the
    # bootstrap's sign flipped, stays above −1.
    x = trial.replay.sample(512, delay=10, rngs=[np.random.default_rng(0)]).obs
    assert dt.ACROBOT_Q_FLOOR < dt.mean_greedy_q(trial.agent.q.net, x) < -1.0  # type: ignore[attr-defined]
    assert dt.ACROBOT_Q_FLOOR < m["q_mean"] < -1.0
    assert 0.0 < m["loss"] < 100.0


# ----------------------------------------------------------------------------- values by hand
# Every registry entry of this module (a-dqn, its variant a-ddqn, the delay-free dqn): a new
# variant gets this test the moment it is registered, and fails until its rule is written here.
MODULE_ALGOS = [n for n, s in ALGOS.items() if s.module == a_dqn.__name__]


def test_the_value_test_covers_every_entry_of_the_module() -> None:
    assert {"a-dqn", "a-ddqn", "dqn"} <= set(MODULE_ALGOS)


@pytest.mark.parametrize("algo", MODULE_ALGOS)
def test_update_by_hand_bootstraps_on_the_target_net_at_the_next_view(algo: str) -> None:
    """y = r + γ(1 − term)·max_a Q̂(x', a); one Adam step on mean (Q(x, a) − y)². ``dqn`` is
    the same update on the delay-free view s_t (it asks the replay for Δ = 0); ``a-ddqn``, the
    registry's variant with ``options={"target": "double"}``, bootstraps on Double DQN's
    y = r + γ(1 − term)·Q̂(x', argmax_a Q(x', a)): the online net picks a', the target values it."""
    cfg = TrialConfig(algo=algo, env="Acrobot-v1", delay=2, seed=0, total_steps=dt.TOTAL_STEPS,
                      hparams=dt.HPARAMS)
    agent = a_dqn.build(cfg, dt.SPACES)
    delay = 0 if ALGOS[algo].delay_free else 2
    d = dt.SPACES.obs_dim(delay)
    p = {"q": dt.draw_params(d, 1), "q_target": dt.draw_params(d, 2)}
    dt.write_params(agent.q.net, p["q"])
    dt.write_params(agent.q.target, p["q_target"])
    p = {k: dt.as_f32(v) for k, v in p.items()}
    replay = dt.FakeReplay({delay: dt.views(d, 10)}, dt.ACTION, dt.REWARD, dt.DISCOUNT,
                           dt.TERMINATED)
    x, x1 = (v.astype(np.float64) for v in replay.views[delay])
    r, a = dt.REWARD.astype(np.float64), dt.ACTION
    cont = dt.GAMMA * (1.0 - dt.TERMINATED.astype(np.float64))
    rows = np.arange(len(a))
    q_target_next, q_next = dt.forward(p["q_target"], x1), dt.forward(p["q"], x1)
    # Who picks a' at x': the target net (DQN's max) or the online net (Double DQN).
    picks = {"max": q_target_next.argmax(1), "double": q_next.argmax(1)}
    rule = cfg.options.target  # the registry entry's option
    boot = q_target_next[rows, picks[rule]]  # Q̂(x', a'), valued by the target net
    y = r + cont * boot
    wrong = {
        "online net values a'": r + cont * q_next[rows, picks[rule]],
        "current view in the target": r + cont * dt.forward(p["q_target"], x)[rows, picks[rule]],
        "the other rule picks a'": r + cont * q_target_next[rows, picks[
            "max" if rule == "double" else "double"]],
        "the stored action instead of a'": r + cont * q_target_next[rows, a],
        "no termination mask": r + dt.GAMMA * boot,
        "γ² instead of γ": r + cont * dt.GAMMA * boot,
        "sign of the bootstrap": r - cont * boot,
    }
    dt.assert_each_differs(y, wrong)
    loss, q_mean, grad = dt.td_loss_and_grad(p["q"], x, a, y)
    grads = dt.capture_grads(agent.q.optimizer, agent.q.net)

    agent.update(replay, dt.STEP)  # type: ignore[arg-type]

    assert replay.calls == [{"batch_size": 6, "delay": delay, "aux_delay": None, "n_step": 1,
                             "gamma": dt.GAMMA}]
    (m,) = agent.metrics()
    assert m["loss"] == pytest.approx(loss, rel=1e-5)
    assert m["q_mean"] == pytest.approx(q_mean, rel=1e-5)
    assert m["lr"] == pytest.approx(dt.LR_AT_STEP)
    assert len(grads) == 1
    dt.assert_params_close(grads[0], grad, atol=1e-5)
    assert agent.q.optimizer.param_groups[0]["lr"] == pytest.approx(dt.LR_AT_STEP)
    dt.assert_params_close(dt.read_params(agent.q.net),
                           dt.adam_first_step(p["q"], grad, dt.LR_AT_STEP))
    dt.assert_params_close(dt.read_params(agent.q.target), p["q_target"], atol=0.0)


def test_no_update_before_learning_starts_or_off_the_train_frequency() -> None:
    cfg = TrialConfig(algo="a-dqn", env="Acrobot-v1", delay=2, seed=0,
                      total_steps=dt.TOTAL_STEPS, hparams=dt.HPARAMS)
    agent = a_dqn.build(cfg, dt.SPACES)
    d = dt.SPACES.obs_dim(2)
    replay = dt.FakeReplay({2: dt.views(d, 10)}, dt.ACTION, dt.REWARD, dt.DISCOUNT,
                           dt.TERMINATED)
    before = dt.read_params(agent.q.net)
    for step in (5, 9, 11, 14):  # 5 < learning_starts = 10; 11, 14 are not multiples of 5
        agent.update(replay, step)  # type: ignore[arg-type]
    assert replay.calls == []
    dt.assert_params_close(dt.read_params(agent.q.net), before, atol=0.0)


def test_a_block_update_is_its_seeds_updates() -> None:
    """One update of a K = 2 block from identical state = two single-seed updates."""
    cfg = TrialConfig(algo="a-dqn", env="Acrobot-v1", delay=2, seed=0,
                      total_steps=dt.TOTAL_STEPS, hparams=dt.HPARAMS)
    block = a_dqn.build(cfg, dt.SPACES, seeds=(1, 2))
    singles = [a_dqn.build(cfg, dt.SPACES, seeds=(s,)) for s in (1, 2)]
    d = dt.SPACES.obs_dim(2)
    views = [dt.views(d, 30 + k) for k in range(2)]
    rewards = np.stack([dt.REWARD, -dt.REWARD])
    block.update(dt.FakeReplay({2: (np.stack([v[0] for v in views]),
                                    np.stack([v[1] for v in views]))},
                               np.stack([dt.ACTION, dt.ACTION[::-1].copy()]), rewards,
                               np.tile(dt.DISCOUNT, (2, 1)), np.tile(dt.TERMINATED, (2, 1)),
                               n_seeds=2), dt.STEP)  # type: ignore[arg-type]
    for k, single in enumerate(singles):
        action = dt.ACTION if k == 0 else dt.ACTION[::-1].copy()
        single.update(dt.FakeReplay({2: views[k]}, action, rewards[k], dt.DISCOUNT,
                                    dt.TERMINATED), dt.STEP)  # type: ignore[arg-type]
        dt.assert_params_close(dt.read_params(block.q.net, k), dt.read_params(single.q.net),
                               atol=1e-6)
        assert block.metrics()[k]["loss"] == pytest.approx(single.metrics()[0]["loss"],
                                                            rel=1e-5)
