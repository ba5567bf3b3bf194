"""``--algo dida``: Delayed Imitation with DAgger (Liotet et al., ICML 2022, "Delayed
Reinforcement Learning by Imitation").

A delay-free expert is imitated by a policy of the delayed task, π_D(x_t), with DAgger. One
trial, one budget T = ``total_steps``; the expert's env steps count in it.

Phase 1, env steps t < T_E = ⌊``expert_fraction`` · T⌋: the expert is ``--algo sac`` itself (an
:class:`adrl.agents.a_sac.ASAC` built with a delay-free config, so x = s_t): it acts on the
true current state s_t (the trial's ``x_aux`` for this ``true_state`` algorithm) with SAC's
exploration and learns from the replay's raw transitions at delay 0 — step for step what
``--algo sac`` with the same seeds does.

Phase 2, DAgger: the expert π_E is frozen. Iteration i covers the env steps
t ∈ [T_E + i·N, T_E + (i+1)·N), N = ``dagger_steps`` (the last one may be cut by T). At every
step each seed k flips its own coin u_k ~ U[0, 1) (``coins[k]``) and executes

    a_t = π_E(s_t)    if u_k < β_i     (a sample of π_E, or its mode with expert_deterministic)
          π_D(x_t)    otherwise,

with β_i from ``beta_schedule`` ("first": β_0 = 1, β_i = 0 for i ≥ 1, the authors' default;
"linear": β_i = 1 − i/(n − 1) over the n iterations the budget holds; "bc": β_i = 1). After
each iteration π_D is fit to the aggregated data set D, which is the replay itself: every
visited x_t of both phases. ``imitation_epochs`` passes of ⌈|D| / B⌉ steps, |D| the env steps so
far (at most ``buffer_size``), each step on B rows drawn per seed from the replay (``rngs[k]``):

    label    a*_t = mode π_E(s_t)                  (the replay's view at delay 0 of the rows)
    L_D      = mean_B Σ_j |π_D(x_t)_j − a*_{t,j}|  (``imitation_loss="l1"``; "mse": (·)²)
    π_D      one RMSprop step on L_D               (lr ``imitation_lr``, α = 0.9, ε = 1e-10)

π_D = c + s · tanh(MLP(x_t)) (ReLU MLP ``imitation_hidden``; c, s the Box's centre and
half-widths) acts deterministically; evaluation (``explore=False``, no ``x_aux``) always acts
with π_D(x_t), in both phases (an untrained π_D before the first fit).

A block of K seeds trains as one agent: the expert is a block ASAC, π_D a seed-stacked MLP
(every tensor below is (K, B, ...)); each seed draws its coins, imitation rows and (through
the expert) warm-up actions and noise from its own generators, and the schedule (phase switch,
iteration ends, number of imitation steps) depends only on the step count, so a seed trains
exactly as it would alone. Nothing is shared across the block.
"""

from __future__ import annotations

import copy
import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from adrl.agents import a_sac
from adrl.agents.nets import as_tensor, init_generators, mlp, per_seed, seed_rngs
from adrl.agents.sac_parts import (
    SacHyperparams,
    is_real,
    metrics_arrays,
    sac_fields,
    to_env_actions,
)
from adrl.agents.sac_parts import work_schedule as sac_work_schedule
from adrl.config import TrialConfig
from adrl.errors import ConfigError, int_at_least
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces
from adrl.work import IMITATION, ROLLOUT, Work

BETA_SCHEDULES = ("first", "linear", "bc")
IMITATION_LOSSES = ("l1", "mse")
RMSPROP_ALPHA, RMSPROP_EPS = 0.9, 1e-10  # the authors' RMSprop (train_dida.py)


