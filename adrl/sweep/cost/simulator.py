"""How long a sweep takes on N workers, and how busy it keeps them: a simulator of the rounds
(pure; no Ray), which only ``adrl sweep --plan-only`` (:func:`plan_lines`) and
``benchmarks/bench_schedule.py`` run.

:func:`simulate` is a discrete-event replay of a sweep's scheduling on stored or synthetic curves
(:func:`table_curves`, :func:`synthetic`), each segment costing what the cost model says
(:mod:`adrl.sweep.cost.model`: :func:`~adrl.sweep.cost.model.rate_for` of the rates it is fed,
e.g. :func:`~adrl.sweep.cost.model.model_rates`). The race's decisions are the real ones: every
round asks :func:`adrl.sweep.decide.race.run_race` (with ``spec.race_for(group)``) what to train
next, on the curves revealed so far, exactly as the runner does on its results table. Two
schedulers:

- ``"per-group"`` — the runner's rounds (:mod:`adrl.sweep.run.rounds`): each group's next round
  starts as soon as its own segments have ended; ready segments (of all groups) go to free
  workers longest first (:func:`~adrl.sweep.cost.model.longest_first`). Without the race, every
  group's trials are ready at once.
- ``"barrier"`` — one global barrier per round, which the runner does not do (the baseline
  the per-group rounds are measured against): each race round is one Tune experiment over
  the pending segments of every unfinished group, in spec order, the next one starting when
  the slowest segment of all groups has ended. Without the race, the groups' Tune
  experiments run one after the other, as the runner runs a spec without the race.

It gives the makespan, the utilization (busy worker-seconds / (workers × makespan)), the
total work, the critical path (the group whose chain of rounds — each as long as its longest
segment — is longest; no scheduler beats it) and the lower bound max(critical path,
work / workers).

The model leaves out Ray's start-up, trial launch and checkpoint save/restore (issue 23 measures
them apart), evaluation time, and Optuna pruning (a pruned trial is charged its full budget).
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from adrl.results import eval_steps
from adrl.sweep.cost.model import Rates, longest_first, model_rates, rate_for, segments
from adrl.sweep.decide.race import Candidate, Curves, run_race
from adrl.sweep.spec import Group, SweepSpec
from adrl.work import hms

SCHEDULERS = ("barrier", "per-group")


# ---------------------------------------------------------------------------- curves
# A group's full returns (what a sweep would measure if it trained everything).
CurveSource = Callable[[SweepSpec, Group], Curves]


def synthetic(seed: int = 0, gap: float = 6.0, seed_sd: float = 3.0, pair_sd: float = 2.0,
              eval_sd: float = 0.5) -> CurveSource:
    """Synthetic full grids, deterministic from ``seed`` and the group's key.

    In units of the group's ε (1 where ε = 0): one candidate is best, every other trails it by
    a gap drawn uniformly from [0, ``gap``]; a seed's final score is its candidate's mean plus
    a seed effect shared by the candidates (sd ``seed_sd``: a paired test cancels it) plus its
    own (sd ``pair_sd``); each evaluation adds noise (sd ``eval_sd``) to a curve rising as
    √(step / budget) towards that score. Gaps up to 6 ε with a 2 ε pair spread give races that
    drop some candidates at the first look and keep seeding the close ones.
    """
    def make(spec: SweepSpec, group: Group) -> Curves:
        settings = spec.race_for(group)
        unit = settings.epsilon if settings is not None and settings.epsilon > 0 else 1.0
        rng = np.random.default_rng(zlib.crc32(f"{seed}:{group.key}".encode()))
        cands = list(group.aux_delays)
        steps = eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
        gaps = rng.uniform(0.0, gap, len(cands))
        gaps[rng.integers(len(cands))] = 0.0
        seed_fx = {s: rng.normal(0.0, seed_sd) for s in spec.seeds}
        progress = np.sqrt(np.asarray(steps, dtype=float) / steps[-1])
        out: dict[Candidate, dict[int, dict[int, float]]] = {}
        for c, g in zip(cands, gaps, strict=True):
            out[c] = {}
            for s in spec.seeds:
                final = -g + seed_fx[s] + rng.normal(0.0, pair_sd)
                noise = rng.normal(0.0, eval_sd, len(steps))
                out[c][s] = {int(t): float(unit * (final * p + e))
                             for t, p, e in zip(steps, progress, noise, strict=True)}
        return out

    return make


def table_curves(table: Any) -> CurveSource:
    """Stored curves from a results table (``adrl.results`` schema, or a fixture's
    ``aux_delay, seed, step, return_mean``): a group's rows when the table has the group
    columns (env, delay, noise, algo), else every row for every group. A missing Δτ (NaN) is
    the candidate ``None``."""
    from adrl.results import group_key

    df = table.drop_duplicates(
        [c for c in ("env", "delay", "noise", "algo", "aux_delay", "seed", "step")
         if c in table.columns], keep="last")
    by_group = all(c in df.columns for c in ("env", "delay", "noise", "algo"))

    def curves_of(rows: Any) -> Curves:
        out: dict[Candidate, dict[int, dict[int, float]]] = {}
        for aux, seed, step, ret in rows[["aux_delay", "seed", "step", "return_mean"]] \
                .itertuples(index=False):
            c = None if aux is None or (isinstance(aux, float) and math.isnan(aux)) \
                else int(aux)
            out.setdefault(c, {}).setdefault(int(seed), {})[int(step)] = float(ret)
        return out

    everything = None if by_group else curves_of(df)

    def make(spec: SweepSpec, group: Group) -> Curves:
        if everything is not None:
            return everything
        keys = [group_key(*r) for r in df[["env", "delay", "noise", "algo"]]
                .itertuples(index=False)]
        return curves_of(df[[k == group.key for k in keys]])

    return make


# ---------------------------------------------------------------------------- the simulator
@dataclass(frozen=True)
class Job:
    """One simulated segment: ``group``'s round ``round``, trained from ``began`` to ``ended``."""

    group: str
    round: int
    aux: Candidate
    block: int
    seeds: tuple[int, ...]
    start: int
    stop: int
    seconds: float
    began: float = math.nan
    ended: float = math.nan


