"""Hand-checkable pieces for the DQN-family value tests (test_ad_dqn.py, test_a_dqn.py).

Everything the expected values need is written out here in float64 numpy, independent of
``adrl.agents.dqn_parts``: the forward pass of a one-hidden-layer ReLU net, the gradient of the
mean squared TD error with respect to its parameters, and PyTorch Adam's first step. A
:class:`FakeReplay` hands the agent a hand-built :class:`~adrl.replay.TransitionBatch` and
records what the agent asked for.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from adrl.agents.nets import StackedLinear
from adrl.envs import env_spaces, make_env
from adrl.replay import TrajectoryReplay, TransitionBatch
from adrl.spaces import EnvSpaces

# A discrete task small enough to check by hand: S = 1, three actions (one-hot, A = 3), so
# x at Δ = 2 has 1 + 2·3 = 7 inputs, x^τ at Δτ = 1 has 4, the delay-free s_t 1.
N_ACTIONS = 3
SPACES = EnvSpaces(state_dim=1, action_dim=N_ACTIONS, discrete=True, n_actions=N_ACTIONS,
                   action_low=np.zeros(N_ACTIONS, np.float32),
                   action_high=np.ones(N_ACTIONS, np.float32))
HIDDEN = 3
ADAM_EPS = 1e-5
# Value-test hyper-parameters: one gradient step at env step 10 (learning_starts, a multiple
# of train_freq), no target copy before step 1000; lr 0.01 annealed over 100 steps.
HPARAMS: dict[str, Any] = {"hidden": (HIDDEN,), "batch_size": 6, "gamma": 0.9, "lr": 0.01,
                           "lr_anneal": True, "adam_eps": ADAM_EPS, "learning_starts": 10,
                           "train_freq": 5, "target_update_freq": 1000}
STEP, TOTAL_STEPS = 10, 100
LR_AT_STEP = 0.01 * (1.0 - STEP / (TOTAL_STEPS + 1))  # the annealed lr, written out

Params = dict[str, np.ndarray]  # W1 (H, D), b1 (H,), W2 (n, H), b2 (n,), float64


def draw_params(in_dim: int, seed: int) -> Params:
    """Weights for one net, fixed by the test (a seeded draw, 3 decimals: no argmax ties)."""
    rng = np.random.default_rng(seed)

    def u(*shape: int) -> np.ndarray:
        return np.round(rng.uniform(-1.0, 1.0, shape), 3)

    return {"W1": u(HIDDEN, in_dim), "b1": u(HIDDEN), "W2": u(N_ACTIONS, HIDDEN),
            "b2": u(N_ACTIONS)}


def _linears(net: nn.Sequential) -> tuple[nn.Module, nn.Module]:
    first, last = net[0], net[2]
    assert isinstance(first, StackedLinear) and isinstance(last, StackedLinear)
    return first, last


def write_params(net: nn.Sequential, p: Params, k: int = 0) -> None:
    """Copy ``p`` into seed k of a stacked ``mlp(in_dim, (HIDDEN,), N_ACTIONS, gens)`` in place
    (its weights are (K, in, out): the transpose of the (out, in) matrices written here)."""
    first, last = _linears(net)
    with torch.no_grad():
        first.weight[k].copy_(torch.from_numpy(p["W1"]).T)
        first.bias[k, 0].copy_(torch.from_numpy(p["b1"]))
        last.weight[k].copy_(torch.from_numpy(p["W2"]).T)
        last.bias[k, 0].copy_(torch.from_numpy(p["b2"]))


def _np(t: torch.Tensor | None) -> np.ndarray:
    assert t is not None
    return t.detach().double().numpy().copy()


def read_params(net: nn.Sequential, k: int = 0) -> Params:
    """Seed k's parameters in the (out, in) layout of :func:`draw_params`."""
    first, last = _linears(net)
    return {"W1": _np(first.weight[k]).T, "b1": _np(first.bias[k, 0]),
            "W2": _np(last.weight[k]).T, "b2": _np(last.bias[k, 0])}


