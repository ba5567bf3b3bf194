"""The plan printed before a sweep starts: trials, env steps, and an ETA from a probe of each
algorithm's unit costs (:mod:`adrl.sweep.cost.probe`) times the units of work of its whole runs
(:mod:`adrl.work`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adrl.sweep.cost.probe import probe_block, probe_costs, probe_key
from adrl.sweep.cost.probe_cache import CACHE_ENV, ProbeCache, cache_path
from adrl.sweep.spec import Group, ResolvedSweep, SweepSpec, resolve_sweep
from adrl.work import hms, trial_work, work_seconds


@dataclass(frozen=True)
class Plan:
    """What a sweep will cost at most (pruning only lowers it).

    Attributes:
        groups: (env, Δ, p, algo) groups = Optuna studies.
        trials: Tune trials (candidates) over all groups.
        seed_runs: trials × seeds (each seed a full run, trained within its trial's block).
        env_steps: seed_runs × total_steps (training steps; evaluation excluded).
        workers: concurrent trials.
        steps_per_s: one trial's env steps per second, summed over its seeds (they share one
            CPU), averaged over its whole run (the first algorithm's), or None.
        rates: per algorithm, that rate (a several-algorithm spec probes each: a DC/AC trial
            and a random one differ by orders of magnitude), and per (algo, env, Δ) its
            block's rate (:func:`adrl.sweep.cost.model.rate_for` reads both); empty without a
            probe.
        work_s: one worker's seconds for every trial's full budget, or None.
        phases: per algorithm, ``work_s``'s share per unit kind of work (:mod:`adrl.work`:
            warm-up, learning, imitation, KL steps, evaluation …); empty without a probe.
        sources: per (algo, env, Δ), where its unit costs come from (:class:`Source`:
            measured, cached or extrapolated); empty without a probe.
        cache: the probe cache's file, or None.
    """

    groups: int
    trials: int
    seed_runs: int
    env_steps: int
    workers: int
    steps_per_s: float | None = None
    rates: dict[Any, float] = field(default_factory=dict)
    work_s: float | None = None
    phases: dict[str, dict[str, float]] = field(default_factory=dict)
    sources: dict[GroupKey, Source] = field(default_factory=dict)
    cache: Path | None = None

    @property
    def eta_s(self) -> float | None:
        """Wall time if every trial runs its full budget (no pruning; Ray overhead excluded)."""
        parallel = max(1, min(self.workers, self.trials))
        if self.work_s is not None:
            return self.work_s / parallel if math.isfinite(self.work_s) else None
        if not self.steps_per_s:
            return None
        return self.env_steps / (self.steps_per_s * parallel)

    def describe(self, spec: SweepSpec, resolved: ResolvedSweep | None = None) -> str:
        """The plan's lines; the race's ε per task from ``resolved`` (resolved here if not
        given)."""
        if resolved is None and spec.race is not None:
            resolved = resolve_sweep(spec)
        b = spec.budget
        cands = ", ".join(
            f"{g.key}: Δτ∈{list(g.aux_delays)}" for g in spec.groups[:4]
        ) + (" …" if len(spec.groups) > 4 else "")
        lines = [
            f"[sweep] plan '{spec.name}' (profile {b.profile}): {self.groups} group(s), "
            f"{self.trials} trial(s) × {len(spec.seeds)} seed(s) = {self.seed_runs} runs of "
            f"{b.total_steps} steps → {self.env_steps:,} env steps at most",
            f"[sweep]   {cands}",
            f"[sweep]   search {spec.sampler} (seed {spec.sampler_seed}), pruner {spec.pruner}, "
            f"{self.workers} worker(s)",
            *(epsilon_lines(resolved) if resolved is not None else []),
        ]
        if self.eta_s is not None and self.phases:
            lines.append(f"[sweep]   ETA ≈ {hms(self.eta_s)} without pruning (probed unit "
                         f"costs × each run's units of work; one worker's share below)")
            if self.sources:
                n = {k: sum(s.kind == k for s in self.sources.values())
                     for k in (MEASURED, CACHED, EXTRAPOLATED)}
                took = sum(s.seconds for s in self.sources.values() if s.kind == MEASURED)
                lines.append(f"[sweep]   unit costs per (algo, env, Δ): {n[MEASURED]} measured "
                             f"now ({took:.0f} s), {n[CACHED]} from the cache, "
                             f"{n[EXTRAPOLATED]} extrapolated by input width; cache "
                             f"{self.cache or f'off ({CACHE_ENV})'}")
            for algo, seconds in self.phases.items():
                parts = ", ".join(f"{kind} {hms(s)}" for kind, s in
                                  sorted(seconds.items(), key=lambda kv: -kv[1]))
                lines.append(f"[sweep]     {algo}: {hms(sum(seconds.values()))} "
                             f"({self.rates[algo]:,.0f} steps/s per trial) = {parts}")
                lines += self.source_lines(algo)
        elif self.eta_s is not None:
            lines.append(f"[sweep]   probe {self.steps_per_s:,.0f} steps/s per trial → ETA ≈ "
                         f"{hms(self.eta_s)} without pruning")
        return "\n".join(lines)

    def source_lines(self, algo: str) -> list[str]:
        """Where ``algo``'s unit costs come from, env by env (none without a probe)."""
        parts: list[str] = []
        spread: dict[tuple[str, int], list[str]] = {}
        for (a, env, delay), src in self.sources.items():
            if a != algo:
                continue
            if src.kind == MEASURED:
                parts.append(f"measured {env} Δ={delay} (probe {src.seconds:.1f} s)")
            elif src.kind == CACHED:
                parts.append(f"cached {env} Δ={delay} (probed {_age(src.seconds)} ago)")
            else:
                spread.setdefault((src.env, src.delay), []).append(f"{env} Δ={delay}")
        parts += [f"extrapolated from {env} Δ={delay} by input width: {', '.join(targets)}"
                  for (env, delay), targets in spread.items()]
        return [f"[sweep]       {'; '.join(parts)}"] if parts else []


