"""Small shared torch pieces: MLPs, target-network updates, numpy → tensor."""

from __future__ import annotations

import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager

import numpy as np
import torch
from torch import nn


def mlp(in_dim: int, hidden: Sequence[int], out_dim: int) -> nn.Sequential:
    """Linear-ReLU stack: (B, in_dim) → (B, out_dim); no activation on the output."""
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers += [nn.Linear(last, width), nn.ReLU()]
        last = width
    layers.append(nn.Linear(last, out_dim))
    return nn.Sequential(*layers)


_INIT_LOCK = threading.Lock()


def net_seed(seed: int, tag: int) -> int:
    """A 32-bit torch seed for one network (set) of a trial, independent per ``tag``."""
    return int(np.random.SeedSequence([seed, tag]).generate_state(1)[0])


@contextmanager
def seeded_init(seed: int) -> Iterator[None]:
    """Networks built inside this block draw their initial weights from torch's global
    generator seeded with ``seed``; its previous state is restored on exit.

    The lock makes the block atomic across threads: the sweep runs a candidate's seeds as
    threads of one process, all sharing torch's global generator, and two trials built at the
    same time would otherwise interleave their draws — weights (and every result after them)
    would depend on thread timing.
    """
    with _INIT_LOCK, torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        yield


@torch.no_grad()
def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging θ̂ ← (1-τ)·θ̂ + τ·θ, in place."""
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.lerp_(s, tau)


@torch.no_grad()
def hard_update(target: nn.Module, source: nn.Module) -> None:
    """Copy θ̂ ← θ, in place."""
    target.load_state_dict(source.state_dict())


def as_tensor(x: np.ndarray, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Zero-copy numpy → torch where the dtype already matches."""
    return torch.as_tensor(x, dtype=dtype)
