"""The toy MDPs: the paper's Figure 1 problems and a third one where Δτ matters at the fixed point.

Each toy is a small gymnasium Env (Discrete observations and actions) *and* knows its own exact
model (:meth:`tabular`), so :mod:`adrl.tabular.solver` can compute ground truth for it. All are
constructible with no arguments (``adrl.envs.LOCAL_ENVS`` refers to them); keyword arguments
vary them for tests and experiments.

They are also gymnasium envs by id: importing :mod:`adrl.tabular` registers
``adrl/toy-deterministic-v0``, ``adrl/toy-stochastic-v0`` and ``adrl/toy-tradeoff-v0``, so
``gymnasium.make("adrl/toy-tradeoff-v0", q=0.2)`` builds ``TradeoffToy(q=0.2)`` inside
gymnasium's usual checker wrappers. Without that import, gymnasium's ``module:id`` form imports
it first: ``gymnasium.make("adrl.tabular:adrl/toy-tradeoff-v0")``. No time limit is registered:
each toy ends its own episodes at ``horizon``.

Attributes every toy has:
    gamma: the discount its learners use by default (``Hyperparams.gamma=None``) and the solver
        uses for discounted values.
    horizon: episode length; whether it ends by termination or truncation is per toy.

Terminal states are absorbing with zero reward in the tabular model (the env itself stops), so
the solver needs no special case for them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, SupportsFloat

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from adrl.errors import ConfigError


@dataclass(frozen=True)
class TabularMDP:
    """An exact finite MDP (float64 arrays).

    Attributes:
        P: (S, A, S) transition probabilities P[s, a, s'].
        R: (S, A) expected reward of taking a in s.
        rho: (S,) initial-state distribution.
        gamma: discount.
    """

    P: np.ndarray
    R: np.ndarray
    rho: np.ndarray
    gamma: float

    @property
    def n_states(self) -> int:
        return int(self.P.shape[0])

    @property
    def n_actions(self) -> int:
        return int(self.P.shape[1])


class _Toy(gym.Env[int, int]):
    """Shared plumbing: seeding, the step counter and the time limit."""

    gamma: float
    horizon: int
    truncates: bool  # True: time limit (bootstrapped); False: the episode terminates

    def __init__(self, n_states: int, n_actions: int):
        self.n_states = n_states
        self.n_actions = n_actions
        self.observation_space = spaces.Discrete(n_states)  # type: ignore[assignment]
        self.action_space = spaces.Discrete(n_actions)  # type: ignore[assignment]
        self._t = 0
        self._s = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[int, dict[str, Any]]:
        super().reset(seed=seed)
        self._t = 0
        self._s = self._initial_state()
        return self._s, {}

    def step(self, action: int) -> tuple[int, SupportsFloat, bool, bool, dict[str, Any]]:
        a = int(action)
        if not 0 <= a < self.n_actions:
            raise ValueError(f"action={action} is not in {self.action_space}")
        reward, self._s = self._transition(self._s, a)
        self._t += 1
        at_limit = self._t >= self.horizon
        terminated = at_limit and not self.truncates
        truncated = at_limit and self.truncates
        return self._s, reward, terminated, truncated, {}

    def _initial_state(self) -> int:
        raise NotImplementedError

    def _transition(self, s: int, a: int) -> tuple[float, int]:
        raise NotImplementedError

    def tabular(self) -> TabularMDP:
        """The exact model of this toy (see :class:`TabularMDP`)."""
        raise NotImplementedError

    def max_return(self, gamma: float) -> float:
        """An upper bound of any discounted return (optimistic initial Q of the learners)."""
        r_max = float(np.abs(self.tabular().R).max())
        return r_max / (1.0 - gamma) if gamma < 1.0 else r_max * self.horizon


def _check_horizon(horizon: int) -> None:
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ConfigError(f"horizon={horizon!r} must be an integer >= 1")


def _check_prob(name: str, p: float) -> None:
    if not isinstance(p, (int, float)) or not 0.0 <= p <= 1.0:
        raise ConfigError(f"{name}={p!r} must be in [0, 1]")


class DeterministicToy(_Toy):
    """Paper Fig. 1a: reward 1 only if the last action of the episode is A.

    State = (time step t, last action), encoded as one integer: 0 is the start (t=0, no action
    yet), 1 + 2(t-1) + a is (t, a) for 1 ≤ t ≤ horizon. Actions: 0 = A, 1 = B. The episode
    *terminates* after ``horizon`` steps (time is part of the state, so this is Markov);
    γ = 1 as in the paper. Every Δ-delayed state determines the true state, so the AD fixed
    point equals the optimal delayed value for every Δτ (the paper's Remark).
    """

    truncates = False

    def __init__(self, horizon: int = 100, gamma: float = 1.0):
        _check_horizon(horizon)
        _check_prob("gamma", gamma)
        super().__init__(1 + 2 * horizon, 2)
        self.horizon = horizon
        self.gamma = float(gamma)

    def _initial_state(self) -> int:
        return 0

    def _next(self, s: int, a: int) -> int:
        t = 0 if s == 0 else (s - 1) // 2 + 1
        return 1 + 2 * t + a if t < self.horizon else s  # (t+1, a); terminal states absorb

    def _transition(self, s: int, a: int) -> tuple[float, int]:
        s2 = self._next(s, a)
        final = s2 != s and (s2 - 1) // 2 + 1 == self.horizon
        return (1.0 if final and a == 0 else 0.0), s2

    def max_return(self, gamma: float) -> float:
        return 1.0  # a single reward of 1, at the last step

    def tabular(self) -> TabularMDP:
        n_s = self.n_states
        P = np.zeros((n_s, 2, n_s))
        R = np.zeros((n_s, 2))
        for s in range(n_s):
            for a in range(2):
                r, s2 = self._transition(s, a)
                P[s, a, s2] = 1.0
                R[s, a] = r
        rho = np.zeros(n_s)
        rho[0] = 1.0
        return TabularMDP(P, R, rho, self.gamma)


class StochasticToy(_Toy):
    """Paper Fig. 1c: two states A/B (0/1), two actions A/B (0/1), random initial state.

    In A, action A gives reward 1 and stays in A with probability ``p`` (else moves to B);
    action B gives 0 and stays in A with probability 1-p. B mirrors A. So the next state is
    "opposite of the last action" with probability 1-p, whatever the current state: for every
    Δ ≥ 1 the belief over s_t depends only on a_{t-1}.

    The paper uses γ = 1 and 100-step episodes. Here the episode is *truncated* at ``horizon``
    (time is not part of the state) and learners discount with ``gamma`` = 0.95 by default,
    because an undiscounted bootstrapped target has no fixed point. Since the next belief does
    not depend on the action, the optimal and the AD fixed-point policies are myopic, hence the
    same for every γ; report the undiscounted 100-step return (the paper's quantity) with
    ``solver.start_return``.
    """

    truncates = True

    def __init__(self, p: float = 0.1, horizon: int = 100, gamma: float = 0.95):
        _check_prob("p", p)
        _check_horizon(horizon)
        _check_prob("gamma", gamma)
        super().__init__(2, 2)
        self.p = float(p)
        self.horizon = horizon
        self.gamma = float(gamma)

    def _initial_state(self) -> int:
        return int(self.np_random.integers(2))

    def _transition(self, s: int, a: int) -> tuple[float, int]:
        stay = self.np_random.random() < (self.p if a == s else 1.0 - self.p)
        return (1.0 if a == s else 0.0), (s if stay else 1 - s)

    def tabular(self) -> TabularMDP:
        P = np.zeros((2, 2, 2))
        R = np.zeros((2, 2))
        for s in range(2):
            for a in range(2):
                stay = self.p if a == s else 1.0 - self.p
                P[s, a, s] += stay
                P[s, a, 1 - s] += 1.0 - stay
                R[s, a] = 1.0 if a == s else 0.0
        return TabularMDP(P, R, np.full(2, 0.5), self.gamma)


class TradeoffToy(_Toy):
    """A toy where the choice of Δτ matters even at the fixed point.

    State bit s ∈ {0, 1}, uniform initial state. Four actions, index = b + 2·slow:
    0 = (b=0, fast), 1 = (b=1, fast), 2 = (b=0, slow), 3 = (b=1, slow). Reward
    ``fast_reward`` (1) or ``slow_reward`` (0.8) when b = s, else 0; a fast action flips the
    state with probability ``q`` (0.1), a slow one never does. γ = 0.95; episodes are truncated
    (bootstrapped) at ``horizon`` = 100 steps. With full information fast always wins; under
    delay each pending fast action blurs the belief over s_t, so slow actions pay off.
    """

    truncates = True

    def __init__(self, q: float = 0.1, horizon: int = 100, gamma: float = 0.95,
                 fast_reward: float = 1.0, slow_reward: float = 0.8):
        _check_prob("q", q)
        _check_horizon(horizon)
        _check_prob("gamma", gamma)
        super().__init__(2, 4)
        self.q = float(q)
        self.horizon = horizon
        self.gamma = float(gamma)
        self.fast_reward = float(fast_reward)
        self.slow_reward = float(slow_reward)

    def _initial_state(self) -> int:
        return int(self.np_random.integers(2))

    def _reward(self, s: int, a: int) -> float:
        b, slow = a % 2, a >= 2
        if b != s:
            return 0.0
        return self.slow_reward if slow else self.fast_reward

    def _transition(self, s: int, a: int) -> tuple[float, int]:
        flip = a < 2 and self.np_random.random() < self.q
        return self._reward(s, a), (1 - s if flip else s)

    def tabular(self) -> TabularMDP:
        P = np.zeros((2, 4, 2))
        R = np.zeros((2, 4))
        for s in range(2):
            for a in range(4):
                flip = self.q if a < 2 else 0.0
                P[s, a, 1 - s] = flip
                P[s, a, s] = 1.0 - flip
                R[s, a] = self._reward(s, a)
        return TabularMDP(P, R, np.full(2, 0.5), self.gamma)


TOYS: dict[str, type[_Toy]] = {
    "toy-deterministic": DeterministicToy,
    "toy-stochastic": StochasticToy,
    "toy-tradeoff": TradeoffToy,
}


def make_toy(env_id: str, **kwargs: Any) -> _Toy:
    """The toy of an adrl toy id (``toy-deterministic``, ``toy-stochastic``, ``toy-tradeoff``)."""
    if env_id not in TOYS:
        raise ConfigError(f"env={env_id!r} is not one of the toys {sorted(TOYS)}")
    return TOYS[env_id](**kwargs)


# Gymnasium ids of the toys: adrl's namespace, version 0 (bump it if a toy's dynamics change).
GYM_IDS: dict[str, str] = {toy_id: f"adrl/{toy_id}-v0" for toy_id in TOYS}


def register_toys() -> None:
    """Register every toy with gymnasium under :data:`GYM_IDS` (idempotent).

    An id already present is left alone, so a second call neither re-registers nor makes
    gymnasium warn about overriding an env.
    """
    for toy_id, gym_id in GYM_IDS.items():
        if gym_id not in gym.registry:
            gym.register(gym_id, entry_point=f"{__name__}:{TOYS[toy_id].__name__}")