@dataclass(frozen=True)
class Hyperparams(SacHyperparams):
    """DIDA's hyper-parameters: the expert's SAC fields, then DIDA's own.

    The expert's fields (``hidden`` … ``learning_starts``) are ``--algo sac``'s defaults
    (:class:`adrl.agents.a_sac.Hyperparams`: the shared SAC-family values, ``n_step = 1``), so
    phase 1 is ``--algo sac`` step for step. ``learning_starts`` is the expert's warm-up.
    The authors load an expert pre-trained outside the run (a stable-baselines3 SAC); here it
    is trained inside the budget.

    DIDA's defaults follow the authors' code (github.com/pierresdr/dida, ``train_dida.py``,
    ``policy/dagger.py``, commit a0bfe18), unless said otherwise:

    Attributes:
        expert_fraction: the share of ``total_steps`` given to phase 1 (the expert learns), in
            (0, 1). Not in the authors' code (their expert costs no steps of the run); 0.5.
        dagger_steps: env steps of one DAgger iteration (the authors' ``n_steps = 1000``).
            Their ``training_rounds = 4`` is not a field: the iterations are as many as the
            rest of the budget holds.
        beta_schedule: β_i per iteration: "first" (β_0 = 1, then 0: the authors' default,
            ``beta_routine=None``), "linear" (1 → 0 over the iterations, their "linear") or
            "bc" (always 1, their "bc").
        expert_deterministic: execute the expert's mode instead of a sample when the coin
            picks it. The authors call stable-baselines3's ``predict`` with its default
            ``deterministic=False``, i.e. a sample; False. (Labels are always the mode: see
            ``imitation_loss``.)
        imitation_hidden: hidden widths of π_D's ReLU MLP (the authors' ``n_neurons`` =
            [100, 100]); () is a linear π_D (inside the tanh).
        imitation_lr: π_D's RMSprop learning rate (authors: 1e-3, RMSprop α = 0.9,
            ε = 1e-10).
        imitation_batch_size: rows per imitation step (authors: 32).
        imitation_epochs: passes over the aggregated data set after each iteration (authors:
            one pass, a shuffle of the whole set; here ⌈|D|/B⌉ draws with replacement).
        imitation_loss: "l1" (the authors': Σ |π_D − a|, here averaged over the batch,
            which RMSprop's normalisation makes the same step up to ε) or "mse". The authors'
            label is the expert's sampled action stored at roll-out; we relabel with the
            frozen expert's mode at s_t. Under L1 both have the same minimiser: the median of
            a tanh-squashed Gaussian is the squashed median, i.e. the mode.
    """

    n_step: int = 1
    expert_fraction: float = 0.5
    dagger_steps: int = 1000
    beta_schedule: str = "first"
    expert_deterministic: bool = False
    imitation_hidden: tuple[int, ...] = (100, 100)
    imitation_lr: float = 1e-3
    imitation_batch_size: int = 32
    imitation_epochs: int = 1
    imitation_loss: str = "l1"

    def __post_init__(self) -> None:
        super().__post_init__()
        f = self.expert_fraction
        if not is_real(f) or not 0.0 < f < 1.0:
            raise ConfigError(f"expert_fraction={f!r} must be in (0, 1)")
        for name in ("dagger_steps", "imitation_batch_size", "imitation_epochs"):
            int_at_least(name, getattr(self, name), 1)
        if self.beta_schedule not in BETA_SCHEDULES:
            raise ConfigError(f"beta_schedule={self.beta_schedule!r} must be one of "
                              f"{list(BETA_SCHEDULES)}")
        if self.imitation_loss not in IMITATION_LOSSES:
            raise ConfigError(f"imitation_loss={self.imitation_loss!r} must be one of "
                              f"{list(IMITATION_LOSSES)}")
        if not isinstance(self.expert_deterministic, bool):
            raise ConfigError(f"expert_deterministic={self.expert_deterministic!r} must be "
                              "true or false")
        hidden = self.imitation_hidden
        if not isinstance(hidden, (tuple, list)) or not all(
                isinstance(h, int) and not isinstance(h, bool) and h >= 1 for h in hidden):
            raise ConfigError(f"imitation_hidden={hidden!r} must be a tuple of ints >= 1 "
                              "(empty: a linear policy)")
        object.__setattr__(self, "imitation_hidden", tuple(hidden))
        if not is_real(self.imitation_lr) or not self.imitation_lr > 0:
            raise ConfigError(f"imitation_lr={self.imitation_lr!r} must be > 0")

    def expert(self) -> a_sac.Hyperparams:
        """The expert's hyper-parameters: the SAC fields, as ``--algo sac``'s."""
        return a_sac.Hyperparams(**sac_fields(self))


# ------------------------------------------------------------------ the schedule
def expert_steps(hp: Hyperparams, total_steps: int) -> int:
    """T_E, the env steps of phase 1 (the expert learns): ⌊``expert_fraction`` · T⌋."""
    return int(hp.expert_fraction * total_steps)


def fits_at(hp: Hyperparams, total_steps: int, step: int) -> bool:
    """Whether env step ``step`` (1-based) ends a DAgger iteration, and so fits π_D: every
    ``dagger_steps`` steps after T_E, and at the budget's end (a cut last iteration)."""
    t_e = expert_steps(hp, total_steps)
    return step > t_e and ((step - t_e) % hp.dagger_steps == 0 or step == total_steps)


