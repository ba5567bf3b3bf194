"""The plan's ETA against measured runs, one per algorithm family (issue 23, "Honest ETAs").

For each case: the plan's probe (:func:`adrl.sweep.cost.probe.probe_costs`) times the unit costs of
the spec's first candidate; the ETA model predicts the seconds of env steps 1 … S of one seed
block (its units of work up to S, :func:`adrl.work.trial_work`, evaluation included); then the
same block really trains S steps with the spec's evaluation schedule, timed. S covers ≥ 10 %
of the budget and at least one DAgger fit / KL phase / a few evaluations where the algorithm
has them. Target: predicted / measured within [0.75, 1.25] for every case. The old ETA
(``S`` steps at the probe's learning-step rate alone) is printed next to it.

Times are process CPU seconds, the probe's unit (:func:`~adrl.sweep.cost.probe.probe_costs`: a
trial owns a core, so its CPU seconds are its wall seconds there); the run's wall seconds and
the 1-minute load average are printed too: on this shared machine wall time also measures the
other tenants, and CPU time drifts with them as well (±30 % between 1000-step stretches of
one run), so the costs are the mean of a probe before the run and one after it. One
process, one torch thread.

Pass case names to run a subset: ``python benchmarks/bench_eta.py dida vdpo``.
"""

from __future__ import annotations

import os
import sys
import time
from typing import Any, NamedTuple

LOW, HIGH = 0.75, 1.25


class Case(NamedTuple):
    """One family's check: a spec (its first candidate is probed and run) and S.

    (A NamedTuple, not a dataclass: benchmarks/run.py loads this file without registering it
    in ``sys.modules``, which a dataclass's string annotations need.)
    """

    name: str
    spec: dict[str, Any]
    measured_steps: int


def _spec(name: str, algo: str, env: str, delay: int, total: int, interval: int,
          episodes: int, seeds: int, hparams: dict[str, Any], **extra: Any) -> dict[str, Any]:
    return {"name": name, "algo": algo, "envs": [env], "delays": [delay], "profile": "quick",
            "profiles": {"quick": {"total_steps": total, "eval_interval": interval,
                                   "eval_episodes": episodes, "seeds": seeds,
                                   "hparams": hparams}}, **extra}


SMALL = {"hidden": [64, 64], "batch_size": 128}  # the SAC family's networks here

CASES = (
    # Tabular: the toy spec's quick profile (200k, eval every 10k × 10 episodes), 10 %. Its
    # steps get cheaper as the tables fill (fewer ties to break): later steps cost less.
    Case("ad-ql", _spec("eta-toy", "ad-ql", "toy-tradeoff", 5, 200_000, 10_000, 10, 3, {},
                        aux_delays=[3]), 20_000),
    # DQN: the Acrobot spec's quick profile (100k, warm-up 5k, eval every 10k × 5), 20 %.
    Case("ad-dqn", _spec("eta-acrobot", "ad-dqn", "Acrobot-v1", 10, 100_000, 10_000, 5, 2,
                         {"learning_starts": 5000, "eps_decay_steps": 50_000},
                         aux_delays=[3], noises=[0.1], action_encoding="index"), 20_000),
    # SAC: a 20k budget with a 1k warm-up, eval every 1k × 2; 20 %. Smaller networks than the
    # default (256, 256) keep the six cases within minutes (at the default an a-sac step of a
    # 2-seed block costs ~30 ms here; the ETA was as close: 0.90).
    Case("a-sac", _spec("eta-sac", "a-sac", "Pendulum-v1", 3, 20_000, 1000, 2, 2,
                        {"learning_starts": 1000, **SMALL}), 4000),
    # DC/AC: Δ = 3 actor passes per update; same budget, 20 %.
    Case("dcac", _spec("eta-dcac", "dcac", "Pendulum-v1", 3, 20_000, 1000, 2, 2,
                       {"learning_starts": 1000, **SMALL}), 4000),
    # DIDA: T_E = 2k of 20k; fits every 1k steps, 10 passes each (the fits' growth shows):
    # 30 % holds the expert's 1k learning steps and 4 fits (5,625 imitation steps).
    Case("dida", _spec("eta-dida", "dida", "Pendulum-v1", 3, 20_000, 1000, 2, 2,
                       {"learning_starts": 1000, "expert_fraction": 0.1,
                        "imitation_epochs": 10, **SMALL}), 6000),
    # VDPO: a smaller transformer (E = 64, 2 blocks); KL phases of 1000 steps at 1k, 2k, 3k:
    # 15 % holds 3 of them (one inside the probe's learning window).
    Case("vdpo", _spec("eta-vdpo", "vdpo", "Pendulum-v1", 3, 20_000, 1000, 2, 2,
                       {"learning_starts": 1000, "embedding_dim": 64, "n_layers": 2, **SMALL}),
         3000),
)


