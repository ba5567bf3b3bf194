"""Sweep efficiency (issue: the sweep service): pruning vs the full grid, Ray overhead, CPU use.

On a toy-MDP grid (AD-QL on toy-tradeoff, Δ=5, Δτ ∈ 0..4, 3 seeds) the full, unpruned
answer is computed first, then the same grid with the Optuna pruner. Targets:

  * the pruned sweep picks the same Δτ_best as the full grid;
  * it spends at most half the full grid's env steps.

Figures (not targets): Ray's per-trial overhead — sweep wall × workers minus the trials' own
wall time, per trial (actor start-up, scheduling, checkpoint upload, idle workers at the end)
— and CPU utilisation of the workers: the trainables' process CPU seconds over
workers × sweep wall. ``BENCH_SWEEP_STEPS`` / ``BENCH_SWEEP_PRUNER`` / ``BENCH_SWEEP_WARMUP``
change the budget, the pruner and its warm-up fraction (default successive-halving: it
compares running candidates with each other, so it can stop them before any has finished).
"""

from __future__ import annotations

import io
import os
import tempfile
import time
from pathlib import Path

from adrl.sweep.runner import SweepOutcome, run_sweep
from adrl.sweep.spec import parse_spec

WORKERS = 2
STEPS = int(os.environ.get("BENCH_SWEEP_STEPS", "20000"))
PRUNER = os.environ.get("BENCH_SWEEP_PRUNER", "successive-halving")
WARMUP = float(os.environ.get("BENCH_SWEEP_WARMUP", "0"))


def grid(pruner: str) -> dict:
    return {
        "name": f"bench-{pruner}", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
        "profile": "quick",
        "profiles": {"quick": {"total_steps": STEPS, "eval_interval": STEPS // 8,
                               "eval_episodes": 5, "seeds": 3}},
        "pruner": {"type": pruner,
                   **({"warmup": WARMUP} if WARMUP and pruner != "none" else {})},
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


def main() -> bool:
    root = Path(tempfile.mkdtemp(prefix="adrl-bench-sweep-"))
    results = {}
    for pruner in ("none", PRUNER):
        t0 = time.perf_counter()
        out = run_sweep(parse_spec(grid(pruner)), root / pruner, workers=WORKERS, probe=False,
                        stream=io.StringIO())
        results[pruner] = out
        print(f"{pruner:>20}: {time.perf_counter() - t0:6.1f} s", flush=True)
    full, pruned = results["none"], results[PRUNER]
    key = next(iter(full.best))
    same = full.best[key] == pruned.best.get(key)
    interval = STEPS // 8
    ratio = env_steps(pruned, in_flight=interval) / env_steps(full)
    print(f"{'':>20}  {'full grid':>12} {'pruned':>12}")
    print(f"{'Δτ_best':>20}  {full.best[key]!s:>12} {pruned.best.get(key)!s:>12}")
    print(f"{'env steps reported':>20}  {env_steps(full):>12,} {env_steps(pruned):>12,}")
    print(f"{'+ interval in flight':>20}  {env_steps(full):>12,} "
          f"{env_steps(pruned, in_flight=interval):>12,}   ratio {ratio:.2f} (target <= 0.50)")
    finals = (full.table[full.table["step"] == STEPS].groupby("aux_delay")["return_mean"]
              .mean().round(1).to_dict())
    print(f"{'final return / Δτ':>20}  {finals}")
    states = pruned.table.groupby("aux_delay")["trial_state"].first().to_dict()
    print(f"{'pruned run states':>20}  {states}")
    for name, out in (("full grid", full), ("pruned", pruned)):
        f = figures(out)
        print(f"{name:>20}: wall {f['wall_s']:.1f} s, Ray overhead {f['overhead_per_trial_s']:.1f}"
              f" s/trial, CPU utilisation {100 * f['cpu_util']:.0f}% of {WORKERS} workers "
              f"(trial-busy {100 * f['busy_util']:.0f}%)")
    ok = same and ratio <= 0.5
    print(f"targets {'met' if ok else 'MISSED'}: same Δτ_best={same}, steps ratio {ratio:.2f}")
    return ok


if __name__ == "__main__":
    raise SystemExit(0 if main() else 1)
