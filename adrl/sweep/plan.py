"""The plan printed before a sweep starts: trials, env steps, and an ETA from a probe of each
algorithm's unit costs times the units of work of its whole runs (:mod:`adrl.work`)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from adrl.sweep.spec import SweepSpec
from adrl.work import (
    EVAL,
    LEARN,
    ROLLOUT,
    WARMUP,
    Work,
    algo_work,
    minus,
    trial_work,
    work_seconds,
)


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
            and a random one differ by orders of magnitude); empty without a probe.
        work_s: one worker's seconds for every trial's full budget, or None.
        phases: per algorithm, ``work_s``'s share per unit kind of work (:mod:`adrl.work`:
            warm-up, learning, imitation, KL steps, evaluation …); empty without a probe.
    """

    groups: int
    trials: int
    seed_runs: int
    env_steps: int
    workers: int
    steps_per_s: float | None = None
    rates: dict[str, float] = field(default_factory=dict)
    work_s: float | None = None
    phases: dict[str, dict[str, float]] = field(default_factory=dict)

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
            lines.append(f"[sweep]   ETA ≈ {_hms(self.eta_s)} without pruning (probed unit "
                         f"costs × each run's units of work; one worker's share below)")
            for algo, seconds in self.phases.items():
                parts = ", ".join(f"{kind} {_hms(s)}" for kind, s in
                                  sorted(seconds.items(), key=lambda kv: -kv[1]))
                lines.append(f"[sweep]     {algo}: {_hms(sum(seconds.values()))} "
                             f"({self.rates[algo]:,.0f} steps/s per trial) = {parts}")
        elif self.eta_s is not None:
            lines.append(f"[sweep]   probe {self.steps_per_s:,.0f} steps/s per trial → ETA ≈ "
                         f"{_hms(self.eta_s)} without pruning")
        return "\n".join(lines)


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
"""The least CPU seconds of the probe's learning window (a cheap learner runs more steps)."""


def make_plan(spec: SweepSpec, workers: int, probe: bool = True,
              probe_steps: int = 300) -> Plan:
    """Count the sweep and (optionally) probe each algorithm's unit costs for its ETA.

    The ETA is each algorithm's whole run, phase by phase (:mod:`adrl.work`): its trials'
    unit counts (pure, from the spec) times the seconds per unit that :func:`probe_costs`
    measured on its first candidate (the only impure step).
    """
    trials = sum(spec.samples(g) for g in spec.groups)
    seed_runs = trials * len(spec.seeds)
    env_steps = seed_runs * spec.budget.total_steps
    # A trial runs its seed block as one batched agent on one worker: the probe times such a
    # block, and a trial of all the spec's seeds costs len(seeds) / len(block) of its runs.
    if not probe:
        return Plan(len(spec.groups), trials, seed_runs, env_steps, workers)
    phases = {algo: sweep_seconds(spec, algo, probe_costs(spec, probe_steps, algo=algo))
              for algo in spec.algos}
    rates = {}  # per algorithm, its whole runs' env steps per second of one trial
    for algo, seconds in phases.items():
        runs = sum(spec.samples(g) for g in spec.groups if g.algo == algo) * len(spec.seeds)
        total = sum(seconds.values())
        rates[algo] = runs * spec.budget.total_steps / total if total > 0 else math.nan
    work = sum(sum(seconds.values()) for seconds in phases.values())
    return Plan(len(spec.groups), trials, seed_runs, env_steps, workers,
                rates[spec.algos[0]], rates, work, phases)


def probe_block(spec: SweepSpec) -> tuple[int, ...]:
    """The seeds of the block the probe runs: the race's first block (``seeds_min`` seeds)
    or, without the race, all the spec's seeds."""
    return tuple(spec.seeds[:spec.race.seeds_min] if spec.race is not None else spec.seeds)


def sweep_seconds(spec: SweepSpec, algo: str, costs: Mapping[str, float]
                  ) -> dict[str, float]:
    """One worker's seconds per unit kind for every trial of ``algo`` at its full budget
    (pure): each group's samples × its seed blocks × its trial's work (:func:`trial_work`,
    evaluation included) × the probe's ``costs`` (seconds per unit of one block)."""
    blocks = len(spec.seeds) / len(probe_block(spec))
    out: dict[str, float] = {}
    for g in spec.groups:
        if g.algo != algo:
            continue
        config = spec.trial_config(g, g.aux_delays[-1], spec.seeds[0])
        for kind, s in work_seconds(trial_work(config), costs).items():
            out[kind] = out.get(kind, 0.0) + spec.samples(g) * blocks * s
    return out


