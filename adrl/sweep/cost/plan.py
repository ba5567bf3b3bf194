"""The plan printed before a sweep starts: trials, env steps, and an ETA from a probe of each
algorithm's unit costs times the units of work of its whole runs (:mod:`adrl.work`)."""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from adrl.sweep.cost.probe_cache import CACHE_ENV, ProbeCache, cache_path, machine, versions
from adrl.sweep.spec import Group, SweepSpec
from adrl.work import (
    EVAL,
    LEARN,
    ROLLOUT,
    WARMUP,
    Work,
    algo_work,
    hms,
    minus,
    trial_work,
    work_seconds,
)

if TYPE_CHECKING:
    from adrl.config import TrialConfig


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
            block's rate (:func:`adrl.sweep.cost.schedule.rate_for` reads both); empty without a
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

    def describe(self, spec: SweepSpec) -> str:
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
            *epsilon_lines(spec),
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


def epsilon_lines(spec: SweepSpec) -> list[str]:
    """The race's ε of every task (env, Δ, p; the algorithms of a task share it) and where
    it comes from (:func:`adrl.sweep.scale.epsilon_text`); none without the race."""
    if spec.race is None:
        return []
    from adrl.sweep.scale import epsilon_text

    tasks = {(g.env, g.delay, g.noise): g for g in spec.groups}
    out = []
    for (env, delay, noise), group in tasks.items():
        settings = spec.race_for(group)
        fraction = settings.epsilon_fraction
        refs = spec.references_for(group) if fraction is not None else None
        out.append(f"[sweep]   ε {env} Δ={delay} p={noise:g}: "
                   f"{epsilon_text(settings.epsilon, fraction, refs)}")
    return out


PROBE_MIN_S = 3.0
"""The least CPU seconds of the probe's learning window (a cheap learner runs more steps),
unless its time box (:data:`LEARN_SHARE` of the probe's budget) ends it first."""
PLAN_PROBE_S = 30.0
"""Wall seconds the plan's probes take together at most, give or take the building of each
probe's trial: every algorithm the cache lacks gets an equal share of what is left, at least
:data:`PROBE_FLOOR_S`. With the spec's imports and the simulation, ``--plan-only`` prints
within a minute on a 2-core machine for every shipped spec and profile (``make bench``)."""
PROBE_FLOOR_S = 2.0
PROBE_S = 20.0
"""One probe's default wall budget (:func:`probe_costs` called on its own: the ETA benchmark)."""
PROBE_WARMUP = 500
"""The probe's warm-up steps at most (twice the batch at least): a warm-up step's cost does
not depend on how many come before it, and a long warm-up (10k steps for DC/AC and BPQL) would
spend the whole budget on it."""
LEARN_SHARE, BURST_SHARE = 0.55, 0.8
"""The probe's time boxes, as fractions of its budget from its start: the learning window
ends at 55 % (after 3 learning steps at least), the bursts at 80 %, evaluation at 100 %."""
MIN_LEARN, MIN_ACTS = 3, 20
MEASURED, CACHED, EXTRAPOLATED = "measured", "cached", "extrapolated"

GroupKey = tuple[str, str, int]
"""(algo, env, Δ): the groups a rate is kept for (:func:`adrl.sweep.cost.schedule.rate_for`)."""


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
    (:func:`probe_costs`, the only impure step, within a share of ``budget_s``) when the cache
    holds none of its groups, else by the width law from the algorithm's nearest measured or
    cached group (:func:`extrapolated`). ``plan.sources`` says which is which.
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
    from adrl.sweep.cost.schedule import width_factor

    same = [b for b in bases if b.algo == group.algo]
    return min(same, key=lambda b: (b.env != group.env, abs(math.log(width_factor(
        group.algo, group.env, group.delay, b.env, b.delay)))))