@dataclass(frozen=True)
class CriticalPath:
    """The longest chain: ``group``'s rounds, each as long as its longest segment."""

    group: str
    rounds: tuple[float, ...]

    @property
    def seconds(self) -> float:
        return float(sum(self.rounds))


@dataclass(frozen=True)
class Simulation:
    """One simulated sweep.

    Attributes:
        scheduler: "barrier" or "per-group".
        workers: concurrent segments (one worker each).
        makespan: seconds from the first segment's start to the last one's end.
        work: busy worker-seconds (every segment's seconds; the same for both schedulers:
            the race's decisions do not depend on timing).
        critical_path: the group chain no scheduler can beat.
        full_grid: seconds every candidate would take on every seed at the full budget
            (``work / full_grid`` is the race's spend).
        jobs: every segment as scheduled, in start order.
    """

    scheduler: str
    workers: int
    makespan: float
    work: float
    critical_path: CriticalPath
    full_grid: float
    jobs: tuple[Job, ...] = field(repr=False, default=())

    @property
    def utilization(self) -> float:
        """Busy worker-seconds / (workers × makespan)."""
        return self.work / (self.workers * self.makespan) if self.makespan > 0 else 0.0

    @property
    def lower_bound(self) -> float:
        """max(critical path, work / workers): no scheduler finishes sooner."""
        return max(self.critical_path.seconds, self.work / self.workers)


