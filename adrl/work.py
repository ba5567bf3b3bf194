"""What a run costs, counted in units of work: the plan's ETA model (issue 23, "Honest ETAs").

A run's time is not ``total_steps`` times one step's: its env steps come in phases of very
different cost (uniform warm-up vs gradient steps), some algorithms add bursts of work that
are not env steps at all (DIDA's imitation steps after each DAgger iteration, which grow with
the data set; VDPO's KL phases), and evaluation episodes are run on top. So each algorithm
declares, next to the schedule it runs, how many *units* of each kind a run does
(``work_schedule(hparams, total_steps, steps)`` in its module, counting env steps 1 … steps of
a run of budget ``total_steps``); the plan's probe times each kind briefly, and the ETA is
Σ units × seconds per unit (:func:`work_seconds`).

On config's floor (docs/architecture.md): the agents count with it, and it reads only the
registry (a count never needs torch; a torch agent's module is imported only to ask it).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

# The unit kinds. Env steps are split by what happens in them; the others are not env steps.
WARMUP = "warm-up steps"  # env steps before learning starts: act (uniform / ε = 1), no update
LEARN = "learning steps"  # env steps with the algorithm's regular per-step update
ROLLOUT = "roll-out steps"  # env steps acting with a learned policy, no update (DAgger)
IMITATION = "imitation steps"  # DIDA: one optimiser step of π_D on B rows
KL = "KL steps"  # VDPO: one optimiser step of π_D's head on L_KL
EVAL = "eval episodes"  # one evaluation episode of the block (the trial's schedule)
KINDS = (WARMUP, LEARN, ROLLOUT, IMITATION, KL, EVAL)

Work = dict[str, int]
"""Units of work per kind (only the kinds an algorithm does; a missing kind is 0)."""


def hms(seconds: float) -> str:
    """A duration as h:mm:ss, rounded to the second (the plan's ETAs, the progress line)."""
    s = max(0, round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def is_eval_step(step: int, eval_interval: int, total_steps: int) -> bool:
    """Whether the trial evaluates after env step ``step`` (1-based): every ``eval_interval``
    steps and at the budget's end (:meth:`adrl.trial.Trial.run` asks this)."""
    return step % eval_interval == 0 or step == total_steps


def evaluations(steps: int, eval_interval: int, total_steps: int) -> int:
    """How many evaluations env steps 1 … ``steps`` of a run end with (:func:`is_eval_step`)."""
    steps = min(steps, total_steps)
    last = 1 if steps == total_steps and total_steps % eval_interval else 0
    return steps // eval_interval + last


def split_warmup(warmup: int, steps: int) -> Work:
    """Env steps 1 … ``steps`` of a run whose first ``warmup`` steps learn nothing."""
    w = min(max(warmup, 0), steps)
    return {WARMUP: w, LEARN: steps - w}


def algo_work(algo: str, hparams: Any, total_steps: int, steps: int | None = None) -> Work:
    """The agent's own work (no evaluation) over env steps 1 … ``steps`` (default: the
    whole budget) of ``algo`` with ``hparams``: its module's ``work_schedule``, or, for a
    module without one, every step a learning step after ``learning_starts`` ones (if any).
    """
    from adrl.algos import ALGOS

    steps = total_steps if steps is None else min(steps, total_steps)
    schedule = getattr(ALGOS[algo].load(), "work_schedule", None)
    if schedule is None:
        return split_warmup(int(getattr(hparams, "learning_starts", 0)), steps)
    out: Work = schedule(hparams, total_steps, steps)
    return out


def trial_work(config: Any, steps: int | None = None) -> Work:
    """A trial block's work over env steps 1 … ``steps`` (default: all): the agent's
    (:func:`algo_work`) and its evaluation episodes (twice as many with ``eval_delay =
    "random"``, whose side evaluation runs as many again)."""
    total = config.total_steps
    steps = total if steps is None else min(steps, total)
    work = algo_work(config.algo, config.hparams, total, steps)
    per_eval = config.eval_episodes * (2 if config.eval_delay == "random" else 1)
    work[EVAL] = evaluations(steps, config.eval_interval, total) * per_eval
    return work


def minus(after: Mapping[str, int], before: Mapping[str, int]) -> Work:
    """The units done between two counts (``after`` − ``before``, kind by kind)."""
    return {k: after.get(k, 0) - before.get(k, 0) for k in {*after, *before}}


def work_seconds(work: Mapping[str, int], costs: Mapping[str, float]) -> dict[str, float]:
    """Seconds per kind: units × seconds per unit (a kind with no units costs nothing).

    Raises:
        KeyError: a kind with units has no cost (the probe did not time it: names it).
    """
    out = {}
    for kind, n in work.items():
        if n <= 0:
            continue
        if kind not in costs:
            raise KeyError(f"no probe cost for {kind!r} ({n} units)")
        out[kind] = n * costs[kind]
    return out