def as_f32(p: Params) -> Params:
    """``p`` as the net holds it (float32), back in float64."""
    return {k: v.astype(np.float32).astype(np.float64) for k, v in p.items()}


def forward(p: Params, x: np.ndarray) -> np.ndarray:
    """Q(x, ·): (B, D) → (B, n) = relu(x W1ᵀ + b1) W2ᵀ + b2."""
    return np.maximum(x @ p["W1"].T + p["b1"], 0.0) @ p["W2"].T + p["b2"]


def td_loss_and_grad(p: Params, x: np.ndarray, a: np.ndarray, y: np.ndarray
                     ) -> tuple[float, float, Params]:
    """mean((Q(x, a) − y)²), mean Q(x, a), and the loss's gradient w.r.t. ``p`` (chain rule
    through the two layers, written out)."""
    batch = len(a)
    pre = x @ p["W1"].T + p["b1"]  # (B, H)
    h = np.maximum(pre, 0.0)
    q_sa = (h @ p["W2"].T + p["b2"])[np.arange(batch), a]  # (B,)
    err = q_sa - y
    d_out = np.zeros((batch, N_ACTIONS))
    d_out[np.arange(batch), a] = 2.0 * err / batch  # ∂loss/∂Q(x_i, ·)
    d_pre = (d_out @ p["W2"]) * (pre > 0)
    grad = {"W1": d_pre.T @ x, "b1": d_pre.sum(0), "W2": d_out.T @ h, "b2": d_out.sum(0)}
    return float(np.mean(err**2)), float(q_sa.mean()), grad


def adam_first_step(p: Params, grad: Params, lr: float, eps: float = ADAM_EPS) -> Params:
    """PyTorch Adam's first step from zero moments: m̂ = g, v̂ = g², so θ − lr·g/(|g| + ε)."""
    return {k: p[k] - lr * grad[k] / (np.abs(grad[k]) + eps) for k in p}


def net_grads(net: nn.Sequential, k: int = 0) -> Params:
    """Seed k's gradients in the (out, in) layout."""
    first, last = _linears(net)
    assert first.weight.grad is not None and last.weight.grad is not None
    assert first.bias.grad is not None and last.bias.grad is not None
    return {"W1": _np(first.weight.grad[k]).T, "b1": _np(first.bias.grad[k, 0]),
            "W2": _np(last.weight.grad[k]).T, "b2": _np(last.bias.grad[k, 0])}


def capture_grads(optimizer: torch.optim.Optimizer, net: nn.Sequential, k: int = 0
                  ) -> list[Params]:
    """Seed k's gradients ``optimizer`` is about to apply, one entry per step it takes."""
    seen: list[Params] = []
    optimizer.register_step_pre_hook(lambda *_: seen.append(net_grads(net, k)))
    return seen


def assert_params_close(got: Params, want: Params, atol: float = 1e-6) -> None:
    for k in want:
        np.testing.assert_allclose(got[k], want[k], rtol=0, atol=atol, err_msg=k)


def assert_each_differs(right: np.ndarray, wrong: dict[str, np.ndarray], by: float = 0.05
                        ) -> None:
    """The batch discriminates: every listed mistake changes some target by more than ``by``
    (so a test that checks ``right`` fails on it)."""
    for name, value in wrong.items():
        assert np.max(np.abs(value - right)) > by, f"the batch does not catch: {name}"


