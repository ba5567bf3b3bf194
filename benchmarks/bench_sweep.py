"""Sweep efficiency (issue: the sweep service): pruning vs the full grid, Ray overhead, CPU use.

On a toy-MDP grid (AD-QL on toy-tradeoff, Δ=5, Δτ ∈ 0..4, 3 seeds, 200k steps: the budget at
which the tabular learners rank Δτ ≥ 3 first, docs/tabular.md) the full, unpruned answer is
computed first, then the same grid with the Optuna pruner. Targets:

  * the pruned sweep picks the same Δτ_best as the full grid;
  * it spends at most half the full grid's env steps (pruned trials charged one extra
    evaluation interval for the training in flight when they are stopped).

With Δτ=0 never pruned and the winner run to the end, 2 of the 5 candidates cost the full
budget: the floor is 0.40 and the three losers share the remaining 0.10 (each stopped by
≈ budget / 6, in flight included). The run prints that floor next to the measured ratio,
and what 8 other pruner settings would have done on the full grid's curves
(:func:`replay`, seconds).

Figures (not targets): Ray's per-trial overhead — sweep wall × workers minus the trials' own
wall time, per trial (actor start-up, scheduling, checkpoint upload, idle workers at the end)
— and CPU utilisation of the workers: the trainables' process CPU seconds over
workers × sweep wall. The budget, evaluation schedule (every budget / 20 steps, 10 episodes)
and pruner are those of ``sweeps/toy.yaml``'s ``quick`` profile; ``BENCH_SWEEP_STEPS`` changes
the budget, ``BENCH_SWEEP_PRUNER`` the pruner: a name or a JSON object of the spec's
``pruner`` key, e.g. ``'{"type": "percentile", "percentile": 75, "warmup": 0.4}'``.
"""

from __future__ import annotations

import heapq
import io
import itertools
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import optuna
import pandas as pd
import yaml
from optuna.distributions import CategoricalDistribution
from ray.tune.schedulers import TrialScheduler

from adrl.sweep.pruning import OptunaPruningScheduler, TuneGridSampler, make_pruner
from adrl.sweep.runner import SweepOutcome, run_sweep
from adrl.sweep.spec import Budget, parse_spec

WORKERS = 2
STEPS = int(os.environ.get("BENCH_SWEEP_STEPS", "200000"))
INTERVAL = STEPS // 20
CANDIDATES = 5
# By default the shipped toy design's pruner (sweeps/toy.yaml).
PRUNER_DEFAULT = yaml.safe_load(
    (Path(__file__).resolve().parents[1] / "sweeps" / "toy.yaml").read_text())["pruner"]
_P = os.environ.get("BENCH_SWEEP_PRUNER", "").strip()
PRUNER: dict[str, Any] = (json.loads(_P) if _P.startswith("{") else {"type": _P}) if _P else \
    PRUNER_DEFAULT


def grid(pruner: dict[str, Any]) -> dict:
    return {
        "name": f"bench-{pruner['type']}", "algo": "ad-ql", "envs": ["toy-tradeoff"],
        "delays": [5], "profile": "quick",
        "profiles": {"quick": {"total_steps": STEPS, "eval_interval": INTERVAL,
                               "eval_episodes": 10, "seeds": 3}},
        "pruner": pruner,
    }


def env_steps(out: SweepOutcome, in_flight: int = 0) -> int:
    """Training env steps spent: each (trial, seed)'s last reported step.

    A pruned trial may train up to one more evaluation interval before Tune ends it (results
    are reported asynchronously); ``in_flight`` adds that interval to every pruned trial,
    which gives an upper bound.
    """
    t = out.table
    last = t.groupby(["tune_trial_id", "seed"]).agg(step=("step", "max"),
                                                     state=("trial_state", "first"))
    extra = (last["state"] == "PRUNED") * in_flight
    return int((last["step"] + extra).clip(upper=STEPS).sum())


def figures(out: SweepOutcome) -> dict[str, float]:
    stats = out.trial_stats.values()
    busy = sum(s["wall_s"] for s in stats)
    cpu = sum(s["cpu_s"] for s in stats)
    n = max(len(out.trial_stats), 1)
    return {
        "wall_s": out.wall_s,
        "overhead_per_trial_s": (out.wall_s * WORKERS - busy) / n,
        "cpu_util": cpu / (WORKERS * out.wall_s),
        "busy_util": busy / (WORKERS * out.wall_s),
    }


