"""adrl.agents.nets: seeded initialisation is the same built one by one or all at once.

The sweep's trainable builds a candidate's seeds as threads of one process, all sharing torch's
global generator; an unguarded ``manual_seed`` + build let two trials interleave their draws
(measured: a sweep's Δτ=0 reference reproduced its 10k-step evaluation and then diverged from
the same seeds' earlier run).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable, Iterator

import pytest
import torch

from adrl.algos import ALGOS
from adrl.config import TrialConfig
from adrl.envs import env_spaces


@pytest.fixture
def tiny_switch_interval() -> Iterator[None]:
    # Switch threads every microsecond so that constructions really interleave.
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    yield
    sys.setswitchinterval(old)


def _weights(agent: object) -> torch.Tensor:
    """All initial weights of an agent's networks (DQN agents hold theirs in a QNet)."""
    modules = [getattr(v, "net", v) for v in vars(agent).values()]
    return torch.cat([p.detach().flatten() for m in modules if isinstance(m, torch.nn.Module)
                      for p in m.parameters()])


def _builder(algo: str, env: str, seed: int) -> Callable[[], object]:
    aux = 1 if ALGOS[algo].uses_aux_delay else None
    config = TrialConfig(algo=algo, env=env, delay=3, aux_delay=aux, seed=seed,
                         total_steps=100_000, hparams={"hidden": (64, 64)})
    spaces = env_spaces(env)
    return lambda: ALGOS[algo].load().build(config, spaces)


def _build_at_once(algo: str, env: str, seed: int, start: threading.Barrier,
                   got: dict[int, torch.Tensor]) -> None:
    make = _builder(algo, env, seed)
    start.wait()  # every thread builds at the same moment
    got[seed] = _weights(make())


@pytest.mark.parametrize(("algo", "env"), [("ad-dqn", "Acrobot-v1"), ("a-dqn", "Acrobot-v1"),
                                           ("ad-sac", "Pendulum-v1"), ("bpql", "Pendulum-v1")])
def test_agents_built_in_threads_get_their_seeds_weights(algo, env, tiny_switch_interval):
    seeds = range(4)
    expected = [_weights(_builder(algo, env, s)()) for s in seeds]
    global_state = torch.random.get_rng_state()
    for _ in range(3):
        got: dict[int, torch.Tensor] = {}
        start = threading.Barrier(len(seeds))
        threads = [threading.Thread(target=_build_at_once, args=(algo, env, s, start, got))
                   for s in seeds]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        for s in seeds:
            assert torch.equal(got[s], expected[s]), f"seed {s} got another seed's draws"
    # Building never moves the global generator.
    assert torch.equal(torch.random.get_rng_state(), global_state)
