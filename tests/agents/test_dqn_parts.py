"""Unit tests of the shared DQN pieces: hand-checkable TD targets, behaviour rule, schedules."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from adrl.agents import dqn_parts as dp
from adrl.agents.nets import init_generators
from adrl.config import TrialConfig
from adrl.errors import ConfigError
from adrl.replay import TransitionBatch

torch.set_num_threads(1)  # as the trial runner does; two threads crawl on a busy machine


class Table(nn.Module):
    """Q-"network" that looks its output up: input (B, 1) holds a row index of ``table``."""

    def __init__(self, table: list[list[float]]):
        super().__init__()
        self.table = torch.tensor(table)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.table[x[:, 0].long()]


def rows(*idx: int) -> torch.Tensor:
    return torch.tensor([[float(i)] for i in idx])


# ----------------------------------------------------------------------------- TD targets
def test_max_target_by_hand() -> None:
    target = Table([[1.0, 3.0, 2.0], [5.0, 0.0, 0.0]])
    y = dp.max_target(target, reward=torch.tensor([1.0, 2.0]),
                      bootstrap=torch.tensor([0.99, 0.0]), next_obs=rows(0, 1))
    # 1 + 0.99·max(1, 3, 2) = 3.97; the second terminated: 2 + 0.
    torch.testing.assert_close(y, torch.tensor([3.97, 2.0]))


def test_aux_bootstrap_target_picks_with_q_and_values_with_q_aux() -> None:
    q_target = Table([[1.0, 3.0, 2.0], [0.0, 0.0, 7.0]])  # argmax: 1, 2
    aux_target = Table([[10.0, 20.0, 30.0], [4.0, 5.0, 6.0]])  # max would be 30, 6
    y = dp.aux_bootstrap_target(q_target, aux_target, reward=torch.tensor([1.0, -1.0]),
                                bootstrap=torch.tensor([0.5, 0.9]), next_obs=rows(0, 1),
                                next_aux_obs=rows(0, 1))
    # 1 + 0.5·Q̂^τ(·, 1) = 1 + 10 = 11;  −1 + 0.9·Q̂^τ(·, 2) = −1 + 5.4 = 4.4.
    torch.testing.assert_close(y, torch.tensor([11.0, 4.4]))


def test_to_batch_bootstrap_cut_by_termination_not_truncation() -> None:
    b = TransitionBatch(
        obs=np.zeros((3, 2), np.float32), aux_obs=None, action=np.array([0, 1, 2]),
        reward=np.array([1.0, 1.0, 1.0], np.float32), next_obs=np.ones((3, 2), np.float32),
        next_aux_obs=None, discount=np.array([0.99, 0.99, 0.99], np.float32),
        terminated=np.array([0.0, 1.0, 0.0], np.float32),  # row 2: truncated, bootstraps
    )
    t = dp.to_batch(b)
    torch.testing.assert_close(t.bootstrap, torch.tensor([0.99, 0.0, 0.99]))
    assert t.action.dtype == torch.int64 and t.aux_obs is None


def test_fit_moves_q_towards_target_and_leaves_target_net() -> None:
    hp = dp.Hyperparams(hidden=(8,), lr=1e-2)
    q = dp.make_qnet(3, 2, hp, init_generators((0,), 1))
    before = [p.clone() for p in q.target.parameters()]
    gen = torch.Generator().manual_seed(0)
    obs = torch.randn(1, 16, 3, generator=gen)
    action = torch.randint(0, 2, (1, 16), generator=gen)
    y = torch.full((1, 16), 5.0)
    losses = [float(dp.fit(q, obs, action, y)[0][0]) for _ in range(100)]
    assert losses[-1] < 0.1 * losses[0]
    assert all(torch.equal(a, b) for a, b in zip(before, q.target.parameters(), strict=True))
    dp.copy_target(q)
    assert all(torch.equal(a, b)
               for a, b in zip(q.net.parameters(), q.target.parameters(), strict=True))


def test_fit_gives_each_seed_its_own_loss_and_gradient() -> None:
    """Two seeds, targets 5 and −5: the per-seed losses are reported apart, and a seed whose
    Q already equals its target gets no gradient from the other seed's error."""
    hp = dp.Hyperparams(hidden=(4,), lr=1e-2)
    q = dp.make_qnet(3, 2, hp, init_generators((0, 1), 1))
    obs = torch.randn(2, 8, 3, generator=torch.Generator().manual_seed(0))
    action = torch.zeros(2, 8, dtype=torch.int64)
    with torch.no_grad():
        exact = q.net(obs).gather(-1, action.unsqueeze(-1)).squeeze(-1)[1:]  # (1, 8)
    y = torch.cat([torch.full((1, 8), 5.0), exact])
    before = [p[1].clone() for p in q.net.parameters()]
    losses, _ = dp.fit(q, obs, action, y)
    assert losses.shape == (2,) and losses[0] > 0.1 and losses[1] == pytest.approx(0.0, abs=1e-10)
    for p in q.net.parameters():
        assert p.grad is not None and torch.count_nonzero(p.grad[1]) == 0
    # Adam with a zero gradient and zero moments leaves seed 1 where it was.
    assert all(torch.equal(b, p[1]) for b, p in zip(before, q.net.parameters(), strict=True))