def _hms(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def check(case: Case) -> bool:
    """Probe, predict S steps, run S steps; print the figures; whether the ratio is met."""
    from adrl.sweep.cost.plan import sweep_seconds
    from adrl.sweep.cost.probe import probe_block, probe_costs
    from adrl.sweep.spec import parse_spec
    from adrl.trial import Trial
    from adrl.work import LEARN, trial_work, work_seconds

    spec = parse_spec(case.spec)
    group = spec.groups[0]
    config = spec.trial_config(group, group.aux_delays[-1], spec.seeds[0])
    block = probe_block(spec)
    load0 = os.getloadavg()[0]
    t0 = time.process_time()
    before = probe_costs(spec)
    probe_s = time.process_time() - t0

    trial = Trial(config, block, spec.device)
    cpu0, wall0 = time.process_time(), time.perf_counter()
    try:
        trial.run(stop_at=case.measured_steps)
    finally:
        trial.close()
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    load1 = os.getloadavg()[0]
    # The machine's load drifts over a run: a second probe after it, and their mean.
    after = probe_costs(spec)
    costs = {k: (before[k] + after[k]) / 2 for k in before}
    predicted = work_seconds(trial_work(config, case.measured_steps), costs)
    one = [sum(work_seconds(trial_work(config, case.measured_steps), c).values())
           for c in (before, after)]
    full = sweep_seconds(spec, group.algo, costs)
    old = case.measured_steps * costs[LEARN]  # the old probe: S steps at the learning rate

    total = sum(predicted.values())
    ratio = total / cpu
    ok = LOW <= ratio <= HIGH
    share = 100 * case.measured_steps / config.total_steps
    print(f"{case.name}: {config.env} Δ={config.delay}, {len(block)} seeds, budget "
          f"{config.total_steps:,}, measured {case.measured_steps:,} steps ({share:.0f} %)  "
          f"[1-min load {load0:.1f}→{load1:.1f} on {os.cpu_count()} cores]")
    print("  probe: " + ", ".join(f"{k} {1e3 * v:.3f} ms" for k, v in costs.items())
          + f"  (mean of two probes of {probe_s:.1f} s CPU)")
    print("  predicted: " + ", ".join(f"{k} {v:.1f} s" for k, v in predicted.items() if v)
          + f" = {total:.1f} s (probe before the run {one[0]:.1f} s, after {one[1]:.1f} s)")
    print(f"  measured {cpu:.1f} s CPU ({wall:.1f} s wall): ratio {ratio:.2f} "
          f"{'ok' if ok else 'MISSED'} (old ETA {old:.1f} s, ratio {old / cpu:.2f})")
    print(f"  whole budget, one candidate's {len(spec.seeds)} seeds: "
          f"{_hms(sum(full.values()) / spec.samples(group))} = "
          + ", ".join(f"{k} {_hms(v / spec.samples(group))}" for k, v in
                      sorted(full.items(), key=lambda kv: -kv[1])), flush=True)
    return ok


def main(names: list[str] | None = None) -> bool:
    import torch

    torch.set_num_threads(1)
    cases = [c for c in CASES if not names or c.name in names]
    results = [check(c) for c in cases]
    print(f"ETA within [{LOW}, {HIGH}] of the measured run: {sum(results)}/{len(results)}")
    return all(results)


if __name__ == "__main__":
    sys.exit(0 if main(sys.argv[1:]) else 1)