def _age(seconds: float) -> str:
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if seconds >= 2 * size:
            return f"{seconds / size:.0f} {unit}"
    return f"{seconds:.0f} s"


def epsilon_lines(resolved: ResolvedSweep) -> list[str]:
    """The race's ε of every task (env, Δ, p; the algorithms of a task share it) and where
    it comes from (:func:`adrl.sweep.scale.epsilon_text`); none without the race."""
    if resolved.spec.race is None:
        return []
    from adrl.sweep.scale import epsilon_text

    tasks = {(g.env, g.delay, g.noise): g for g in resolved.spec.groups}
    out = []
    for (env, delay, noise), group in tasks.items():
        rg = resolved[group.key]
        settings = rg.race
        assert settings is not None  # spec.race is set
        fraction = settings.epsilon_fraction
        refs = rg.references if fraction is not None else None
        out.append(f"[sweep]   ε {env} Δ={delay} p={noise:g}: "
                   f"{epsilon_text(settings.epsilon, fraction, refs)}")
    return out


PLAN_PROBE_S = 30.0
"""Wall seconds the plan's probes take together at most, give or take the building of each
probe's trial: every algorithm the cache lacks gets an equal share of what is left, at least
:data:`PROBE_FLOOR_S`. With the spec's imports and the simulation, ``--plan-only`` prints
within a minute on a 2-core machine for every shipped spec and profile (``make bench``)."""
PROBE_FLOOR_S = 2.0
MEASURED, CACHED, EXTRAPOLATED = "measured", "cached", "extrapolated"

GroupKey = tuple[str, str, int]
"""(algo, env, Δ): the groups a rate is kept for (:func:`adrl.sweep.cost.model.rate_for`)."""


@dataclass(frozen=True)
class Source:
    """Where a group's unit costs come from: ``kind`` measured now, cached (by an earlier
    plan on this machine) or extrapolated by the width law from the group (``env``, ``delay``)
    of the same algorithm; ``seconds``: the probe's wall seconds, or the cache entry's age."""

    kind: str
    env: str
    delay: int
    seconds: float = math.nan