# Pruners replayed offline on the full grid's curves (see `replay`).
REPLAYED: list[dict[str, Any]] = [
    {"type": "median", "warmup": 0.25}, {"type": "median", "warmup": 0.5},
    {"type": "percentile", "percentile": 75.0, "warmup": 0.25},
    {"type": "percentile", "percentile": 75.0, "warmup": 0.4},
    {"type": "successive-halving", "min_resource": STEPS // 8, "reduction_factor": 2},
    {"type": "successive-halving", "min_resource": STEPS // 8, "reduction_factor": 3},
    {"type": "successive-halving", "min_resource": STEPS // 4, "reduction_factor": 3},
    {"type": "hyperband", "min_resource": STEPS // 8, "reduction_factor": 3},
]


def replay(table: pd.DataFrame, pruner: dict[str, Any], study_name: str) -> tuple[int, float]:
    """What ``pruner`` would have done on the full grid's measured curves.

    The seed-mean curves are fed through the sweep's own :class:`OptunaPruningScheduler`
    in the order of a 2-worker sweep at equal speed (candidates in the grid sampler's order,
    the Δτ=0 reference first and first on ties), each pruned candidate charged one interval
    in flight. It isolates the pruning rule from Ray's timing and costs seconds, so a
    single full grid can rate many pruners; the real pruned sweep checks it. ``study_name``
    should be the group key, as in the sweep: Hyperband assigns brackets by hashing it.

    Returns:
        (Δτ_best among the completed candidates, env steps / full grid's).
    """
    curves = table.groupby(["aux_delay", "step"])["return_mean"].mean()
    value = {(int(d), int(s)): float(v) for (d, s), v in curves.items()}
    cands = sorted({d for d, _ in value})
    args = {k: v for k, v in pruner.items() if k != "type"}
    sched = OptunaPruningScheduler(None, make_pruner(  # type: ignore[arg-type]
        pruner["type"], args, Budget("quick", total_steps=STEPS, eval_interval=INTERVAL,
                                           eval_episodes=1)), STEPS)
    study = optuna.create_study(direction="maximize", study_name=study_name,
                                sampler=TuneGridSampler({"aux_delay": cands}, seed=0))
    dist = {"aux_delay": CategoricalDistribution(cands)}
    trials: dict[int, Any] = {}
    cost: dict[int, int] = {}
    events: list[tuple[int, int, int, int, int]] = []
    order = itertools.count()

    def start(t0: int) -> None:
        if len(trials) == len(cands):
            return
        trial = study.ask(dist)
        d = int(trial.params["aux_delay"])
        trials[d] = trial
        for s in range(INTERVAL, STEPS + 1, INTERVAL):
            heapq.heappush(events, (t0 + s, d != 0, next(order), d, s))

    for _ in range(WORKERS):
        start(0)
    while events:
        t, _, _, d, s = heapq.heappop(events)
        if d in cost:
            continue
        v = value[(d, s)]
        verdict = sched.decide(study, trials[d]._trial_id, {"aux_delay": d}, v, s, key=str(d))
        if s >= STEPS:
            study.tell(trials[d], v)
            cost[d] = STEPS
            start(t)
        elif verdict == TrialScheduler.STOP:
            study.tell(trials[d], state=optuna.trial.TrialState.PRUNED)
            cost[d] = min(s + INTERVAL, STEPS)
            start(t + INTERVAL)
    done = {d: value[(d, STEPS)] for d, c in cost.items() if c == STEPS}
    return max(done, key=lambda d: done[d]), sum(cost.values()) / (STEPS * len(cands))


def main() -> bool:
    with tempfile.TemporaryDirectory(prefix="adrl-bench-sweep-",
                                     ignore_cleanup_errors=True) as tmp:
        return measure(Path(tmp))


def measure(root: Path) -> bool:
    """Full grid, then the pruned sweep, under ``root``; prints the figures."""
    print(f"toy-tradeoff Δ=5, AD-QL, Δτ 0..4 × 3 seeds, {STEPS:,} steps, eval every "
          f"{INTERVAL:,}; pruner {json.dumps(PRUNER)}", flush=True)
    results = {}
    for name, pruner in (("full grid", {"type": "none"}), ("pruned", PRUNER)):
        t0 = time.perf_counter()
        results[name] = run_sweep(parse_spec(grid(pruner)), root / name.replace(" ", "-"),
                                  workers=WORKERS, probe=False, stream=io.StringIO())
        print(f"{name:>20}: {time.perf_counter() - t0:6.1f} s", flush=True)
    full, pruned = results["full grid"], results["pruned"]
    key = next(iter(full.best))
    same = full.best[key] == pruned.best.get(key)
    ratio = env_steps(pruned, in_flight=INTERVAL) / env_steps(full)
    print(f"{'':>20}  {'full grid':>12} {'pruned':>12}")
    print(f"{'Δτ_best':>20}  {full.best[key]!s:>12} {pruned.best.get(key)!s:>12}")
    print(f"{'env steps reported':>20}  {env_steps(full):>12,} {env_steps(pruned):>12,}")
    print(f"{'+ interval in flight':>20}  {env_steps(full):>12,} "
          f"{env_steps(pruned, in_flight=INTERVAL):>12,}   ratio {ratio:.2f} (target <= 0.50; "
          f"floor {2 / CANDIDATES:.2f} with Δτ=0 and the winner complete)")
    for name, out in results.items():
        finals = (out.table[out.table["step"] == STEPS].groupby("aux_delay")["return_mean"]
                  .mean().round(1).to_dict())
        print(f"{'final return / Δτ':>20}  {name}: {finals}")
    t = pruned.table
    stops = t.groupby("aux_delay").agg(state=("trial_state", "first"), step=("step", "max"))
    print(f"{'pruned run':>20}  " + ", ".join(
        f"Δτ={d}: {r.state} at {r.step // 1000}k" for d, r in stops.iterrows()))
    for name, out in results.items():
        f = figures(out)
        print(f"{name:>20}: wall {f['wall_s']:.1f} s, Ray overhead {f['overhead_per_trial_s']:.1f}"
              f" s/trial, CPU utilisation {100 * f['cpu_util']:.0f}% of {WORKERS} workers "
              f"(trial-busy {100 * f['busy_util']:.0f}%)")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    print(f"replayed on the full grid's curves (Δτ_best {full.best[key]}):")
    for pr in REPLAYED:
        best, r = replay(full.table, pr, key)
        print(f"{json.dumps(pr):>70}: Δτ_best {best}, steps ratio {r:.2f}")
    ok = same and ratio <= 0.5
    print(f"targets {'met' if ok else 'MISSED'}: same Δτ_best={same}, steps ratio {ratio:.2f}")
    return ok


if __name__ == "__main__":
    raise SystemExit(0 if main() else 1)
