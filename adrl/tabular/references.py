"""Exact normalization references of the toy MDPs: the optimal Δ-delayed and the random return.

A toy's report normalizes a score as (Ret − Ret_rand) / (Ret_opt − Ret_rand) with both ends
computed exactly, not measured:

* ``Ret_opt``: the optimal expected undiscounted return of an evaluation episode (the toy's
  ``horizon`` steps from its start distribution) for an agent that sees the state Δ steps late
  (:func:`adrl.tabular.solver.optimal_q` with γ = 1 on the horizon) — the best any delayed
  learner can score, so 1.0 means "solved";
* ``Ret_rand``: the same return under uniformly random actions (delay is irrelevant to it).

Action noise p is part of the model: the executed action is uniform with probability p
(``adrl.envs.ActionNoise``), so P' = (1 − p)·P + p·mean_a P and likewise R.
"""

from __future__ import annotations

import functools
import json

import numpy as np

from adrl.tabular import solver
from adrl.tabular.toys import TabularMDP


def noisy(mdp: TabularMDP, p: float) -> TabularMDP:
    """The model an agent faces when each executed action is uniform with probability p."""
    P = (1.0 - p) * mdp.P + p * mdp.P.mean(axis=1, keepdims=True)
    R = (1.0 - p) * mdp.R + p * mdp.R.mean(axis=1, keepdims=True)
    return TabularMDP(P, R, mdp.rho, mdp.gamma)


def random_return(mdp: TabularMDP, horizon: int) -> float:
    """Expected undiscounted ``horizon``-step return of uniformly random actions."""
    v = np.zeros(mdp.n_states)
    for _ in range(horizon):
        v = (mdp.R + mdp.P @ v).mean(axis=1)  # (S, A) → (S,)
    return float(mdp.rho @ v)


def optimal_return(mdp: TabularMDP, delay: int, horizon: int) -> float:
    """Optimal expected undiscounted ``horizon``-step return with observation delay Δ."""
    q = solver.optimal_q(mdp, delay, gamma=1.0, horizon=horizon)
    return solver.start_value(mdp, [qk.max(axis=-1) for qk in q])


@functools.lru_cache(maxsize=64)
def _cached(env_id: str, delay: int, noise: float, kwargs_json: str) -> tuple[float, float]:
    from adrl.envs.make import LOCAL_ENVS, _gym_make

    if env_id not in LOCAL_ENVS:
        raise KeyError(env_id)
    toy = _gym_make(env_id, **json.loads(kwargs_json))
    horizon = int(toy.horizon)  # type: ignore[attr-defined]
    mdp = noisy(toy.tabular(), noise) if noise else toy.tabular()  # type: ignore[attr-defined]
    return random_return(mdp, horizon), optimal_return(mdp, delay, horizon)


def toy_references(env_id: str, delay: int, noise: float = 0.0,
                   env_kwargs: dict | None = None) -> tuple[float, float]:
    """(Ret_rand, Ret_opt) of a toy at delay Δ and action noise p (cached).

    Raises:
        KeyError: ``env_id`` is not one of adrl's toys.
    """
    return _cached(env_id, int(delay), float(noise), json.dumps(env_kwargs or {}, sort_keys=True))
