"""The sweep's cost model: what a segment costs and the order the runner trains them in (pure;
no Ray).

- **Segment costs** (:func:`segment_seconds`): a segment (a candidate's seed block trained from
  one env step to another) takes ``(stop − start) × len(seeds) / rate`` seconds, where ``rate``
  is the plan's probe unit — env steps per second of one block, summed over its seeds — looked
  up per (algo, env, Δ), else per (algo, env), else per algo (:func:`rate_for`); a per-seed
  learner's block is one segment per seed (:func:`segments`).
- **Rates** (:func:`model_rates`): the plan's probe rates spread over a spec's groups by the
  width law (:func:`width_factor`), or where no probe ran the reference rates
  (:func:`reference_rate`, :data:`REFERENCE`).
- **Packing** (:func:`longest_first`): ready segments longest first, ties in spec order, so the
  order is deterministic; :func:`segment_cost` is the cost it orders the runner's segments by
  (:mod:`adrl.sweep.run.rounds`).

What these costs make of a whole sweep on N workers is :mod:`adrl.sweep.cost.simulator`'s.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, Protocol, TypeVar

from adrl.sweep.spec import Group, SweepSpec

T = TypeVar("T")
# Probe rates: env steps/s of one seed block, summed over its seeds, keyed by (algo, env) or
# by algo alone (the fallback: the plan probes one group per algorithm).
Rates = Mapping[Any, float]


class SegmentLike(Protocol):
    """What the cost model reads of a segment (a :class:`adrl.sweep.decide.race.Segment`)."""

    @property
    def seeds(self) -> tuple[int, ...]: ...

    @property
    def start(self) -> int: ...

    @property
    def stop(self) -> int: ...


# ---------------------------------------------------------------------------- cost model
def rate_for(rates: Rates, algo: str, env: str, delay: int | None = None) -> float:
    """The block rate of (algo, env): ``rates[(algo, env)]``, else ``rates[algo]``.

    With ``delay``, ``rates[(algo, env, delay)]`` is tried first (a spec with several delays:
    the input, and so the rate, grows with Δ).

    Raises:
        KeyError: neither key is there.
        ValueError: the rate is not a positive finite number (a failed probe gives NaN).
    """
    if delay is not None and (algo, env, delay) in rates:
        rate = rates[(algo, env, delay)]
    elif (algo, env) in rates:
        rate = rates[(algo, env)]
    elif algo in rates:
        rate = rates[algo]
    else:
        raise KeyError(f"no rate for ({algo}, {env}) nor for {algo}")
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"rate of ({algo}, {env}) is {rate}: it must be > 0 and finite")
    return float(rate)


def segment_seconds(work: SegmentLike, algo: str, env: str, rates: Rates,
                    delay: int | None = None) -> float:
    """Seconds of one segment: ``(stop − start) × len(seeds) / rate``.

    The rate is summed over a block's seeds, so a block's seed-steps divided by it is its
    time. Linear in the seed count: a 1-seed block is charged a third of a 3-seed one, though
    batching makes small blocks a little slower per seed (≈ 1.25× for AD-SAC's 3-seed block
    on Ant Δ=50) — a simplification that slightly flatters the last, short blocks.
    """
    return (work.stop - work.start) * len(work.seeds) / rate_for(rates, algo, env, delay)


def per_seed_segments(algo: str) -> bool:
    """Whether a race trains each seed of a block as its own segment.

    The per-seed learners (``AlgoSpec.batched`` False, the tabular family:
    ``Trial._per_seed_stepper``) gain nothing from a block, so a block of k seeds costs k lone
    seeds; as k segments they pack onto free workers (5 candidates × 3 seeds on 2 workers: 8
    seed-lengths a round instead of 9) and a round spreads over k times the workers. A seed
    trains exactly as in its block, so every value is the same; batched agents keep their blocks
    (a 3-seed AD-DQN block trains 1.70× a lone seed's env steps per CPU second).
    """
    from adrl.algos import ALGOS

    return not ALGOS[algo].batched


W = TypeVar("W")


def segments(group: Group, work: W) -> list[W]:
    """The segments that train ``work`` (a race's :class:`adrl.sweep.decide.race.Segment`):
    itself, or one per seed for a per-seed learner (:func:`per_seed_segments`), in the
    block's order."""
    if not per_seed_segments(group.algo):
        return [work]
    return [dataclasses.replace(work, seeds=(s,)) for s in work.seeds]  # type: ignore


# ---------------------------------------------------------------------------- reference rates
# Where no probe ran (or to spread one probe over a spec's envs), rates come from a documented
# model: block rates measured on this project's 2-core machine (one torch thread, 3-seed
# blocks), scaled across envs and delays by the width of the networks' input.
#
# The width law: a training step costs ∝ (w + W0), w = the input width (obs + Δ·act for an
# algorithm on x_t, obs for a delay-free one). W0 = 134 is fitted through two measured 3-seed
# block rates on Ant-v4: delay-free SAC (w = 27) 87 seed-steps/s, AD-SAC Δ=50 (w = 427) 25.
# The single-seed figures lie on both sides of it (HalfCheetah Δ=25 67 vs Ant Δ=50 20: steeper;
# docs/sac.md's Hopper Δ=25 34.6 vs Ant Δ=50 30.3 CPU steps/s: flatter). It makes Humanoid Δ=50
# (w = 1226, ~8× Hopper's 161) ≈ 4.6× slower than Hopper.
W0 = 134
# algo → (block rate, env, Δ) where it was measured or derived (docs/sweep.md, "Keeping a
# cluster busy"): a-sac and bpql are assumed as fast as ad-sac (same widths); dida is its
# delay-free expert half at SAC's rate plus its DAgger fits (≈ 6.7 h of CPU per seed over a
# 1M-step run, issue 23), ≈ 33.5; random is a guess (its steps are the env's alone).
REFERENCE: dict[str, tuple[float, str, int]] = {
    "ad-sac": (25.0, "Ant-v4", 50),
    "a-sac": (25.0, "Ant-v4", 50),
    "bpql": (25.0, "Ant-v4", 50),
    "dcac": (20.0, "Ant-v4", 25),
    "sac": (87.0, "Ant-v4", 0),
    "dida": (1.0 / (0.5 / 87.0 + 6.7 * 3600 / 1e6), "Ant-v4", 25),
    "random": (5000.0, "Ant-v4", 0),
}


def input_width(algo: str, env: str, delay: int) -> int:
    """The width of the input the algorithm's networks read: obs + Δ·act on x_t (one-hot
    actions for a discrete env), obs for a delay-free algorithm."""
    from adrl.algos import ALGOS
    from adrl.envs import env_spaces

    sp = env_spaces(env)
    act = sp.n_actions if sp.discrete else sp.action_dim
    return sp.state_dim + (0 if ALGOS[algo].delay_free else delay) * act


def width_factor(algo: str, env: str, delay: int, ref_env: str, ref_delay: int) -> float:
    """How much faster (env, Δ) trains than (ref_env, ref_delay) by the width law (1 where
    the same, or where an env's spaces cannot be read)."""
    if (env, delay) == (ref_env, ref_delay):
        return 1.0
    try:
        ref, this = input_width(algo, ref_env, ref_delay), input_width(algo, env, delay)
    except Exception:  # an env this install cannot make: no basis for scaling
        return 1.0
    return (ref + W0) / (this + W0)


def reference_rate(algo: str, env: str, delay: int) -> float | None:
    """The model's block rate of (algo, env, Δ), or None for an algorithm it does not cover.

    VDPO is its own case: its transformer belief (E = 256) costs ≈ 0.75 s per seed-step on
    Pendulum Δ=5 (docs/sac.md, belief 428 + KL 266 + SAC 47 + act 12 ms; a block gains
    nothing) and the belief's tokens grow with Δ, so 0.694 s × Δ/5 + 0.059 s per seed-step.
    """
    if algo == "vdpo":
        return 1.0 / (0.694 * max(delay, 1) / 5 + 0.059)
    if algo not in REFERENCE:
        return None
    rate, ref_env, ref_delay = REFERENCE[algo]
    if algo == "random":
        return rate
    return rate * width_factor(algo, env, delay, ref_env, ref_delay)


def model_rates(spec: SweepSpec, probed: Rates | None = None
                ) -> dict[tuple[str, str, int], float]:
    """Rates per (algo, env, Δ) of the spec's groups.

    With ``probed`` (the plan's rates: per (algo, env, Δ), else per algorithm, measured on
    that algorithm's first group), a group's own rate, else its algorithm's spread over its
    groups by the width law; without, :func:`reference_rate`. An algorithm covered by neither
    is left out.
    """
    out: dict[tuple[str, str, int], float] = {}
    for g in spec.groups:
        first = next(x for x in spec.groups if x.algo == g.algo)
        rate: float | None
        own = (probed or {}).get((g.algo, g.env, g.delay), math.nan)
        if math.isfinite(own):
            rate = own
        elif probed and g.algo in probed and math.isfinite(probed[g.algo]):
            rate = probed[g.algo] * width_factor(g.algo, g.env, g.delay, first.env, first.delay)
        else:
            rate = reference_rate(g.algo, g.env, g.delay)
        if rate is not None:
            out[(g.algo, g.env, g.delay)] = rate
    return out


def segment_cost(spec: SweepSpec, rates: Rates | None = None
                 ) -> Callable[[tuple[Group, SegmentLike]], float]:
    """The cost :func:`longest_first` needs for a runner's ``(group, work)`` pairs.

    Seconds at ``rates`` (e.g. :func:`model_rates` of the plan's probe) when every group of
    the spec has a rate; otherwise seed-steps, ``(stop − start) × len(seeds)``, for all of
    them (one unit for all, so the order never mixes seconds with steps).
    """
    def has_rate(g: Group) -> bool:
        try:
            rate_for(rates or {}, g.algo, g.env, g.delay)
        except (KeyError, ValueError):
            return False
        return True

    if rates and all(has_rate(g) for g in spec.groups):
        known = rates
        return lambda gw: segment_seconds(gw[1], gw[0].algo, gw[0].env, known, gw[0].delay)
    return lambda gw: float((gw[1].stop - gw[1].start) * len(gw[1].seeds))


# ---------------------------------------------------------------------------- packing
def longest_first(items: Sequence[T], cost: Callable[[T], float]) -> list[T]:
    """``items`` longest first by ``cost``; equal costs keep their order in ``items``.

    Longest-processing-time-first list scheduling: when there are more segments than workers,
    starting the long ones first leaves the short ones to fill the gaps at the end. Pass the
    items in spec order and the result is deterministic.
    """
    costs = [float(cost(x)) for x in items]
    if any(math.isnan(c) for c in costs):
        raise ValueError("longest_first: a cost is NaN")
    return [items[i] for i in sorted(range(len(items)), key=lambda i: (-costs[i], i))]