def extrapolated(costs: Mapping[str, float], group: Group, basis: Group) -> dict[str, float]:
    """``basis``'s unit costs carried to ``group`` by the width law
    (:func:`adrl.sweep.cost.schedule.width_factor`: a step costs ∝ input width + W0), every kind
    alike, as :func:`adrl.sweep.cost.schedule.model_rates` spreads a rate; the random agent's
    alone are carried unchanged (it has no network: :func:`~adrl.sweep.cost.schedule.reference_rate`
    does not scale it either)."""
    from adrl.sweep.cost.schedule import width_factor

    f = 1.0 if group.algo == "random" else width_factor(group.algo, group.env, group.delay,
                                                         basis.env, basis.delay)
    return {kind: c / f for kind, c in costs.items()}


def probe_block(spec: SweepSpec) -> tuple[int, ...]:
    """The seeds of the block the probe runs: the race's first block (``seeds_min`` seeds)
    or, without the race, all the spec's seeds."""
    return tuple(spec.seeds[:spec.race.seeds_min] if spec.race is not None else spec.seeds)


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


@dataclass(frozen=True)
class Probe:
    """One probe: ``costs`` (seconds per unit of each kind), its learning window's steps, how
    many of them were timed, and whether its time box cut the evaluation short."""

    costs: dict[str, float]
    window: tuple[int, int]
    timed: int
    eval_cut: bool


def probe_costs(spec: SweepSpec, steps: int = 300, algo: str | None = None,
                budget_s: float = PROBE_S) -> dict[str, float]:
    """CPU seconds per unit of each kind of work (:mod:`adrl.work`) of one seed block of the
    first candidate (of ``algo``'s first group, when given), within about ``budget_s`` wall
    seconds (:func:`probe`)."""
    return probe(spec, steps, algo, budget_s).costs


def probe(spec: SweepSpec, steps: int = 300, algo: str | None = None,
          budget_s: float = PROBE_S, cpu: Callable[[], float] = time.process_time,
          wall: Callable[[], float] = time.perf_counter) -> Probe:
    """:func:`probe_costs`, with what its windows did.

    Process CPU time, not wall time: a trial has a core to itself (one torch thread; as many
    workers as cores), and the driver that probes may share its core with anything, so CPU
    seconds are the wall seconds the trial will take, without the probe's neighbours' load.
    The windows are bounded by ``wall`` time (:data:`LEARN_SHARE`): a probe ends in about
    ``budget_s`` whatever a step costs (VDPO's belief steps cost seconds).

    A throw-away trial with the spec's own budget (an algorithm may schedule by it: DIDA's
    expert phase is a fraction of it) and a warm-up of at most :data:`PROBE_WARMUP` steps runs
    the warm-up, then learning steps (``steps`` of them and at least :data:`PROBE_MIN_S` CPU
    seconds, a cheap learner's first hundreds being unrepresentative, or until its time box)
    up to the first step that is not one learning step alone (a KL phase, DIDA's end of T_E),
    timing both; then times a few units of each burst kind the agent's module offers
    (``work_probes``: DIDA's imitation steps, VDPO's KL steps) and evaluation episodes
    (``min(eval_episodes, 3)`` of them), whose act calls also cost the roll-out steps that
    update nothing; an evaluation its time box cuts is priced at the env's episode limit. The
    learning cost is the mean over the later half of the window. Costs are of the untrained
    agent: a policy that later ends episodes sooner (Acrobot) makes evaluation cheaper than
    this. Nothing of it reaches a result: the trial is the probe's own.
    """
    from adrl.algos import ALGOS
    from adrl.trial import Trial

    start = wall()
    group = next(g for g in spec.groups if algo is None or g.algo == algo)
    base = spec.trial_config(group, group.aux_delays[-1], spec.seeds[0])
    total = spec.budget.total_steps
    config, lo, stop = _probe_window(base.replace(eval_interval=total, eval_episodes=1),
                                     steps)

    def agent_work(n: int) -> Work:
        return algo_work(config.algo, config.hparams, total, n)

    trial = Trial(config, probe_block(spec), spec.device)
    marks: dict[int, float] = {}  # env step → when it ended (1, lo, and every step after lo)
    learn_end = start + LEARN_SHARE * budget_s

    class _Enough(Exception):
        pass

    class _Clock:
        def update(self, step: int, last: object) -> None:
            if step == 1 or step >= lo:
                marks[step] = now = cpu()
                if step >= lo + MIN_LEARN and (
                        (step >= lo + steps and now - marks[lo] >= PROBE_MIN_S)
                        or wall() >= learn_end):
                    raise _Enough

        def close(self) -> None:
            pass

    costs: dict[str, float] = {}
    cut = False
    try:
        try:
            trial.run(None, _Clock(), stop_at=stop)
        except _Enough:
            pass
        probes = getattr(ALGOS[base.algo].load(), "work_probes", None)
        units = probes(trial.agent, trial.replay) if probes else {}
        for i, (kind, unit) in enumerate(units.items()):
            left = (start + BURST_SHARE * budget_s - wall()) / (len(units) - i)
            costs[kind] = _time_calls(unit, budget_s=max(0.05 * budget_s, left),
                                      clock=cpu, wall=wall)
        costs[EVAL], costs[ROLLOUT], cut = _time_eval(
            trial, min(spec.budget.eval_episodes, 3),
            max(start + budget_s, wall() + 0.05 * budget_s), cpu, wall)
    finally:
        trial.close()
    # The warm-up window (1, lo] holds only warm-up steps (no burst precedes learning).
    if lo > 1 and 1 in marks and lo in marks:
        costs[WARMUP] = (marks[lo] - marks[1]) / minus(agent_work(lo), agent_work(1))[WARMUP]
    # The learning window's later half (mid, last]: its steps that are one learning step and
    # nothing else. The first half settles (allocator, optimiser state; a tabular learner's
    # ties, dearer while its table is blank).
    last = max(marks)
    mid = lo + (last - lo) // 2
    pure, seconds = 0, 0.0
    before = agent_work(mid)
    for step in range(mid + 1, last + 1):
        now = agent_work(step)
        if step in marks and step - 1 in marks and _only_learning(minus(now, before)):
            pure += 1
            seconds += marks[step] - marks[step - 1]
        before = now
    costs[LEARN] = seconds / pure if pure else math.nan
    # A warm-up too short to time (0 or 1 step) costs at most a learning step.
    costs.setdefault(WARMUP, costs[LEARN])
    return Probe(costs, (lo, last), pure, cut)


