"""Small shared torch pieces: seed-stacked layers and MLPs, target updates, numpy → tensor.

A block of K seeds trains K independent networks of one shape at once. Their weights are
*stacked* on a leading seed axis and every layer is one batched matmul: (K, B, in) → (K, B, out).
Nothing in a layer mixes seeds, and losses are summed over seeds, so seed k's gradient is its
own loss's gradient; Adam is element-wise, so one optimiser step over the stacked tensors is K
exact per-seed steps. A single-seed trial is the block K = 1. This is the only place that knows
about stacking: the agents' update math just carries the leading K axis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn


def net_seed(seed: int, tag: int) -> int:
    """A 32-bit torch seed for one network (set) of a trial, independent per ``tag``."""
    return int(np.random.SeedSequence([seed, tag]).generate_state(1)[0])


def init_generators(seeds: Sequence[int], tag: int) -> list[torch.Generator]:
    """One torch generator per seed for drawing initial weights (seed k's from (seed_k, tag)).

    A seed's initial weights therefore depend on its seed, the tag and the order in which the
    agent builds its layers — never on which other seeds share its block.
    """
    out = []
    for seed in seeds:
        g = torch.Generator()
        g.manual_seed(net_seed(seed, tag))
        out.append(g)
    return out


class StackedLinear(nn.Module):
    """K independent affine maps, one per seed: x (K, B, in) → x_k·W_k + b_k, (K, B, out).

    Attributes:
        weight: (K, in, out).
        bias: (K, 1, out).

    Args:
        in_dim, out_dim: sizes of one seed's map.
        generators: K generators; seed k's weights are drawn from ``generators[k]`` with
            ``nn.Linear``'s default initialisation, U(−1/√in, 1/√in) for weights and biases.
    """

    def __init__(self, in_dim: int, out_dim: int, generators: Sequence[torch.Generator]):
        super().__init__()
        k, bound = len(generators), 1.0 / math.sqrt(in_dim)
        weight, bias = torch.empty(k, in_dim, out_dim), torch.empty(k, 1, out_dim)
        for i, g in enumerate(generators):
            weight[i].uniform_(-bound, bound, generator=g)
            bias[i].uniform_(-bound, bound, generator=g)
        self.weight = nn.Parameter(weight)
        self.bias = nn.Parameter(bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int,
        generators: Sequence[torch.Generator]) -> nn.Sequential:
    """Linear-ReLU stack of K seeds: (K, B, in_dim) → (K, B, out_dim); no output activation."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [StackedLinear(last, width, generators), nn.ReLU()]
        last = width
    layers.append(StackedLinear(last, out_dim, generators))
    return nn.Sequential(*layers)


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging θ̂ ← (1-τ)·θ̂ + τ·θ, in place."""
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.lerp_(s, tau)


def as_tensor(x: np.ndarray, dtype: torch.dtype = torch.float32,
              device: torch.device | str | None = None) -> torch.Tensor:
    """numpy → torch (zero-copy on the CPU where the dtype already matches)."""
    return torch.as_tensor(x, dtype=dtype, device=device)


def resolve_device(name: str) -> torch.device:
    """``auto`` (CUDA when available, else CPU), ``cpu`` or ``cuda[:i]``.

    Raises:
        ValueError: CUDA was asked for but is not available (or the index does not exist).
    """
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    try:
        device = torch.device(name)
    except RuntimeError:  # not a device string torch knows
        raise ValueError(f"device={name!r} must be auto, cpu or cuda[:i]") from None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device={name!r}: CUDA is not available on this machine")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(f"device={name!r}: only {torch.cuda.device_count()} CUDA devices")
    elif device.type != "cpu":
        raise ValueError(f"device={name!r} must be auto, cpu or cuda[:i]")
    return device


def schedule_coin(tag: int) -> np.random.Generator:
    """The coin of a choice every seed of a block makes together (which network an AD agent's
    batch trains): a fixed pseudo-random schedule of the batch index, seeded by ``tag`` alone.

    It is the same sequence for every seed, alone or in any block, so a block can train one
    stacked network per step (each stacked tensor's Adam step count exact per seed) while a
    seed's values depend on its own seed only (docs/adding-an-algorithm.md, "A trial's values").
    Seeds share the schedule, not their draws: each still explores, samples and initialises
    from its own generators.
    """
    return np.random.default_rng([0x5C4E, tag])


def seed_rngs(seeds: Sequence[int], tag: int) -> list[np.random.Generator]:
    """One numpy generator per seed (exploration, coin flips, replay samples)."""
    return [np.random.default_rng([seed, tag]) for seed in seeds]


def per_seed(n_seeds: int, values: dict[str, np.ndarray | float]) -> list[dict[str, float]]:
    """{name: (K,) or scalar} → K dicts {name: float} (an agent's ``metrics()``)."""
    arrays = {k: np.broadcast_to(np.asarray(v, np.float64), (n_seeds,)) for k, v in
              values.items()}
    return [{k: float(v[i]) for k, v in arrays.items()} for i in range(n_seeds)]