class _GroupState:
    """One group's progress: the curves it has 'trained' so far and its rounds."""

    def __init__(self, spec: SweepSpec, group: Group, rates: Rates, source: Curves) -> None:
        self.spec, self.group, self.rates, self.source = spec, group, rates, source
        self.steps = eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
        self.settings = spec.race_for(group) if spec.race is not None else None
        self.seen: dict[Candidate, dict[int, dict[int, float]]] = {}
        self.rounds: list[float] = []  # the longest segment of each round
        self.outstanding = 0

    def next_round(self) -> list[Job]:
        """The segments of the group's next round ([] when it has finished)."""
        if self.settings is None:  # Optuna or no pruner: every candidate's trial, once
            if self.rounds:
                return []
            n = self.spec.samples(self.group)
            auxes = list(self.group.aux_delays)
            works = [(auxes[i % len(auxes)], 0, tuple(self.spec.seeds), 0, self.steps[-1])
                     for i in range(n)]
        else:
            res = run_race(self.settings, self.group.aux_delays, self.spec.seeds,
                           self.steps, self.seen)
            works = [(w.aux, w.block, w.seeds, w.start, w.stop)
                     for p in res.pending for w in segments(self.group, p)]
            for aux, _, seeds, _, stop in works:
                missing = [s for s in seeds if not all(
                    t in self.source.get(aux, {}).get(s, {}) for t in self.steps if t <= stop)]
                if missing:
                    raise ValueError(f"{self.group.key}: the race asks for Δτ={aux} seeds "
                                     f"{missing} up to step {stop}, which the curves lack")
        rate = self.rate()
        jobs = [Job(self.group.key, len(self.rounds), aux, block, seeds, start, stop,
                    (stop - start) * len(seeds) / rate)
                for aux, block, seeds, start, stop in works]
        if jobs:
            self.rounds.append(max(j.seconds for j in jobs))
        self.outstanding = len(jobs)
        return jobs

    def reveal(self, job: Job) -> None:
        """The job's evaluations, as the results table would hold them once it ends."""
        for s in job.seeds:
            src = self.source.get(job.aux, {}).get(s, {})
            got = self.seen.setdefault(job.aux, {}).setdefault(s, {})
            got.update({t: src[t] for t in self.steps if job.start < t <= job.stop})
        self.outstanding -= 1

    def rate(self) -> float:
        return rate_for(self.rates, self.group.algo, self.group.env, self.group.delay)

    def full_grid(self) -> float:
        rate = self.rate()
        n_seeds = self.settings.seeds_max if self.settings is not None else len(self.spec.seeds)
        return self.spec.samples(self.group) * n_seeds * self.steps[-1] / rate


def simulate(spec: SweepSpec, rates: Rates, workers: int, scheduler: str = "per-group",
             curves: CurveSource | None = None) -> Simulation:
    """Replay a sweep's scheduling on ``workers`` workers (module doc).

    Args:
        spec: the sweep; the race's settings per group come from ``spec.race_for``.
        rates: block rates per (algo, env) or per algo (:func:`~adrl.sweep.cost.model.rate_for`).
        workers: concurrent segments.
        scheduler: "barrier" (a global barrier per round, spec order) or "per-group"
            (each group on its own, ready segments longest first: the runner's).
        curves: a group's full returns, as :func:`synthetic` or :func:`table_curves` make
            them; default ``synthetic(0)``.

    Raises:
        ValueError: an unknown scheduler, fewer than one worker, or curves lacking what the
            race asks for.
    """
    if scheduler not in SCHEDULERS:
        raise ValueError(f"scheduler {scheduler!r}: one of {list(SCHEDULERS)}")
    if workers < 1:
        raise ValueError(f"workers={workers}: at least 1")
    make = curves or synthetic(0)
    states = [_GroupState(spec, g, rates, make(spec, g)) for g in spec.groups]
    run = _barrier if scheduler == "barrier" else _per_group
    done = run(states, workers, race=spec.race is not None)
    chains = [CriticalPath(s.group.key, tuple(s.rounds)) for s in states]
    # The longest chain; ties to the first group in spec order (max keeps the first).
    critical = max(chains, key=lambda c: c.seconds)
    makespan = max((j.ended for j in done), default=0.0)
    return Simulation(scheduler, workers, makespan, float(sum(j.seconds for j in done)),
                      critical, float(sum(s.full_grid() for s in states)),
                      tuple(sorted(done, key=lambda j: j.began)))


def list_schedule(jobs: Sequence[Job], workers: int, t0: float = 0.0) -> list[Job]:
    """Greedy list scheduling in the given order: each job goes to the worker that frees
    first (what Tune does with a grid of trials and ``max_concurrent_trials``)."""
    free = [t0] * workers
    heapq.heapify(free)
    out = []
    for job in jobs:
        began = heapq.heappop(free)
        out.append(_at(job, began))
        heapq.heappush(free, began + job.seconds)
    return out


def _at(job: Job, began: float) -> Job:
    return dataclasses.replace(job, began=began, ended=began + job.seconds)