def _probe_window(config: TrialConfig, steps: int) -> tuple[TrialConfig, int, int]:
    """The probe's trial config (its warm-up cut to :data:`PROBE_WARMUP` steps, or moved a
    step where its first learning step would hold a burst) and its learning window (lo, stop]:
    steps that are one learning step alone, ``steps × 100`` at most."""
    import dataclasses

    hp, total = config.hparams, config.total_steps
    starts = getattr(hp, "learning_starts", None)
    if starts is not None:
        starts = min(starts, max(PROBE_WARMUP, 2 * int(getattr(hp, "batch_size", 1))))
    for shift in range(3):
        if starts is not None:
            config = config.replace(hparams=dataclasses.replace(hp, learning_starts=starts
                                                                 + shift))
        whole = algo_work(config.algo, config.hparams, total)
        lo = min(max(whole.get(WARMUP, 0), 1), total)
        stop = _learning_end(config, lo, min(total, lo + steps * 100))
        if stop - lo >= MIN_LEARN or starts is None:
            break
    return config, lo, stop


def _learning_end(config: TrialConfig, lo: int, hi: int) -> int:
    """The last step n ≤ ``hi`` such that steps lo+1 … n are one learning step each and nothing
    else (the counts are cumulative, so this bisects)."""
    def work(n: int) -> Work:
        return algo_work(config.algo, config.hparams, config.total_steps, n)

    base = work(lo)

    def pure(n: int) -> bool:
        units = minus(work(n), base)
        return units.get(LEARN, 0) == n - lo and all(
            v == 0 for k, v in units.items() if k != LEARN)

    if pure(hi):
        return hi
    good, bad = lo, hi
    while bad - good > 1:
        mid = (good + bad) // 2
        good, bad = (mid, bad) if pure(mid) else (good, mid)
    return good