def test_make_qnet_is_seeded_and_leaves_global_rng_alone() -> None:
    hp = dp.Hyperparams(hidden=(4,))
    torch.manual_seed(123)
    expected_next = torch.rand(1)
    torch.manual_seed(123)
    a = dp.make_qnet(3, 2, hp, init_generators((7,), 1))
    assert torch.equal(torch.rand(1), expected_next)
    b = dp.make_qnet(3, 2, hp, init_generators((7,), 1))
    c = dp.make_qnet(3, 2, hp, init_generators((8,), 1))
    both = dp.make_qnet(3, 2, hp, init_generators((8, 7), 1))
    assert torch.equal(a.net[0].weight, b.net[0].weight)
    assert not torch.equal(a.net[0].weight, c.net[0].weight)
    assert torch.equal(a.net[0].weight, a.target[0].weight)
    # In a block, each seed gets exactly its own weights.
    assert torch.equal(both.net[0].weight[1], a.net[0].weight[0])
    assert torch.equal(both.net[2].bias[0], c.net[2].bias[0])


# ----------------------------------------------------------------------------- acting
def test_numpy_q_values_match_torch_and_follow_updates() -> None:
    hp = dp.Hyperparams(hidden=(16, 8), lr=1e-2)
    q = dp.make_qnet(5, 3, hp, init_generators((0, 1), 1))
    actor = dp.Actor(q.net)
    x = np.random.default_rng(0).standard_normal((2, 5)).astype(np.float32)

    def torch_q() -> np.ndarray:
        with torch.no_grad():
            return q.net(torch.from_numpy(x)[:, None])[:, 0].numpy()

    assert actor(x).shape == (2, 3)
    np.testing.assert_allclose(actor(x), torch_q(), rtol=1e-5, atol=1e-6)
    before = actor(x).copy()
    dp.fit(q, torch.randn(2, 8, 5), torch.zeros(2, 8, dtype=torch.int64), torch.full((2, 8), 9.0))
    assert not np.allclose(actor(x), before)  # the views saw the Adam step
    np.testing.assert_allclose(actor(x), torch_q(), rtol=1e-5, atol=1e-6)
    other = dp.make_qnet(5, 3, hp, init_generators((2, 3), 1))
    dp.load_qnet_state(q, dp.qnet_state(other))  # resume copies in place: views stay live
    with torch.no_grad():
        expected = other.net(torch.from_numpy(x)[:, None])[:, 0].numpy()
    np.testing.assert_allclose(actor(x), expected, rtol=1e-5, atol=1e-6)


def _rule(q: list[float], q_aux: list[float]) -> tuple[int, int, int]:
    chosen, a_delayed, a_aux = dp.conservative_action(np.array([q]), np.array([q_aux]))
    return int(chosen[0]), int(a_delayed[0]), int(a_aux[0])


def test_conservative_action_rule() -> None:
    # Greedy actions differ: Q^τ values the delayed one (1) lower than its own (0) → take 1.
    assert _rule([0.0, 1.0, 0.0], [5.0, 2.0, 1.0]) == (1, 1, 0)
    # A tie under Q^τ goes to the auxiliary action (as in the reference code).
    assert _rule([0.0, 1.0, 0.0], [2.0, 2.0, 0.0]) == (0, 1, 0)
    # Agreement: that action.
    assert _rule([0.0, 0.0, 3.0], [0.0, 1.0, 4.0]) == (2, 2, 2)
    # A block applies the rule per seed.
    chosen, _, _ = dp.conservative_action(np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]]),
                                          np.array([[5.0, 2.0, 1.0], [2.0, 2.0, 0.0]]))
    assert chosen.tolist() == [1, 0]


def test_conservative_rule_equals_delayed_action_without_ties() -> None:
    """The argmin over {argmax Q, argmax Q^τ} under Q^τ is argmax Q unless Q^τ ties them."""
    rng = np.random.default_rng(0)
    q, q_aux = rng.standard_normal((200, 4)), rng.standard_normal((200, 4))
    assert dp.conservative_action(q, q_aux)[0].tolist() == q.argmax(axis=1).tolist()


