"""adrl.agents.nets: seed-stacked layers, and a seed's initial weights are its own in any block.

A block of K seeds trains K networks stacked on a leading seed axis (``StackedLinear``). Each
seed draws its initial weights from its own generator (``init_generators``), never from torch's
global one, so seed s starts from the same weights alone or in a block, and building an agent
leaves the global generator where it was.
"""

from __future__ import annotations

import math

import pytest
import torch

from adrl.agents.nets import StackedLinear, init_generators, mlp
from adrl.algos import ALGOS, AlgoSpec
from adrl.config import TrialConfig
from adrl.envs import env_spaces
from tests import registry_cases as rc

# Families without torch networks, by name and reason; every other registered algorithm is
# checked (a new entry of a torch family is, the moment it is registered).
NO_NETWORKS = {"tabular": "Q-tables (adrl.tabular), no torch", "reference": "no learning"}


def _has_networks(spec: AlgoSpec) -> bool:
    return spec.family not in NO_NETWORKS


TORCH_ALGOS = rc.algos(_has_networks)
ENV = {"discrete": "Acrobot-v1", "continuous": "Pendulum-v1"}


def _env(algo: str) -> str:
    return ENV[sorted(ALGOS[algo].actions)[0]]


def _stacked_params(agent: object) -> list[torch.Tensor]:
    """Every parameter of an agent's networks, in build order (DQN agents hold theirs in a
    QNet's ``net``); each has the leading seed axis K."""
    modules = [getattr(v, "net", v) for v in vars(agent).values()]
    return [p.detach() for m in modules if isinstance(m, torch.nn.Module)
            for p in m.parameters()]


def _build(algo: str, env: str, seeds: tuple[int, ...]) -> object:
    module = ALGOS[algo].load()
    # Every torch agent serves a block (a skip here would hide a registered one from the check).
    assert ALGOS[algo].batched, f"{algo} builds torch networks but is not batched"
    aux = 1 if ALGOS[algo].uses_aux_delay else None
    config = TrialConfig(algo=algo, env=env, delay=3, aux_delay=aux, seed=seeds[0],
                         total_steps=100_000, hparams={"hidden": (64, 64)})
    return module.build(config, env_spaces(env), seeds, None)


def test_every_torch_algorithm_of_the_registry_is_checked():
    assert rc.uncovered(TORCH_ALGOS, _has_networks) == []
    assert {"ad-dqn", "a-ddqn", "ad-sac", "dida"} <= set(TORCH_ALGOS)
    assert not {"ad-ql", "a-ql", "random"} & set(TORCH_ALGOS)
    # A broken copy: a hand list that lost an algorithm is reported, by name ...
    assert rc.uncovered([a for a in TORCH_ALGOS if a != "a-ddqn"], _has_networks) == ["a-ddqn"]
    # ... and a newly registered torch algorithm joins the parameters without an edit here.
    new = AlgoSpec("new-dqn", "adrl.agents.a_dqn", frozenset({"discrete"}), "dqn")
    assert "new-dqn" in rc.algos(_has_networks, registry={**ALGOS, "new-dqn": new})


@pytest.mark.parametrize("algo", TORCH_ALGOS)
def test_a_seeds_initial_weights_in_a_block_are_its_weights_alone(algo):
    env = _env(algo)
    global_state = torch.random.get_rng_state()
    block = _stacked_params(_build(algo, env, (5, 6, 7)))
    # The leading axis is the seeds', or M stacked members of K seeds each (SAC's twin
    # critics: member j of seed k at j·K + k).
    assert block and all(p.shape[0] % 3 == 0 for p in block)
    assert torch.equal(torch.random.get_rng_state(), global_state)  # building never moves it
    for k, seed in enumerate((5, 6, 7)):
        torch.manual_seed(1000 + k)  # ... nor reads it: any global state, the same weights
        before = torch.random.get_rng_state()
        alone = _stacked_params(_build(algo, env, (seed,)))
        assert torch.equal(torch.random.get_rng_state(), before)
        assert len(alone) == len(block)
        for p_block, p_alone in zip(block, alone, strict=True):
            assert p_block.shape[0] == 3 * p_alone.shape[0]
            mine = p_block.reshape(p_alone.shape[0], 3, *p_block.shape[1:])[:, k]
            assert torch.equal(mine, p_alone), f"seed {seed} got other weights"
    # The seeds' networks differ (each from its own generator).
    assert not torch.equal(block[0][0], block[0][1])
    torch.random.set_rng_state(global_state)


def test_stacked_linear_is_k_independent_affine_maps():
    k, b, d_in, d_out = 3, 5, 4, 2
    layer = StackedLinear(d_in, d_out, init_generators([10, 11, 12], tag=1))
    assert layer.weight.shape == (k, d_in, d_out) and layer.bias.shape == (k, 1, d_out)
    x = torch.randn(k, b, d_in, generator=torch.Generator().manual_seed(0))
    y = layer(x)
    assert y.shape == (k, b, d_out)
    for i in range(k):  # by hand, seed by seed
        torch.testing.assert_close(y[i], x[i] @ layer.weight[i] + layer.bias[i, 0])
    # Gradients do not mix seeds: a loss on seed 0 alone gives seed 1 (and 2) zero gradient.
    y[0].square().sum().backward()
    assert layer.weight.grad is not None and layer.bias.grad is not None
    assert layer.weight.grad[0].abs().sum() > 0 and layer.bias.grad[0].abs().sum() > 0
    assert torch.count_nonzero(layer.weight.grad[1:]) == 0
    assert torch.count_nonzero(layer.bias.grad[1:]) == 0
    # nn.Linear's default initialisation: U(−1/√in, 1/√in), weights and biases.
    wide = StackedLinear(64, 8, init_generators([1, 2], tag=3))
    bound = 1.0 / math.sqrt(64)
    for p in (wide.weight, wide.bias):
        assert p.abs().max() <= bound and p.abs().max() > 0.9 * bound
    # A seed's layer is the same alone: seed 2's map in the block [1, 2] is its map alone.
    alone = StackedLinear(64, 8, init_generators([2], tag=3))
    assert torch.equal(alone.weight[0], wide.weight[1]) and torch.equal(alone.bias[0],
                                                                        wide.bias[1])


def test_mlp_stacks_the_seeds_layers():
    gens = init_generators([0, 1], tag=7)
    net = mlp(3, (8, 8), 2, gens)
    x = torch.randn(2, 4, 3, generator=torch.Generator().manual_seed(1))
    y = net(x)
    assert y.shape == (2, 4, 2)
    solo = mlp(3, (8, 8), 2, init_generators([1], tag=7))
    torch.testing.assert_close(solo(x[1:]), y[1:])  # seed 1 alone computes the same
