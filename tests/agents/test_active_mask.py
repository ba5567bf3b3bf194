"""The agent protocol's ``active`` mask, once for every algorithm of the registry.

At evaluation a seed whose episode has ended waits while its block mates finish
(``Trial._episodes``): it is marked inactive, and an inactive seed draws nothing from its
generators. So, for a block of seeds (0, 1) where seed 1 is inactive for some steps:

- seed 0 acts exactly as in the block where both are active, step for step;
- seed 1's generators are where they were before the inactive steps, and once active again
  it continues with exactly the actions it takes in the all-active block.

Agents that draw at evaluation (the random agent, the tabular learners' tie-breaks, every
SAC-family agent with ``eval_sample``) are checked to draw there, so the test bites; the ones
that act deterministically at evaluation are named with their reason.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
import torch

from adrl.algos import ALGOS, AlgoSpec
from adrl.config import TrialConfig
from adrl.trial import Trial
from tests import registry_cases as rc

ALL = rc.algos(lambda spec: True)
# Acting deterministically at evaluation: nothing to draw, so nothing for a mask to hold back.
NO_EVAL_DRAWS = {
    "dida": "π_D is a deterministic network (no eval_sample noise)",
    **{a: "greedy Q: argmax, no ε at evaluation" for a in rc.algos(
        lambda s: s.family == "dqn")},
}
# Seed 1 is inactive at these steps: first on its episode's first observation (VDPO draws a
# uniform action there), later mid-episode.
STEPS, QUIET = 9, (0, 1, 4, 5, 6)


def _config(spec: AlgoSpec) -> TrialConfig:
    aux = 0 if spec.uses_aux_delay else None
    if spec.tabular:
        return TrialConfig(algo=spec.name, env="toy-tradeoff", delay=5,
                           aux_delay=3 if aux is not None else None, seed=0, total_steps=100)
    if "continuous" in spec.actions and spec.family != "reference":
        hp: dict[str, Any] = {"hidden": (8, 8), "batch_size": 4, "learning_starts": 5}
        if spec.name == "vdpo":
            hp.update(embedding_dim=8, n_layers=1, kl_freq=10)
        return TrialConfig(algo=spec.name, env="Pendulum-v1", delay=2, aux_delay=aux, seed=0,
                           total_steps=1000, eval_sample=True, hparams=hp)
    return TrialConfig(algo=spec.name, env="CartPole-v1", delay=2, aux_delay=aux, seed=0,
                       total_steps=1000, hparams={} if spec.family == "reference" else
                       {"hidden": (8,), "learning_starts": 5})


def _observations(trial: Trial) -> list[list[np.ndarray]]:
    """Per seed, STEPS evaluation-env observations under uniform random actions."""
    rng = np.random.default_rng(7)
    out = []
    for k, env in enumerate(trial.eval_envs):
        x, _ = env.reset(seed=100 + k)
        seq = [x]
        while len(seq) < STEPS:
            x, _, term, trunc, _ = env.step(_random_action(trial, rng))
            seq.append(x if not (term or trunc) else env.reset(seed=200 + len(seq))[0])
        out.append(seq)
    return out


def _random_action(trial: Trial, rng: np.random.Generator) -> Any:
    sp = trial.spaces
    if sp.discrete:
        return int(rng.integers(sp.n_actions))
    return rng.uniform(sp.action_low, sp.action_high).astype(np.float32)


def _streams(agent: object, k: int, n: int, seen: set[int] | None = None
             ) -> Iterator[np.random.Generator | torch.Generator]:
    """Seed k's generators in a block of n: item k of every per-seed list of generators or
    sub-agents, through every sub-agent the agent holds (an expert, a reference). A generator
    the block shares (a coin) is no seed's."""
    seen = set() if seen is None else seen
    if id(agent) in seen or not hasattr(agent, "__dict__"):
        return
    seen.add(id(agent))
    for value in vars(agent).values():
        if isinstance(value, (list, tuple)) and len(value) == n:
            item = value[k]
            if isinstance(item, (np.random.Generator, torch.Generator)):
                yield item
            elif hasattr(item, "act"):
                yield from _all_streams(item)
        elif hasattr(value, "act") and hasattr(value, "update"):
            yield from _streams(value, k, n, seen)


def _all_streams(agent: object) -> Iterator[np.random.Generator | torch.Generator]:
    for value in vars(agent).values():
        if isinstance(value, (np.random.Generator, torch.Generator)):
            yield value


def _state(streams: list[Any]) -> list[Any]:
    out = []
    for g in streams:
        out.append(repr(g.bit_generator.state) if isinstance(g, np.random.Generator)
                   else g.get_state().clone())
    return out


def _same_state(a: list[Any], b: list[Any]) -> bool:
    return len(a) == len(b) and all(torch.equal(x, y) if isinstance(x, torch.Tensor) else x == y
                                    for x, y in zip(a, b, strict=True))


def _run(config: TrialConfig, obs: list[list[np.ndarray]], quiet: tuple[int, ...]
         ) -> tuple[list[np.ndarray], list[np.ndarray], list[list[Any]]]:
    """Act at evaluation for STEPS steps, seed 1 inactive at ``quiet``: seed 0's actions,
    seed 1's actions on its active steps (it reads its next observation only then), and
    seed 1's generator states before every step."""
    trial = Trial(config, seeds=(0, 1))
    try:
        streams = list(_streams(trial.agent, 1, 2))
        a0, a1, states, i1 = [], [], [], 0
        for t in range(STEPS):
            on = t not in quiet
            states.append(_state(streams))
            x = np.stack([obs[0][t], obs[1][i1]])
            actions = trial.agent.act(x, None, explore=False, active=np.array([True, on]))
            a0.append(np.asarray(actions[0]).copy())
            if on:
                a1.append(np.asarray(actions[1]).copy())
                i1 += 1
        states.append(_state(streams))
        return a0, a1, states
    finally:
        trial.close()


def test_every_algorithm_is_checked():
    assert rc.uncovered(ALL, lambda spec: True) == []
    assert set(NO_EVAL_DRAWS) <= set(ALGOS)


@pytest.mark.parametrize("algo", ALL)
def test_an_inactive_seed_draws_nothing_and_its_block_mate_acts_as_if_all_were_active(algo):
    config = _config(ALGOS[algo])
    probe = Trial(config, seeds=(0, 1))
    obs = _observations(probe)
    probe.close()
    all_a0, all_a1, all_states = _run(config, obs, ())
    a0, a1, states = _run(config, obs, QUIET)
    for t, (got, want) in enumerate(zip(a0, all_a0, strict=True)):
        np.testing.assert_array_equal(got, want, err_msg=f"seed 0, step {t}")
    assert len(a1) == STEPS - len(QUIET)
    for t, (got, want) in enumerate(zip(a1, all_a1, strict=False)):
        np.testing.assert_array_equal(got, want, err_msg=f"seed 1, its active step {t}")
    # Seed 1's generators did not move while it was inactive ...
    for t in QUIET:
        assert _same_state(states[t], states[t + 1]), f"seed 1 drew at inactive step {t}"
    # ... where, active, they do move (unless the algorithm never draws at evaluation).
    moved = any(not _same_state(all_states[t], all_states[t + 1]) for t in QUIET)
    assert moved == (algo not in NO_EVAL_DRAWS), (algo, moved)