def fit_steps(hp: Hyperparams, step: int) -> int:
    """Imitation steps of the fit after env step ``step``: ``imitation_epochs`` passes of
    ⌈|D| / B⌉ over the aggregated data set, |D| = every env step so far (at most
    ``buffer_size``). It grows with the step count, so the fits' total is quadratic in T."""
    n_rows = min(step, hp.buffer_size)
    return -(-hp.imitation_epochs * n_rows // hp.imitation_batch_size)


def work_schedule(hp: Hyperparams, total_steps: int, steps: int) -> Work:
    """The plan's unit counts (:mod:`adrl.work`) over env steps 1 … ``steps``: the expert's
    warm-up and SAC steps up to T_E, then DAgger roll-out steps (π_D or π_E acts, nothing is
    updated) and, at each iteration's end (:func:`fits_at`), :func:`fit_steps` imitation steps.
    """
    t_e = expert_steps(hp, total_steps)
    work = sac_work_schedule(hp, t_e, min(steps, t_e))  # the expert is --algo sac's
    work[ROLLOUT] = max(0, steps - t_e)
    n = hp.dagger_steps
    ends = [*range(t_e + n, min(steps, total_steps) + 1, n)]
    if steps >= total_steps and (total_steps - t_e) % n:
        ends.append(total_steps)  # the cut last iteration
    work[IMITATION] = sum(fit_steps(hp, end) for end in ends)
    return work


def work_probes(agent: DIDA, replay: TrajectoryReplay) -> dict[str, Callable[[], object]]:
    """One unit of each kind the plan's probe cannot see in a short run of phase 1: an
    imitation step on the replay as it is (the probe's trial is thrown away afterwards)."""
    return {IMITATION: lambda: agent.imitation_step(replay)}


def beta_schedule(kind: str, n_iterations: int) -> np.ndarray:
    """β_i for the iterations i = 0 … n − 1 (see :class:`Hyperparams`), (n,) float64."""
    if kind == "first":
        return np.array([1.0] + [0.0] * (n_iterations - 1))
    if kind == "linear":
        return np.linspace(1.0, 0.0, n_iterations)
    return np.ones(n_iterations)


class DelayedPolicy(nn.Module):
    """π_D(x) = c + s · tanh(MLP(x)) within the Box [low, high], K seeds: (K, B, D) → (K, B, A).

    Args:
        in_dim: D = S + Δ·A. hidden: ReLU widths (() for a linear map). low, high: (A,) bounds.
        generators: K torch generators of the initial weights.
    """

    scale: torch.Tensor  # (A,) half-widths of the Box
    bias: torch.Tensor  # (A,) centres

    def __init__(self, in_dim: int, hidden: Sequence[int], low: np.ndarray, high: np.ndarray,
                 generators: Sequence[torch.Generator]):
        super().__init__()
        self.net = mlp(in_dim, hidden, len(low), generators)
        low_t = torch.as_tensor(low, dtype=torch.float32)
        high_t = torch.as_tensor(high, dtype=torch.float32)
        self.register_buffer("scale", (high_t - low_t) / 2.0)
        self.register_buffer("bias", (high_t + low_t) / 2.0)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(x)) * self.scale + self.bias


def imitation_loss(pred: torch.Tensor, label: torch.Tensor, kind: str) -> torch.Tensor:
    """Per seed mean_B Σ_j |pred − label| ("l1") or (pred − label)² ("mse"); (K, B, A) → (K,)."""
    diff = pred - label
    per_row = diff.abs() if kind == "l1" else diff.pow(2)
    return per_row.sum(dim=-1).mean(dim=-1)


_SEED_TAG, _COIN_TAG, _POLICY_TAG = 0xD1DA, 0xD1DA1, 0xD1DA2


