"""The plan printed before a sweep starts: trials, env steps, and an ETA from a probe."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from adrl.sweep.spec import SweepSpec


@dataclass(frozen=True)
class Plan:
    """What a sweep will cost at most (pruning only lowers it).

    Attributes:
        groups: (env, Δ, p, algo) groups = Optuna studies.
        trials: Tune trials (candidates) over all groups.
        seed_runs: trials × seeds (each seed a full run, trained within its trial's block).
        env_steps: seed_runs × total_steps (training steps; evaluation excluded).
        workers: concurrent trials.
        steps_per_s: measured training env steps per second of one trial, summed over its
            seeds (they share one CPU), or None.
        rates: per algorithm, that rate (a several-algorithm spec probes each: a DC/AC trial
            and a random one differ by orders of magnitude; a one-algorithm spec's is
            ``steps_per_s``); empty without a probe.
        work_s: one worker's seconds for every trial's full budget at those rates, or None.
    """

    groups: int
    trials: int
    seed_runs: int
    env_steps: int
    workers: int
    steps_per_s: float | None = None
    rates: dict[str, float] = field(default_factory=dict)
    work_s: float | None = None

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
        ]
        if self.eta_s is not None and len(self.rates) > 1:
            rates = ", ".join(f"{a} {r:,.0f}" for a, r in self.rates.items())
            lines.append(f"[sweep]   probe steps/s per trial: {rates} → ETA ≈ "
                         f"{_hms(self.eta_s)} without pruning")
        elif self.eta_s is not None:
            lines.append(f"[sweep]   probe {self.steps_per_s:,.0f} steps/s per trial → ETA ≈ "
                         f"{_hms(self.eta_s)} without pruning")
        return "\n".join(lines)


def make_plan(spec: SweepSpec, workers: int, probe: bool = True,
              probe_steps: int = 300) -> Plan:
    """Count the sweep and (optionally) time a short run of its first candidate."""
    trials = sum(spec.samples(g) for g in spec.groups)
    seed_runs = trials * len(spec.seeds)
    env_steps = seed_runs * spec.budget.total_steps
    # A trial runs its seed block as one batched agent on one worker: the probe times such a
    # block and reports env steps per second summed over its seeds, the unit of `env_steps`.
    if not probe:
        return Plan(len(spec.groups), trials, seed_runs, env_steps, workers)
    if len(spec.algos) == 1:
        rate = probe_throughput(spec, probe_steps)
        return Plan(len(spec.groups), trials, seed_runs, env_steps, workers, rate,
                    {spec.algos[0]: rate})
    rates = {algo: probe_throughput(spec, probe_steps, algo=algo) for algo in spec.algos}
    work = sum(spec.samples(g) * len(spec.seeds) * spec.budget.total_steps / rates[g.algo]
               for g in spec.groups)
    return Plan(len(spec.groups), trials, seed_runs, env_steps, workers,
                rates[spec.algos[0]], rates, work)


def probe_throughput(spec: SweepSpec, steps: int = 300, algo: str | None = None) -> float:
    """Training env steps per second (summed over the block's seeds) of the first
    candidate's first seed block (of ``algo``'s first group, when given), learning included.

    Runs ``learning_starts`` warm-up steps, then ``steps`` timed steps, of a trial with the
    spec's own budget (an algorithm may schedule by it: DIDA's expert phase is a fraction of
    it), stopped there; no evaluation. The block is the race's first one (``seeds_min``
    seeds) or, without the race, all the spec's seeds.
    """
    from adrl.trial import Trial

    group = next(g for g in spec.groups if algo is None or g.algo == algo)
    base = spec.trial_config(group, group.aux_delays[-1], spec.seeds[0])
    starts = int(getattr(base.hparams, "learning_starts", 0))
    total = spec.budget.total_steps
    stop = min(total, starts + steps)
    config = base.replace(eval_interval=total, eval_episodes=1)
    block = spec.seeds[:spec.race.seeds_min] if spec.race is not None else spec.seeds
    trial = Trial(config, block, spec.device)
    marks: list[tuple[int, float]] = []

    class _Clock:
        def update(self, step: int, last: object) -> None:
            if step in (starts, stop - 1) or (starts == 0 and step == 1):
                marks.append((step, time.perf_counter()))

        def close(self) -> None:
            pass

    try:
        trial.run(None, _Clock(), stop_at=stop)  # type: ignore[arg-type]
    finally:
        trial.close()
    if len(marks) < 2 or marks[-1][0] <= marks[0][0]:
        return float("nan")
    (s0, t0), (s1, t1) = marks[0], marks[-1]
    return len(block) * (s1 - s0) / max(t1 - t0, 1e-9)


def _hms(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"
