"""Exact dynamic programming over augmented states: optimal delayed values and AD fixed points.

Augmented states, as adrl's :class:`~adrl.envs.ObservationDelay` produces them. A Δ-delayed
state is x = (s, h): the state slot s and a history h of pending actions, oldest first. At
episode time t < Δ the padding rule holds s_0 in the state slot and zeros ("null", no action)
in the first Δ-t action slots. So the states split into *levels* k = number of null slots:

    level 0      (s, a_{t-Δ}, ..., a_{t-1})      t ≥ Δ     the CDMDP's S × A^Δ states
    level k > 0  (s_0, null^k, a_0, ..., a_{t-1})  t = Δ-k   only at the start of an episode

A function over Δ-delayed states is stored as a list ``f[k]`` (k = 0..Δ) of arrays shaped
(S, n^(Δ-k)) or (S, n^(Δ-k), n) with a trailing action axis; h is the base-n number of its
actions, oldest most significant. The episode starts in level Δ: (s_0, empty history).

Dynamics (a is the action taken):
    level 0:  (s, h) → (s', h[1:] + a) with s' ~ P(·|s, h[0])      (the oldest pending action
              takes effect)
    level k:  (s, h) → (s, h + a) at level k-1                     (s_0 stays in the slot)
Reward of (x, a): E_{s_t ~ b(·|x)} R(s_t, a), where b runs the pending actions forward from s.

Definitions (the docs, ``docs/tabular.md``, state them with the figures they give):
    Q*_Δ       the optimal Q of the Δ-delayed MDP (value iteration).
    G_Δτ(x, a) = E_{x^τ ~ b_Δ(·|x)} Q*_Δτ(x^τ, a): the auxiliary optimum mapped onto x, where
               x^τ is x's own Δτ-view (run the first Δ-Δτ pending actions forward).
    "paper"    the policy greedy w.r.t. G_Δτ (the fixed point the paper's Theorem on AD-VI
               names: Q_≈ = E_b Q^τ_*).
    "operator" the policy greedy w.r.t. the actual fixed point of the AD-VI operator
               T Q(x,a) = R_Δ(x,a) + γ E_{x'} G_Δτ(x', argmax_a' Q(x', a')), found by iterating T
               from Q = 0 until the greedy policy and Q stop changing. This is what tabular
               AD-QL's update estimates. It equals "paper" in deterministic MDPs, not in general.
Values of a policy are computed in the Δ-delayed MDP. ``uniform_value`` averages over the
level-0 states with equal weight; ``start_value`` weighs level Δ by ρ (the true episode start).

Discounted values assume the infinite-horizon task (a time limit bootstraps, as the learners'
targets do); ``horizon=H`` instead gives the H-step return (time-dependent optimum, or a
stationary policy's H-step value), e.g. the undiscounted 100-step return of an evaluation.

Everything is vectorised numpy; transitions are stored as the K most likely successors of each
(s, a) (K = the largest support of P), so deterministic toys cost S·n^(Δ+1) per sweep.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from adrl.tabular.toys import TabularMDP

Levels = list[np.ndarray]  # f[k] for k = 0..Δ, see the module docstring
AD_KINDS = ("paper", "operator")


@dataclass(frozen=True)
class _Successors:
    """Sparse P: succ[s, a, j] with probability prob[s, a, j], j < K (zero-padded)."""

    succ: np.ndarray  # (S, n, K) int
    prob: np.ndarray  # (S, n, K) float


def _successors(mdp: TabularMDP) -> _Successors:
    k = max(int((mdp.P > 0).sum(axis=2).max()), 1)
    order = np.argsort(-mdp.P, axis=2, kind="stable")[:, :, :k]
    return _Successors(order, np.take_along_axis(mdp.P, order, axis=2))


def _pull(f: np.ndarray, sp: _Successors) -> np.ndarray:
    """Run one more pending action forward: delay-d function → delay-(d+1) function.

    Args:
        f: (S, n^d, ...) values of delay-d level-0 states.

    Returns:
        (S, n^(d+1), ...): g(s, a·n^d + h) = Σ_s' P(s'|s, a) f(s', h).
    """
    picked = f[sp.succ]  # (S, n, K, n^d, ...)
    g = np.einsum("sak,sak...->sa...", sp.prob, picked)
    return g.reshape((f.shape[0], -1, *f.shape[2:]))


def _rewards(mdp: TabularMDP, sp: _Successors, delay: int) -> Levels:
    """R_Δ per level: level k (history length Δ-k) gets the delay-(Δ-k) expected reward."""
    by_len = [mdp.R[:, None, :]]  # (S, 1, n): history length 0
    for _ in range(delay):
        by_len.append(_pull(by_len[-1], sp))
    return [by_len[delay - k] for k in range(delay + 1)]


def _next_values(v: Levels, sp: _Successors, n: int) -> Levels:
    """E[V(x') | x, a] per level, each (S, n^(Δ-k), n)."""
    delay = len(v) - 1
    n_s = v[0].shape[0]
    out: Levels = []
    # Level 0: x' = (s', h[1:] + a) with s' ~ P(·|s, h[0]).
    if delay == 0:
        out.append(np.einsum("sak,sak->sa", sp.prob, v[0][sp.succ, 0])[:, None, :])
    else:
        v3 = v[0].reshape(n_s, n ** (delay - 1), n)  # [s', h[1:], a]
        out.append(_pull(v3, sp).reshape(n_s, n**delay, n))
    # Level k > 0: x' = (s, h + a) at level k-1, deterministic.
    for k in range(1, delay + 1):
        out.append(v[k - 1].reshape(n_s, n ** (delay - k), n))
    return out


def _backup(r: Levels, v: Levels, gamma: float, sp: _Successors, n: int) -> Levels:
    nxt = _next_values(v, sp, n)
    return [rk + gamma * nk for rk, nk in zip(r, nxt, strict=True)]


def _select(q: Levels, policy: Levels) -> Levels:
    return [np.take_along_axis(qk, pk[..., None], axis=-1)[..., 0] for qk, pk in zip(
        q, policy, strict=True)]


def _zeros(n_s: int, n: int, delay: int) -> Levels:
    return [np.zeros((n_s, n ** (delay - k))) for k in range(delay + 1)]


def _gamma(mdp: TabularMDP, gamma: float | None) -> float:
    return mdp.gamma if gamma is None else float(gamma)


def _iterate(step: Callable[[Levels], Levels], v: Levels, *, horizon: int | None,
             tol: float, max_iter: int) -> Levels:
    """H steps of ``step`` (finite horizon), or until the values change by less than ``tol``."""
    if horizon is not None:
        for _ in range(horizon):
            v = step(v)
        return v
    for _ in range(max_iter):
        new = step(v)
        change = max(float(np.abs(a - b).max()) for a, b in zip(new, v, strict=True))
        v = new
        if change <= tol:
            return v
    raise RuntimeError(f"value iteration did not converge in {max_iter} sweeps (γ=1 with a "
                       "policy that never terminates?)")


def optimal_q(mdp: TabularMDP, delay: int, *, gamma: float | None = None,
              horizon: int | None = None, tol: float = 1e-10, max_iter: int = 100_000
              ) -> Levels:
    """Q*_Δ of the Δ-delayed MDP by value iteration.

    Args:
        mdp: the undelayed model.
        delay: Δ ≥ 0.
        gamma: discount (default: the model's).
        horizon: None for the discounted infinite-horizon task; H for the optimal H-step Q
            (the first action of an H-step episode).
        tol: sup-norm stopping threshold of the value change (infinite horizon).

    Returns:
        Levels of (S, n^(Δ-k), n) arrays.
    """
    g = _gamma(mdp, gamma)
    sp, n = _successors(mdp), mdp.n_actions
    r = _rewards(mdp, sp, delay)

    def step(v: Levels) -> Levels:
        return [qk.max(axis=-1) for qk in _backup(r, v, g, sp, n)]

    h = None if horizon is None else horizon - 1
    v = _iterate(step, _zeros(mdp.n_states, n, delay), horizon=h, tol=tol, max_iter=max_iter)
    return _backup(r, v, g, sp, n)


def policy_q(mdp: TabularMDP, delay: int, policy: Levels, *, gamma: float | None = None,
             horizon: int | None = None, tol: float = 1e-10, max_iter: int = 100_000
             ) -> Levels:
    """Q^π of a stationary deterministic policy in the Δ-delayed MDP.

    Args:
        policy: levels of int arrays (S, n^(Δ-k)), the action taken in each augmented state.
        horizon: None (discounted, infinite horizon) or H: the H-step value, first action free.

    Returns:
        Levels of (S, n^(Δ-k), n) arrays.
    """
    g = _gamma(mdp, gamma)
    sp, n = _successors(mdp), mdp.n_actions
    r = _rewards(mdp, sp, delay)

    def step(v: Levels) -> Levels:
        return _select(_backup(r, v, g, sp, n), policy)

    h = None if horizon is None else horizon - 1
    v = _iterate(step, _zeros(mdp.n_states, n, delay), horizon=h, tol=tol, max_iter=max_iter)
    return _backup(r, v, g, sp, n)


def policy_value(mdp: TabularMDP, delay: int, policy: Levels, **kwargs: float | int | None
                 ) -> Levels:
    """V^π per level (S, n^(Δ-k)); keyword arguments as :func:`policy_q`."""
    return _select(policy_q(mdp, delay, policy, **kwargs), policy)  # type: ignore[arg-type]


def greedy(q: Levels) -> Levels:
    """The greedy policy of a Q (first maximum on ties)."""
    return [qk.argmax(axis=-1) for qk in q]


def aux_expectation(mdp: TabularMDP, delay: int, q_aux: Levels) -> Levels:
    """G(x, a) = E_{x^τ ~ b_Δ(·|x)} Q^τ(x^τ, a) for every Δ-delayed state x.

    Args:
        q_aux: levels of a Δτ-delayed Q (Δτ = len(q_aux) - 1 ≤ Δ), arrays (S, n^(Δτ-j), n).

    Returns:
        Levels of the Δ-delayed space, (S, n^(Δ-k), n). Level k has Δ-k real pending actions:
        if that is ≥ Δτ the Δτ-view is a level-0 aux state reached by running the first
        Δ-k-Δτ actions forward; otherwise it is the aux level Δτ-(Δ-k) with the same (s, h).
    """
    aux = len(q_aux) - 1
    if aux > delay:
        raise ValueError(f"aux_delay={aux} must be <= delay={delay}")
    sp = _successors(mdp)
    pulled = [q_aux[0]]  # pulled[m]: Q^τ seen from a history m actions longer
    for _ in range(delay - aux):
        pulled.append(_pull(pulled[-1], sp))
    out: Levels = []
    for k in range(delay + 1):
        length = delay - k
        out.append(pulled[length - aux] if length >= aux else q_aux[aux - length])
    return out


def ad_policy(mdp: TabularMDP, delay: int, aux_delay: int, *, kind: str = "paper",
              gamma: float | None = None, max_iter: int = 10_000) -> Levels:
    """The Δ-policy at the AD fixed point for auxiliary delay Δτ (module docstring).

    Args:
        kind: "paper" (greedy w.r.t. E_b Q*_Δτ) or "operator" (greedy w.r.t. the fixed point
            of the AD-VI operator, what AD-QL's update estimates).

    Returns:
        Levels of int arrays (S, n^(Δ-k)).
    """
    if kind not in AD_KINDS:
        raise ValueError(f"kind={kind!r} must be one of {list(AD_KINDS)}")
    if not 0 <= aux_delay <= delay:
        raise ValueError(f"aux_delay={aux_delay} must be in [0, delay={delay}]")
    g = _gamma(mdp, gamma)
    big_g = aux_expectation(mdp, delay, optimal_q(mdp, aux_delay, gamma=g))
    if kind == "paper":
        return greedy(big_g)
    return greedy(ad_operator_fixed_point(mdp, delay, big_g, gamma=g, max_iter=max_iter))


def ad_operator_fixed_point(mdp: TabularMDP, delay: int, big_g: Levels, *,
                            gamma: float | None = None, q0: Levels | None = None,
                            tol: float = 1e-10, max_iter: int = 10_000) -> Levels:
    """Iterate T Q = R_Δ + γ E_{x'}[G(x', argmax Q(x', ·))] to its fixed point.

    T depends on Q only through its greedy policy, so once that stops changing the next
    sweep is exact; ``tol`` guards against ties flipping.

    Args:
        big_g: :func:`aux_expectation` of Q*_Δτ.
        q0: the starting Q (default zeros).
    """
    g = _gamma(mdp, gamma)
    sp, n = _successors(mdp), mdp.n_actions
    r = _rewards(mdp, sp, delay)
    q = q0 if q0 is not None else [np.zeros_like(rk) for rk in r]
    for _ in range(max_iter):
        new = _backup(r, _select(big_g, greedy(q)), g, sp, n)
        change = max(float(np.abs(a - b).max()) for a, b in zip(new, q, strict=True))
        q = new
        if change <= tol:
            return q
    raise RuntimeError(f"the AD-VI operator did not reach a fixed point in {max_iter} sweeps")


def uniform_value(v: Levels) -> float:
    """Mean of V over the S × A^Δ level-0 augmented states (equal weight)."""
    return float(v[0].mean())


def start_value(mdp: TabularMDP, v: Levels) -> float:
    """E_{s_0 ~ ρ} V(x_0), x_0 = (s_0, null^Δ): the expected return of an episode."""
    return float(mdp.rho @ v[-1][:, 0])


# ------------------------------------------------------------------------- env encodings
def level_views(n_states: int, n_actions: int, delay: int, k: int) -> np.ndarray:
    """The float32 observations of all level-k states, as ObservationDelay encodes them.

    Returns:
        (S, n^(Δ-k), S + Δ·n): one-hot state slot, then Δ action slots (k zero slots first).
    """
    length = delay - k
    n_h = n_actions**length
    out = np.zeros((n_states, n_h, n_states + delay * n_actions), np.float32)
    out[np.arange(n_states), :, np.arange(n_states)] = 1.0
    h = np.arange(n_h)
    for i in range(length):  # i-th real pending action, oldest first
        digit = (h // n_actions ** (length - 1 - i)) % n_actions
        slot = k + i
        out[:, h, n_states + slot * n_actions + digit] = 1.0
    return out


def policy_from_lookup(mdp: TabularMDP, delay: int,
                       lookup: Callable[[np.ndarray], int | None], default: int = 0) -> Levels:
    """A policy table from a function of the env's observation (e.g. a learner's greedy action).

    Args:
        lookup: x (S + Δ·n,) float32 → action, or None where it has no opinion.
        default: the action used where ``lookup`` returns None.
    """
    out: Levels = []
    for k in range(delay + 1):
        views = level_views(mdp.n_states, mdp.n_actions, delay, k)
        flat = views.reshape(-1, views.shape[-1])
        acts = np.array([default if (a := lookup(x)) is None else a for x in flat], np.int64)
        out.append(acts.reshape(views.shape[:2]))
    return out