def _barrier(states: list[_GroupState], workers: int, race: bool) -> list[Job]:
    done: list[Job] = []
    t = 0.0
    if not race:  # the runner without the race: one group's Tune experiment after the other
        for state in states:
            ran = list_schedule(state.next_round(), workers, t)
            t = max((j.ended for j in ran), default=t)
            done += ran
        return done
    open_ = list(states)
    while open_:
        batch: list[tuple[_GroupState, Job]] = []
        for state in list(open_):
            jobs = state.next_round()
            if not jobs:
                open_.remove(state)
            batch += [(state, j) for j in jobs]
        if not batch:
            break
        ran = list_schedule([j for _, j in batch], workers, t)
        for (state, _), job in zip(batch, ran, strict=True):
            state.reveal(job)
        t = max(j.ended for j in ran)  # the barrier: everybody waits for the slowest
        done += ran
    return done


def _per_group(states: list[_GroupState], workers: int, race: bool) -> list[Job]:
    del race  # a group without the race has one round: the same loop serves both
    done: list[Job] = []
    # Ready segments keyed (group index, round, position) = spec order, for stable ties.
    ready: list[tuple[tuple[int, int, int], Job]] = []
    running: list[tuple[float, int, int, Job]] = []  # (end, seq, group index, job)

    def release(gi: int) -> None:
        for pos, job in enumerate(states[gi].next_round()):
            ready.append(((gi, job.round, pos), job))

    for gi in range(len(states)):
        release(gi)
    t, free, seq = 0.0, workers, 0
    while ready or running:
        if ready and free:
            ready.sort(key=lambda r: r[0])
            order = longest_first(ready, lambda r: r[1].seconds)
            take, rest = order[:free], order[free:]
            for key, job in take:
                job = _at(job, t)
                heapq.heappush(running, (job.ended, seq, key[0], job))
                seq += 1
            free -= len(take)
            ready[:] = rest
            continue
        end = running[0][0]
        finished = []
        while running and running[0][0] == end:
            finished.append(heapq.heappop(running))
        t = end
        for _, _, gi, job in finished:
            free += 1
            states[gi].reveal(job)
            done.append(job)
        for gi in sorted({gi for _, _, gi, _ in finished}):
            if states[gi].outstanding == 0:
                release(gi)
    return done


# ---------------------------------------------------------------------------- the plan's lines
def plan_lines(spec: SweepSpec, workers: int, probed: Rates | None) -> list[str]:
    """A few lines for ``adrl sweep --plan-only --workers N``: the runner's scheduler and the
    other one simulated on synthetic curves (:func:`synthetic`, seed 0), at the plan's rates
    (:func:`~adrl.sweep.cost.model.model_rates`), or without a probe at the reference rates
    (:data:`adrl.sweep.cost.model.REFERENCE`)."""
    source = ("no probe: the reference rates of docs/sweep.md" if not probed else
              "the plan's rates per (algo, env, Δ)" if any(isinstance(k, tuple) for k in probed)
              else "probe rates, spread over envs by input width")
    rates = model_rates(spec, probed)
    missing = sorted({g.algo for g in spec.groups if (g.algo, g.env, g.delay) not in rates})
    if missing:
        return [f"[sweep]   not simulated: no probe rate and no reference rate for "
                f"{', '.join(missing)} (drop --no-probe)"]
    sims = {s: simulate(spec, rates, workers, s) for s in SCHEDULERS}
    bar, new = sims["barrier"], sims["per-group"]
    cp, _busy = new.critical_path, lambda x: f"{hms(x.makespan)}, {100 * x.utilization:.0f} % busy"
    runs = (f"the runner's per-group rounds, longest first {_busy(new)} · with one barrier "
            f"per round instead {_busy(bar)}" if spec.race is not None else
            f"the runner's groups one after the other {_busy(bar)} · all groups' trials at "
            f"once, longest first {_busy(new)}")
    return [
        f"[sweep]   simulated on {workers} worker(s) (synthetic curves; {source}):",
        f"[sweep]     {runs}",
        f"[sweep]     critical path {hms(cp.seconds)} ({cp.group}, {len(cp.rounds)} "
        f"round(s)); work {hms(new.work)} / {workers} → bound {hms(new.lower_bound)}",
    ]