class DIDA:
    """Expert SAC on s_t, then DAgger into π_D(x_t), for a block of K seeds (module docstring).

    Attributes:
        expert: the block's SAC expert on s_t (:class:`adrl.agents.a_sac.ASAC`, Δ = 0).
        policy: π_D, the delayed policy (:class:`DelayedPolicy`).
        rngs: per seed, the rows of imitation batches. coins: per seed, the β coins.
        expert_steps: T_E, the env steps of phase 1.

    Args:
        config: the validated trial config.
        spaces: the env's spaces (continuous actions).
        seeds: the block's K seeds (default: ``config.seed`` alone).
        device: where the networks live (default CPU).

    Raises:
        ConfigError: phase 1 would end before the expert's warm-up does.
    """

    def __init__(self, config: TrialConfig, spaces: EnvSpaces,
                 seeds: Sequence[int] | None = None, device: torch.device | None = None):
        hp: Hyperparams = config.hparams
        self.hp = hp
        self.seeds = tuple(seeds) if seeds is not None else (config.seed,)
        self.device = device if device is not None else torch.device("cpu")
        self.delay = config.effective_delay
        self.low, self.high = spaces.action_low, spaces.action_high
        self.total_steps = config.total_steps
        self.expert_steps = expert_steps(hp, config.total_steps)
        if self.expert_steps <= hp.learning_starts:
            raise ConfigError(
                f"expert_fraction={hp.expert_fraction} gives the expert "
                f"{self.expert_steps} of total_steps={config.total_steps}, which must be > "
                f"learning_starts={hp.learning_starts}")
        n_iterations = -(-(config.total_steps - self.expert_steps) // hp.dagger_steps)
        self.betas = beta_schedule(hp.beta_schedule, n_iterations)
        # The expert is --algo sac on the same seeds (Δ = 0: it reads s_t).
        expert_config = dataclasses.replace(
            config, algo="sac", aux_delay=None, total_steps=self.expert_steps,
            train_delay="constant", eval_delay="constant", hparams=hp.expert())
        self.expert = a_sac.ASAC(expert_config, spaces, self.seeds, self.device)
        self.rngs = seed_rngs(self.seeds, _SEED_TAG)  # per seed: imitation rows
        self.coins = seed_rngs(self.seeds, _COIN_TAG)  # per seed: β coins
        self.policy = DelayedPolicy(spaces.obs_dim(self.delay), hp.imitation_hidden, self.low,
                                    self.high, init_generators(self.seeds, _POLICY_TAG)
                                    ).to(self.device)
        self.policy_opt = torch.optim.RMSprop(self.policy.parameters(), lr=hp.imitation_lr,
                                              alpha=RMSPROP_ALPHA, eps=RMSPROP_EPS)
        self.step = 0
        k = len(self.seeds)
        self._expert_acted = np.zeros(k)  # (K,) this iteration's steps that ran π_E's action
        self._iteration_steps = 0
        self._metrics: dict[str, torch.Tensor | np.ndarray] = {}  # name → (K,)

    # ------------------------------------------------------------------ schedule
    def beta(self, t: int) -> float:
        """β at env step t (0-based; 1 in phase 1: the expert acts)."""
        if t < self.expert_steps:
            return 1.0
        i = (t - self.expert_steps) // self.hp.dagger_steps
        return float(self.betas[min(i, len(self.betas) - 1)])

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def delayed_actions(self, x: np.ndarray) -> np.ndarray:
        """π_D(x_t), (K, A) float32, x: (K, S + Δ·A)."""
        xt = as_tensor(x, device=self.device).unsqueeze(1)  # (K, 1, S + Δ·A)
        return to_env_actions(self.policy(xt), self.low, self.high)

    @torch.no_grad()
    def act(self, x: np.ndarray, x_aux: np.ndarray | None, *, explore: bool,
            active: np.ndarray | None = None) -> np.ndarray:
        """Actions (K, A) float32. Evaluation: π_D(x_t), deterministic (``x_aux`` and
        ``active`` unread: nothing is drawn). Training: the
        expert's on s_t = ``x_aux`` (K, S) in phase 1; the β-mixture in phase 2.

        Raises:
            ValueError: training without s_t.
        """
        if not explore:
            return self.delayed_actions(x)
        if x_aux is None:
            raise ValueError("dida trains with the true state s_t as x_aux (AlgoSpec.true_state)")
        t = self.step
        if t < self.expert_steps:
            return self.expert.act(x_aux, None, explore=True)
        beta = self.beta(t)
        use_expert = np.array([coin.random() < beta for coin in self.coins])  # (K,) seed's own
        self._expert_acted += use_expert
        self._iteration_steps += 1
        actions = np.empty((len(self.seeds), len(self.low)), np.float32)
        if not use_expert.all():
            actions[~use_expert] = self.delayed_actions(x)[~use_expert]
        if use_expert.any():
            s = as_tensor(x_aux, device=self.device).unsqueeze(1)  # (K, 1, S)
            if self.hp.expert_deterministic:
                a_e = self.expert.actor.mode(s)
            else:  # a seed that runs π_D draws no expert noise
                a_e = self.expert.actor.sample(s, self.expert.gens, draw=use_expert)[0]
            actions[use_expert] = to_env_actions(a_e, self.low, self.high)[use_expert]
        return actions

    # ------------------------------------------------------------------ learning
    def update(self, replay: TrajectoryReplay, step: int) -> None:
        """Phase 1: the expert's SAC update. Phase 2: after each DAgger iteration (and at the
        budget's end), ``imitation_epochs`` passes of imitation steps over the replay."""
        self.step = step
        if step <= self.expert_steps:
            self.expert.update(replay, step)
            return
        if fits_at(self.hp, self.total_steps, step):
            self._fit(replay, step)

    def _fit(self, replay: TrajectoryReplay, step: int) -> None:
        """One fit of π_D on the aggregated data set (the replay) at the end of an iteration."""
        hp = self.hp
        n_steps = fit_steps(hp, step)
        total = torch.zeros(len(self.seeds), device=self.device)
        for _ in range(n_steps):
            total += self.imitation_step(replay)
        self._metrics.update(
            imitation_loss=total / n_steps,
            expert_taken=self._expert_acted / max(self._iteration_steps, 1),
        )
        self._expert_acted[:] = 0.0
        self._iteration_steps = 0

    def imitation_step(self, replay: TrajectoryReplay) -> torch.Tensor:
        """One RMSprop step of π_D towards the frozen expert's labels; returns L_D, (K,)."""
        hp = self.hp
        rows, _ = replay.sample_rows(hp.imitation_batch_size, 1, self.rngs)  # (K, B)
        x = as_tensor(replay.view(rows, self.delay), device=self.device)  # (K, B, S + Δ·A) x_t
        s = as_tensor(replay.view(rows, 0), device=self.device)  # (K, B, S) s_t
        with torch.no_grad():
            label = self.expert.actor.mode(s)  # (K, B, A) a*_t = mode π_E(s_t)
        loss = imitation_loss(self.policy(x), label, hp.imitation_loss)  # (K,)
        self.policy_opt.zero_grad(set_to_none=True)
        loss.sum().backward()  # seeds share no parameter: seed k's gradient is its own
        self.policy_opt.step()
        return loss.detach()

    # ------------------------------------------------------------------ reporting, resume
    def metrics(self) -> list[dict[str, float]]:
        """Per seed: the expert's latest SAC metrics (``expert_*``, frozen in phase 2), β of
        the next env step, its phase (1, 2), and after a first fit the last fit's mean
        ``imitation_loss`` and ``expert_taken``, the share of that iteration's steps that
        executed the expert's action."""
        expert = metrics_arrays(self.expert._metrics)
        values: dict[str, Any] = {f"expert_{name}": v for name, v in expert.items()}
        values.update(beta=self.beta(self.step),
                      phase=1.0 if self.step < self.expert_steps else 2.0,
                      **metrics_arrays(self._metrics))
        return per_seed(len(self.seeds), values)

    def state_dict(self) -> dict[str, Any]:
        return {
            "expert": self.expert.state_dict(),
            "policy": self.policy.state_dict(),
            "policy_opt": self.policy_opt.state_dict(),
            "rngs": [rng.bit_generator.state for rng in self.rngs],
            "coins": [rng.bit_generator.state for rng in self.coins],
            "step": self.step,
            "expert_acted": self._expert_acted.tolist(),
            "iteration_steps": self._iteration_steps,
            "metrics": {k: v.tolist() for k, v in metrics_arrays(self._metrics).items()},
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.expert.load_state_dict(state["expert"])
        self.policy.load_state_dict(state["policy"])
        self.policy_opt.load_state_dict(copy.deepcopy(state["policy_opt"]))
        for rngs, key in ((self.rngs, "rngs"), (self.coins, "coins")):
            for rng, st in zip(rngs, state[key], strict=True):
                rng.bit_generator.state = st
        self.step = int(state["step"])
        self._expert_acted = np.asarray(state["expert_acted"], np.float64)
        self._iteration_steps = int(state["iteration_steps"])
        self._metrics = {k: np.asarray(v, np.float64) for k, v in state["metrics"].items()}


def build(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int] | None = None,
          device: torch.device | None = None) -> DIDA:
    """Construct the agent for a validated trial config (a block of ``seeds``)."""
    return DIDA(config, spaces, seeds, device)