class FakeReplay:
    """Serves one hand-built batch; the views come from ``views[delay]`` = (x_t, x_{t+1}).

    The batch is one seed's ((B, ...) arrays, served as a K = 1 batch) unless ``n_seeds``
    is given: then every array carries the leading seed axis already ((K, B, ...)).
    ``calls`` records the keyword arguments of every ``sample`` (and the generator count).
    """

    def __init__(self, views: dict[int, tuple[np.ndarray, np.ndarray]], action: np.ndarray,
                 reward: np.ndarray, discount: np.ndarray, terminated: np.ndarray,
                 n_seeds: int | None = None):
        self.views = views
        self.action, self.reward = action, reward
        self.discount, self.terminated = discount, terminated
        self.n_seeds = n_seeds
        self.calls: list[dict[str, Any]] = []

    def sample(self, batch_size: int, *, delay: int, aux_delay: int | None = None,
               n_step: int = 1, gamma: float = 0.99, rngs: list[np.random.Generator]
               ) -> TransitionBatch:
        self.calls.append({"batch_size": batch_size, "delay": delay, "aux_delay": aux_delay,
                           "n_step": n_step, "gamma": gamma})
        assert len(rngs) == (self.n_seeds or 1)  # one generator per seed

        def k(x: np.ndarray | None) -> np.ndarray | None:
            return x if x is None or self.n_seeds else x[None]

        obs, next_obs = self.views[delay]
        aux_obs, next_aux_obs = (None, None) if aux_delay is None else self.views[aux_delay]
        return TransitionBatch(obs=k(obs), aux_obs=k(aux_obs), action=k(self.action),
                               reward=k(self.reward), next_obs=k(next_obs),
                               next_aux_obs=k(next_aux_obs), discount=k(self.discount),
                               terminated=k(self.terminated))  # type: ignore[arg-type]


def views(in_dim: int, seed: int, batch: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """(x_t, x_{t+1}) for one delay: every entry distinct (float32, as the replay stores)."""
    rng = np.random.default_rng(seed)
    x = np.round(rng.uniform(-2.0, 2.0, (2, batch, in_dim)), 2).astype(np.float32)
    return x[0], x[1]


# The hand-built batch (B = 6): distinct actions, rewards, one terminated row; γ^1 = 0.9
# everywhere (1-step returns, as the DQN family samples them).
ACTION = np.array([0, 2, 1, 1, 0, 2], np.int64)
REWARD = np.array([1.0, -0.5, 2.0, 0.25, -1.5, 0.75], np.float32)
TERMINATED = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0], np.float32)
GAMMA = 0.9
DISCOUNT = np.full(6, GAMMA, np.float32)


def mean_greedy_q(net: nn.Module, obs: np.ndarray) -> float:
    """mean_x max_a Q(x, a) over the rows of ``obs`` (K, B, D), all seeds together."""
    with torch.no_grad():
        return float(net(torch.as_tensor(obs)).max(dim=-1).values.mean())


# Smoke runs on Acrobot (reward −1 every step, γ = 0.99): a larger constant lr so that 1500
# steps move Q well away from its ≈ 0 start. Measured (seeds 0–2): mean max_a Q over replay
# states −8 … −27 for every DQN-family agent; a run whose updates ascend the TD error, or
# whose target flips the bootstrap's sign (fixed point −1/(1 + γ)), stays above −1.
SMOKE_LR: dict[str, Any] = {"lr": 1e-3, "lr_anneal": False}
ACROBOT_Q_FLOOR = -1.0 / (1.0 - 0.99)  # no return of −1 rewards discounted by 0.99 is lower


def filled_replay(steps: int, delay: int = 10) -> TrajectoryReplay:
    """A K = 1 replay of random Acrobot steps."""
    spaces = env_spaces("Acrobot-v1")
    env = make_env("Acrobot-v1", delay=delay)
    replay = TrajectoryReplay(4 * steps, spaces, max_delay=delay)
    rng = np.random.default_rng(0)
    _, info = env.reset(seed=0)
    state = info["state"]
    for _ in range(steps):
        a = int(rng.integers(3))
        _, r, term, trunc, info = env.step(a)
        replay.add(state[None], np.array([a]), np.array([r]), np.array([term]),
                   np.array([trunc]), info["state"][None])
        state = info["state"]
        if term or trunc:
            _, info = env.reset(seed=1)
            state = info["state"]
    return replay