def test_epsilon_greedy_calls_greedy_only_when_exploiting() -> None:
    rng = np.random.default_rng(0)
    calls = []

    def greedy() -> np.ndarray:
        calls.append(1)
        return np.array([7])

    draws = [int(dp.epsilon_greedy([rng], 0.25, 3, greedy)[0]) for _ in range(4000)]
    explored = [a for a in draws if a != 7]
    assert len(calls) == draws.count(7)
    assert 0.2 < len(explored) / len(draws) < 0.3
    assert set(explored) == {0, 1, 2}
    assert all(dp.epsilon_greedy([rng], 0.0, 3, greedy)[0] == 7 for _ in range(50))


def test_epsilon_greedy_draws_each_seed_from_its_own_generator() -> None:
    """Seed k's draws come from rngs[k] alone: its actions in a block equal its actions with
    that generator alone (the other seed's ε draws do not shift them)."""
    alone, in_block, other = (np.random.default_rng(3), np.random.default_rng(3),
                              np.random.default_rng(4))
    want = [int(dp.epsilon_greedy([alone], 0.5, 5, lambda: np.array([9]))[0])
            for _ in range(300)]
    got = [int(dp.epsilon_greedy([other, in_block], 0.5, 5, lambda: np.array([8, 9]))[1])
           for _ in range(300)]
    assert got == want and 9 in got and len(set(got)) > 2


# ----------------------------------------------------------------------------- schedules
def test_epsilon_schedule() -> None:
    hp = dp.Hyperparams()  # 1.0 → 0.05 over 200k steps
    assert dp.epsilon_at(0, hp) == 1.0
    assert dp.epsilon_at(100_000, hp) == pytest.approx(0.525)
    assert dp.epsilon_at(200_000, hp) == pytest.approx(0.05)
    assert dp.epsilon_at(10**6, hp) == pytest.approx(0.05)
    assert dp.epsilon_at(0, dp.Hyperparams(eps_decay_steps=0)) == pytest.approx(0.05)


def test_lr_schedule() -> None:
    hp = dp.Hyperparams(lr=1e-3)
    assert dp.lr_at(0, 99, hp) == pytest.approx(1e-3)
    assert dp.lr_at(50, 99, hp) == pytest.approx(5e-4)
    assert dp.lr_at(99, 99, hp) > 0.0
    assert dp.lr_at(50, 99, dp.Hyperparams(lr=1e-3, lr_anneal=False)) == 1e-3


def test_train_and_target_schedule() -> None:
    hp = dp.Hyperparams(learning_starts=12, train_freq=5, target_update_freq=20)
    assert [s for s in range(1, 41) if dp.should_train(s, hp)] == [15, 20, 25, 30, 35, 40]
    assert [s for s in range(1, 41) if dp.should_copy_target(s, hp)] == [20, 40]


# ----------------------------------------------------------------------------- config
def test_defaults_follow_the_paper_and_reference_code() -> None:
    hp = dp.Hyperparams()
    assert (hp.hidden, hp.batch_size, hp.gamma, hp.lr) == ((128, 64), 128, 0.99, 2.5e-4)
    assert (hp.eps_start, hp.eps_end, hp.train_freq, hp.target_update_freq) == (1.0, 0.05, 5, 500)
    assert (hp.buffer_size, hp.learning_starts, hp.eps_decay_steps) == (10_000, 10_000, 200_000)


@pytest.mark.parametrize(("field", "value", "message"), [
    ("lr", -1, "lr=-1 must be > 0"),
    ("gamma", 1.5, "gamma=1.5 must be in (0, 1]"),
    ("eps_end", 2.0, "eps_end=2.0 must be in [0, 1]"),
    ("batch_size", 0, "batch_size=0 must be an integer >= 1"),
    ("buffer_size", 1, "buffer_size=1 must be an integer >= 2"),
    ("train_freq", 0, "train_freq=0 must be an integer >= 1"),
    ("hidden", (), "hidden=() must be a non-empty list of ints > 0"),
])
def test_hyperparams_validation_names_the_field(field: str, value: object, message: str) -> None:
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace(")", r"\)")
                       .replace("[", r"\[").replace("]", r"\]")):
        dp.Hyperparams(**{field: value})  # type: ignore[arg-type]


def test_config_round_trip_keeps_hidden_a_tuple() -> None:
    cfg = TrialConfig(algo="a-dqn", env="Acrobot-v1", delay=2, seed=0, total_steps=100,
                      hparams={"hidden": [32, 16], "learning_starts": 10})
    assert cfg.hparams.hidden == (32, 16)
    again = TrialConfig.from_dict(cfg.to_dict())
    assert again == cfg
    with pytest.raises(ConfigError, match="learning_starts=100"):
        TrialConfig(algo="dqn", env="Acrobot-v1", delay=2, seed=0, total_steps=100,
                    hparams={"learning_starts": 100})