def probe_costs(spec: SweepSpec, steps: int = 300, algo: str | None = None
                ) -> dict[str, float]:
    """CPU seconds per unit of each kind of work (:mod:`adrl.work`) of one seed block of the
    first candidate (of ``algo``'s first group, when given).

    Process CPU time, not wall time: a trial has a core to itself (one torch thread; as many
    workers as cores), and the driver that probes may share its core with anything, so CPU
    seconds are the wall seconds the trial will take, without the probe's neighbours' load.

    Runs the warm-up, then learning steps (``steps`` of them and at least
    :data:`PROBE_MIN_S` seconds: a cheap learner's first hundreds are unrepresentative) of a
    trial with the spec's own budget (an algorithm may schedule by it: DIDA's expert phase is
    a fraction of it), stopped there, timing both; then times a few units of each burst kind
    the agent's module offers (``work_probes``: DIDA's imitation steps, VDPO's KL steps) and
    evaluation episodes (``min(eval_episodes, 3)`` of them), whose act calls also cost the
    roll-out steps that update nothing. The learning cost is the mean over the later half of
    the window of the steps that the schedule says are one learning step and nothing else (a
    step ending a KL phase is left out; a DQN step without a gradient step is in: the mean is
    over both). Costs are of the untrained agent: a
    policy that later ends episodes sooner (Acrobot) makes evaluation cheaper than this.
    """
    from adrl.algos import ALGOS
    from adrl.trial import Trial

    group = next(g for g in spec.groups if algo is None or g.algo == algo)
    base = spec.trial_config(group, group.aux_delays[-1], spec.seeds[0])
    total = spec.budget.total_steps

    def agent_work(n: int) -> Work:
        return algo_work(base.algo, base.hparams, total, n)

    whole = agent_work(total)
    warm = whole.get(WARMUP, 0)
    # Learning steps follow the warm-up without a gap (DIDA's end at T_E, where its roll-outs
    # start): the window stays within them. The time box below ends it sooner.
    stop = min(total, warm + whole.get(LEARN, 0), warm + steps * 100)
    lo = min(max(warm, 1), stop)
    config = base.replace(eval_interval=total, eval_episodes=1)
    block = probe_block(spec)
    trial = Trial(config, block, spec.device)
    marks: dict[int, float] = {}  # env step → when it ended (1, lo, and every step after lo)

    class _Enough(Exception):
        pass

    class _Clock:
        def update(self, step: int, last: object) -> None:
            if step == 1 or step >= lo:
                marks[step] = now = time.process_time()
                if step >= lo + steps and now - marks[lo] >= PROBE_MIN_S:
                    raise _Enough

        def close(self) -> None:
            pass

    costs: dict[str, float] = {}
    try:
        try:
            trial.run(None, _Clock(), stop_at=stop)  # type: ignore[arg-type]
        except _Enough:
            pass
        probes = getattr(ALGOS[base.algo].load(), "work_probes", None)
        for kind, unit in (probes(trial.agent, trial.replay) if probes else {}).items():
            costs[kind] = _time_calls(unit)
        episodes = min(spec.budget.eval_episodes, 3)
        seconds, acts = trial.time_evaluation(episodes)
        costs[EVAL] = seconds / episodes
        costs[ROLLOUT] = seconds / max(acts, 1)
    finally:
        trial.close()
    # The warm-up window (1, lo] holds only warm-up steps (no burst precedes learning).
    if lo > 1 and 1 in marks and lo in marks:
        costs[WARMUP] = (marks[lo] - marks[1]) / minus(agent_work(lo), agent_work(1))[WARMUP]
    # The learning window's later half (mid, last]: its steps that are one learning step and
    # nothing else. The first half settles (allocator, optimiser state; a tabular learner's
    # ties, dearer while its table is blank); a step that ends with a burst (VDPO's first KL
    # phase falls in it by default) is left out: its burst is costed on its own, above.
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
    return costs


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
                budget_s: float = 2.0) -> float:
    """Mean CPU seconds of ``unit()``, after ``warm`` untimed calls (allocator, optimiser
    state), over ``calls`` calls or as many as ``budget_s`` allows (at least one)."""
    for _ in range(warm):
        unit()
    t0 = time.process_time()
    n = 0
    while n < calls and (n == 0 or time.process_time() - t0 < budget_s):
        unit()
        n += 1
    return (time.process_time() - t0) / n


def _hms(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"