def _time_eval(trial: Any, episodes: int, end: float, cpu: Callable[[], float],
               wall: Callable[[], float]) -> tuple[float, float, bool]:
    """Seconds per evaluation episode and per act call of ``episodes`` episodes, cut at
    ``wall`` time ``end`` (after :data:`MIN_ACTS` acts at least): a cut episode is priced at
    the env's episode limit (an untrained policy mostly runs to it). Whether it was cut."""
    from adrl.envs.check import EPISODE_CAP

    agent, acts = trial.agent, 0
    act = agent.act

    class _Enough(Exception):
        pass

    def timed_act(*args: Any, **kwargs: Any) -> Any:
        nonlocal acts
        if acts >= MIN_ACTS and wall() >= end:
            raise _Enough
        acts += 1
        return act(*args, **kwargs)

    agent.act = timed_act
    t0 = cpu()
    try:
        seconds, n = trial.time_evaluation(episodes)
        return seconds / episodes, seconds / max(n, 1), False
    except _Enough:
        per_act = (cpu() - t0) / max(acts, 1)
        env = trial.eval_envs[0]
        limit = getattr(getattr(env, "spec", None), "max_episode_steps", None) or EPISODE_CAP
        return per_act * limit, per_act, True
    finally:
        del agent.act


def probe_throughput(spec: SweepSpec, steps: int = 300, algo: str | None = None) -> float:
    """Env steps per second (summed over the probe block's seeds) of one block's whole run
    of the first candidate (of ``algo``'s first group), as :func:`probe_costs` predicts it:
    warm-up, learning, bursts and evaluation included."""
    costs = probe_costs(spec, steps, algo)
    group = next(g for g in spec.groups if algo is None or g.algo == algo)
    config = spec.trial_config(group, group.aux_delays[-1], spec.seeds[0])
    seconds = sum(work_seconds(trial_work(config), costs).values())
    return len(probe_block(spec)) * config.total_steps / seconds if seconds > 0 else math.nan


def _only_learning(units: Mapping[str, int]) -> bool:
    """Whether one env step's units are one learning step and nothing else."""
    return units.get(LEARN) == 1 and all(n == 0 for k, n in units.items() if k != LEARN)


def _time_calls(unit: Callable[[], object], warm: int = 3, calls: int = 20,
                budget_s: float = 2.0, clock: Callable[[], float] = time.process_time,
                wall: Callable[[], float] = time.perf_counter) -> float:
    """Mean CPU seconds of ``unit()``, after up to ``warm`` untimed calls (allocator,
    optimiser state; one at least), over ``calls`` calls or as many as ``budget_s`` wall
    seconds allow (one timed call at least)."""
    t_wall = wall()
    unit()
    for _ in range(warm - 1):
        if wall() - t_wall >= budget_s / 2:
            break
        unit()
    t0 = clock()
    n = 0
    while n < calls and (n == 0 or wall() - t_wall < budget_s):
        unit()
        n += 1
    return (clock() - t0) / n


def probe_key(spec: SweepSpec, group: Group) -> str:
    """The cache key of ``group``'s probe: (algo, env, Δ, block size, machine) and a digest
    of everything else its costs may depend on (the candidate, hyper-parameters, noise, env
    arguments, device; torch's and Python's versions), but not the budget's length."""
    config = spec.trial_config(group, group.aux_delays[-1], spec.seeds[0]).to_dict()
    for k in ("seed", "total_steps", "eval_interval", "eval_episodes"):
        config.pop(k, None)
    config["versions"] = versions()
    digest = hashlib.sha256(json.dumps(config, sort_keys=True, default=str).encode())
    return (f"{group.algo} | {group.env} | Δ={group.delay} | block={len(probe_block(spec))} "
            f"| {machine()} | {digest.hexdigest()[:16]}")