def make_plan(spec: SweepSpec, workers: int, probe: bool = True, probe_steps: int = 300,
              cache: ProbeCache | None = None, budget_s: float = PLAN_PROBE_S,
              wall: Callable[[], float] = time.perf_counter) -> Plan:
    """Count the sweep and (optionally) price each (algo, env, Δ) for its ETA.

    The ETA is each algorithm's whole run, phase by phase (:mod:`adrl.work`): its trials'
    unit counts (pure, from the spec) times seconds per unit. Those come, per group, from the
    probe cache (:class:`ProbeCache`), else from a probe of the algorithm's first group
    (:func:`~adrl.sweep.cost.probe.probe_costs`, the only impure step, within a share of
    ``budget_s``) when the cache holds none of its groups, else by the width law from the
    algorithm's nearest measured or cached group (:func:`extrapolated`). ``plan.sources`` says
    which is which.
    """
    trials = sum(spec.samples(g) for g in spec.groups)
    seed_runs = trials * len(spec.seeds)
    env_steps = seed_runs * spec.budget.total_steps
    # A trial runs its seed block as one batched agent on one worker: the probe times such a
    # block, and a trial of all the spec's seeds costs len(seeds) / len(block) of its runs.
    if not probe:
        return Plan(len(spec.groups), trials, seed_runs, env_steps, workers)
    cache = ProbeCache(cache_path()) if cache is None else cache
    costs: dict[GroupKey, dict[str, float]] = {}
    sources: dict[GroupKey, Source] = {}
    firsts: dict[str, Group] = {}
    for g in spec.groups:
        firsts.setdefault(g.algo, g)
        hit = cache.get(probe_key(spec, g))
        if hit is not None and group_key(g) not in costs:
            costs[group_key(g)], age = hit
            sources[group_key(g)] = Source(CACHED, g.env, g.delay, age)
    todo = [algo for algo in spec.algos if not any(k[0] == algo for k in costs)]
    t0 = wall()
    for i, algo in enumerate(todo):
        share = max(PROBE_FLOOR_S, (budget_s - (wall() - t0)) / (len(todo) - i))
        g, t = firsts[algo], wall()
        measured = probe_costs(spec, probe_steps, algo=algo, budget_s=share)
        costs[group_key(g)] = dict(measured)
        sources[group_key(g)] = Source(MEASURED, g.env, g.delay, wall() - t)
        cache.put(probe_key(spec, g), measured)
    cache.save()
    for g in spec.groups:
        if group_key(g) not in costs:
            basis = nearest(g, [x for x in spec.groups if group_key(x) in sources
                                and sources[group_key(x)].kind != EXTRAPOLATED])
            costs[group_key(g)] = extrapolated(costs[group_key(basis)], g, basis)
            sources[group_key(g)] = Source(EXTRAPOLATED, basis.env, basis.delay)
    phases = {algo: sweep_seconds(spec, algo, {}, by_group=costs) for algo in spec.algos}
    rates: dict[Any, float] = {}  # per algorithm, its whole runs' env steps per second of a
    for algo, seconds in phases.items():  # trial; per (algo, env, Δ), its block's
        runs = sum(spec.samples(g) for g in spec.groups if g.algo == algo) * len(spec.seeds)
        total = sum(seconds.values())
        rates[algo] = runs * spec.budget.total_steps / total if total > 0 else math.nan
    for g in spec.groups:
        config = spec.trial_config(g, g.aux_delays[-1], spec.seeds[0])
        block_s = sum(work_seconds(trial_work(config), costs[group_key(g)]).values())
        rates[group_key(g)] = (len(probe_block(spec)) * config.total_steps / block_s
                               if block_s > 0 else math.nan)
    work = sum(sum(seconds.values()) for seconds in phases.values())
    return Plan(len(spec.groups), trials, seed_runs, env_steps, workers,
                rates[spec.algos[0]], rates, work, phases, sources, cache.path)


def group_key(group: Group) -> GroupKey:
    return (group.algo, group.env, group.delay)


def nearest(group: Group, bases: Sequence[Group]) -> Group:
    """The basis of ``group``'s extrapolation: of ``bases``, the same algorithm's group on the
    same env if any, else the one whose input width is nearest (ties in spec order)."""
    from adrl.sweep.cost.model import width_factor

    same = [b for b in bases if b.algo == group.algo]
    return min(same, key=lambda b: (b.env != group.env, abs(math.log(width_factor(
        group.algo, group.env, group.delay, b.env, b.delay)))))


def extrapolated(costs: Mapping[str, float], group: Group, basis: Group) -> dict[str, float]:
    """``basis``'s unit costs carried to ``group`` by the width law
    (:func:`adrl.sweep.cost.model.width_factor`: a step costs ∝ input width + W0), every kind
    alike, as :func:`adrl.sweep.cost.model.model_rates` spreads a rate; the random agent's
    alone are carried unchanged (it has no network: :func:`~adrl.sweep.cost.model.reference_rate`
    does not scale it either)."""
    from adrl.sweep.cost.model import width_factor

    f = 1.0 if group.algo == "random" else width_factor(group.algo, group.env, group.delay,
                                                         basis.env, basis.delay)
    return {kind: c / f for kind, c in costs.items()}


def sweep_seconds(spec: SweepSpec, algo: str, costs: Mapping[str, float],
                  by_group: Mapping[GroupKey, Mapping[str, float]] | None = None
                  ) -> dict[str, float]:
    """One worker's seconds per unit kind for every trial of ``algo`` at its full budget
    (pure): each group's samples × its seed blocks × its trial's work (:func:`trial_work`,
    evaluation included) × the probe's ``costs`` (seconds per unit of one block), or the
    group's own in ``by_group``."""
    blocks = len(spec.seeds) / len(probe_block(spec))
    out: dict[str, float] = {}
    for g in spec.groups:
        if g.algo != algo:
            continue
        config = spec.trial_config(g, g.aux_delays[-1], spec.seeds[0])
        own = (by_group or {}).get(group_key(g), costs)
        for kind, s in work_seconds(trial_work(config), own).items():
            out[kind] = out.get(kind, 0.0) + spec.samples(g) * blocks * s
    return out
