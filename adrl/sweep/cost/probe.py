"""The plan's probe: the CPU seconds per unit of each kind of work (:mod:`adrl.work`) of one
seed block, timed on a throw-away trial of the spec's first candidate (:func:`probe`), and the
key its costs are kept under between plans (:func:`probe_key`, :mod:`adrl.sweep.cost.probe_cache`).
The only impure part of the plan (:mod:`adrl.sweep.cost.plan`), which prices a sweep with them."""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from adrl.sweep.cost.probe_cache import machine, versions
from adrl.sweep.spec import Group, SweepSpec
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

if TYPE_CHECKING:
    from adrl.config import TrialConfig

PROBE_MIN_S = 3.0
"""The least CPU seconds of the probe's learning window (a cheap learner runs more steps),
unless its time box (:data:`LEARN_SHARE` of the probe's budget) ends it first."""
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


def probe_block(spec: SweepSpec) -> tuple[int, ...]:
    """The seeds of the block the probe runs: the race's first block (``seeds_min`` seeds)
    or, without the race, all the spec's seeds."""
    return tuple(spec.seeds[:spec.race.seeds_min] if spec.race is not None else spec.seeds)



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
