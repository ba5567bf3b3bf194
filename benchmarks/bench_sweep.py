"""Sweep efficiency (issue: the sweep service): pruning vs the full grid, Ray overhead, CPU use.

One study design (a ``sweeps/*.yaml`` spec at its ``quick`` profile, 2 workers) is swept twice:
first the full, unpruned grid, then the same grid with the spec's Optuna pruner. Targets:

  * the pruned sweep picks the same Δτ_best as the full grid;
  * it spends at most half the full grid's env steps (each pruned trial is charged one extra
    evaluation interval for the training in flight when it was stopped: an upper bound).

With Δτ=0 never pruned and the winner run to the end, 2 of the N candidates cost the full
budget (1 of N when Δτ=0 wins): that floor is printed next to the measured ratio. Both answers
are the report's (``adrl.report``): the highest IQM of the seeds' final returns, with every
candidate whose 95 % bootstrap interval overlaps the winner's listed as tied. A non-empty
tied set means the full grid's own answer depends on the seeds; the run says whether the
pruned pick is at least inside it.

The run then replays other pruner settings on the full grid's measured curves through the
sweep's own scheduler (:func:`replay`, seconds each), so one full grid rates many pruners.

Figures (not targets): Ray's per-trial overhead — sweep wall × workers minus the trials' own
wall time, per trial (actor start-up, scheduling, checkpoint upload, idle workers at the end)
— and CPU utilisation of the workers: the trainables' process CPU seconds over
workers × sweep wall.

Environment variables:
  BENCH_SWEEP_SPEC    the design: a spec name or path (default ``toy``; ``acrobot`` takes ~17 min).
  BENCH_SWEEP_PRUNER  a pruner name or a JSON object of the spec's ``pruner`` key, e.g.
                      ``'{"type": "peer", "patience": 2, "warmup": 0.2}'`` (default: the spec's).
  BENCH_SWEEP_STEPS   budget per run (the evaluation interval scales with it).
  BENCH_SWEEP_SEEDS   seeds, comma-separated (default: the profile's).
  BENCH_SWEEP_OUT     keep the sweep directories here; an existing full grid is reused.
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

import numpy as np
import optuna
import pandas as pd
import yaml
from optuna.distributions import CategoricalDistribution
from ray.tune.schedulers import TrialScheduler

from adrl.report.build import analyze_sweep
from adrl.results import read_table, results_path
from adrl.sweep.command import find_spec_file
from adrl.sweep.decide.pruners import make_pruner
from adrl.sweep.run.optuna_pruning import OptunaPruningScheduler, TuneGridSampler
from adrl.sweep.run.runner import SweepOutcome, run_sweep
from adrl.sweep.spec import Budget, SweepSpec, parse_spec

WORKERS = 2
SPEC = os.environ.get("BENCH_SWEEP_SPEC", "toy")
_P = os.environ.get("BENCH_SWEEP_PRUNER", "").strip()
STEPS = os.environ.get("BENCH_SWEEP_STEPS", "").strip()
SEEDS = os.environ.get("BENCH_SWEEP_SEEDS", "").strip()
OUT = os.environ.get("BENCH_SWEEP_OUT", "").strip()


def design(pruner: dict[str, Any] | None, name: str) -> SweepSpec:
    """The benchmark's spec: ``SPEC`` at its quick profile, with ``pruner`` (None: the spec's)."""
    raw = yaml.safe_load(find_spec_file(SPEC, None).read_text())
    raw["profile"] = "quick"
    quick = dict((raw.get("profiles") or {}).get("quick") or {})
    if STEPS:
        steps = int(STEPS)
        ratio = steps / int(quick.get("total_steps", steps))
        quick["total_steps"] = steps
        if "eval_interval" in quick:
            quick["eval_interval"] = max(1, round(int(quick["eval_interval"]) * ratio))
        raw.setdefault("profiles", {})["quick"] = quick
    if SEEDS:
        raw["seeds"] = [int(s) for s in SEEDS.split(",")]
    raw["name"] = name
    if pruner is not None:
        raw["pruner"] = pruner
    return parse_spec(raw)


def spec_pruner() -> dict[str, Any]:
    """``BENCH_SWEEP_PRUNER``, else the spec's own pruner (as validated by ``parse_spec``)."""
    if _P:
        return json.loads(_P) if _P.startswith("{") else {"type": _P}
    spec = design(None, "probe")
    return {"type": spec.pruner, **spec.pruner_args}


def env_steps(table: pd.DataFrame, interval: int, total: int, in_flight: bool = False) -> int:
    """Training env steps spent: each (trial, seed)'s last reported step.

    A pruned trial may train up to one more evaluation interval before Tune ends it (results
    are reported asynchronously); ``in_flight`` adds that interval to every pruned trial,
    which gives an upper bound.
    """
    last = table.groupby(["tune_trial_id", "seed"]).agg(step=("step", "max"),
                                                         state=("trial_state", "first"))
    pruned = (last["state"] == "PRUNED").to_numpy(dtype=bool)
    steps = last["step"].to_numpy(dtype=np.int64) + pruned * (interval if in_flight else 0)
    return int(np.minimum(steps, total).sum())


def answer(sweep_dir: Path) -> tuple[int | None, list[int]]:
    """A sweep's Δτ_best and the candidates its data cannot tell apart from it.

    Both come from the report's analysis (``adrl.report``: highest IQM of the seeds' final
    returns; tied = 95 % stratified-bootstrap intervals overlapping), so the benchmark judges
    with the same rule the user reads.
    """
    _, analysis, _ = analyze_sweep(sweep_dir)
    best = analysis.best_aux_delay
    if best.empty:
        return None, []
    row = best.iloc[0]
    return int(row["aux_delay_best"]), [int(d) for d in str(row["tied_with"]).split()]


def oracle_ratio(table: pd.DataFrame, budget: Budget, winner: int) -> float:
    """The least any score-based pruner could spend and still keep ``winner`` alive.

    A pruner that judges candidates by their current seed means cannot stop a candidate at a
    step where it scores at least as well as the winner without condemning the winner too.
    So each other candidate (Δτ=0 excepted: it always runs) costs at least up to its first
    evaluation strictly below the winner's, plus the interval in flight. Knowing the winner
    in advance makes this a lower bound, not an achievable pruner.
    """
    total, interval = budget.total_steps, budget.eval_interval
    curves = table.groupby(["aux_delay", "step"])["return_mean"].mean().unstack(0)
    cost = 0
    for d in curves.columns:
        if d in (0, winner):
            cost += total
            continue
        below = curves.index[curves[d] < curves[winner]]
        cost += min(int(below[0]) + interval, total) if len(below) else total
    return cost / (total * len(curves.columns))


def figures(out: SweepOutcome) -> dict[str, float]:
    trial_stats = out.trial_stats.values()
    busy = sum(s["wall_s"] for s in trial_stats)
    cpu = sum(s["cpu_s"] for s in trial_stats)
    n = max(len(out.trial_stats), 1)
    return {
        "wall_s": out.wall_s,
        "overhead_per_trial_s": (out.wall_s * WORKERS - busy) / n,
        "cpu_util": cpu / (WORKERS * out.wall_s),
        "busy_util": busy / (WORKERS * out.wall_s),
    }


def replayed(budget: Budget) -> list[dict[str, Any]]:
    """Pruner settings :func:`replay` rates on the full grid's curves."""
    out: list[dict[str, Any]] = []
    for warmup in (0.1, 0.2, 0.3, 0.5):
        out.append({"type": "median", "warmup": warmup})
        for patience in (1, 2, 3):
            out.append({"type": "peer", "warmup": warmup, "patience": patience})
    out += [
        {"type": "percentile", "percentile": 75.0, "warmup": 0.25},
        {"type": "successive-halving", "min_resource": budget.total_steps // 8,
         "reduction_factor": 2},
        {"type": "successive-halving", "min_resource": budget.total_steps // 4,
         "reduction_factor": 3},
        {"type": "hyperband", "min_resource": budget.total_steps // 8, "reduction_factor": 3},
    ]
    return out


def replay(table: pd.DataFrame, pruner: dict[str, Any], budget: Budget,
           study_name: str) -> tuple[int, float]:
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
    total, interval = budget.total_steps, budget.eval_interval
    curves = table.groupby(["aux_delay", "step"])["return_mean"].mean()
    value = {(int(d), int(s)): float(v) for (d, s), v in curves.items()}
    cands = sorted({d for d, _ in value})
    steps = sorted({s for _, s in value})
    args = {k: v for k, v in pruner.items() if k != "type"}
    sched = OptunaPruningScheduler(None, make_pruner(  # type: ignore[arg-type]
        pruner["type"], args, budget), total)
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
        for s in steps:
            heapq.heappush(events, (t0 + s, d != 0, next(order), d, s))

    for _ in range(WORKERS):
        start(0)
    while events:
        t, _, _, d, s = heapq.heappop(events)
        if d in cost:
            continue
        v = value[(d, s)]
        verdict = sched.decide(study, trials[d]._trial_id, {"aux_delay": d}, v, s, key=str(d))
        if s >= total:
            study.tell(trials[d], v)
            cost[d] = total
            start(t)
        elif verdict == TrialScheduler.STOP:
            study.tell(trials[d], state=optuna.trial.TrialState.PRUNED)
            cost[d] = min(s + interval, total)
            start(t + interval)
    done = {d: value[(d, total)] for d, c in cost.items() if c == total}
    return max(done, key=lambda d: done[d]), sum(cost.values()) / (total * len(cands))


def main() -> bool:
    if OUT:
        return measure(Path(OUT))
    with tempfile.TemporaryDirectory(prefix="adrl-bench-sweep-",
                                     ignore_cleanup_errors=True) as tmp:
        return measure(Path(tmp))


def _sweep(spec: SweepSpec, path: Path) -> tuple[pd.DataFrame, SweepOutcome | None]:
    """Run ``spec`` into ``path``; a finished sweep already there is read, not rerun."""
    if (path / "sweep.json").exists() and results_path(path).exists():
        table = read_table(results_path(path))
        n = table.groupby("tune_trial_id")["trial_state"].first()
        if len(n) == sum(len(g.aux_delays) for g in spec.groups) and \
                n.isin(["COMPLETE", "PRUNED", "FAILED"]).all():
            print(f"{spec.name:>22}: reusing the finished sweep in {path}", flush=True)
            return table, None
    t0 = time.perf_counter()
    out = run_sweep(spec, path, workers=WORKERS, probe=False, stream=io.StringIO())
    print(f"{spec.name:>22}: {time.perf_counter() - t0:6.1f} s", flush=True)
    return out.table, out


def measure(root: Path) -> bool:
    """Full grid, then the pruned sweep, under ``root``; prints the figures."""
    pruner = spec_pruner()
    full_spec = design({"type": "none"}, "bench-full")
    tag = "-".join(f"{k}{v}" for k, v in sorted(pruner.items()) if k != "type")
    pruned_spec = design(pruner, f"bench-{pruner['type']}{'-' + tag if tag else ''}")
    budget = full_spec.budget
    group = full_spec.groups[0]
    n_cands = len(group.aux_delays)
    print(f"{SPEC}: {group.env} Δ={group.delay} p={group.noise:g} {group.algo}, "
          f"Δτ {list(group.aux_delays)} × {len(full_spec.seeds)} seeds {list(full_spec.seeds)}, "
          f"{budget.total_steps:,} steps, eval every {budget.eval_interval:,}; "
          f"pruner {json.dumps(pruner)}", flush=True)
    full, full_out = _sweep(full_spec, root / "full-grid")
    pruned, pruned_out = _sweep(pruned_spec, root / pruned_spec.name)
    total, interval = budget.total_steps, budget.eval_interval
    best_full, tied = answer(root / "full-grid")
    best_pruned, _ = answer(root / pruned_spec.name)
    same = best_full == best_pruned
    spent_full = env_steps(full, interval, total)
    ratio = env_steps(pruned, interval, total, in_flight=True) / spent_full
    floor = (1 if best_full == 0 else 2) / n_cands
    print(f"{'':>22}  {'full grid':>12} {'pruned':>12}")
    print(f"{'Δτ_best':>22}  {best_full!s:>12} {best_pruned!s:>12}   full grid tied with "
          f"{tied or 'none'} (95 % intervals overlap); pruned pick "
          f"{'in' if best_pruned in [best_full, *tied] else 'NOT in'} the full grid's tied set")
    print(f"{'env steps reported':>22}  {spent_full:>12,} "
          f"{env_steps(pruned, interval, total):>12,}")
    print(f"{'+ interval in flight':>22}  {spent_full:>12,} "
          f"{env_steps(pruned, interval, total, in_flight=True):>12,}   ratio {ratio:.2f} "
          f"(target <= 0.50; floor {floor:.2f} with Δτ=0 and the winner complete)")
    if best_full is not None:
        print(f"{'oracle bound':>22}  {oracle_ratio(full, budget, best_full):.2f} of the full "
              f"grid: the least a score-based pruner that keeps Δτ={best_full} alive could spend")
    for name, table in (("full grid", full), ("pruned", pruned)):
        means = table[table["step"] == total].groupby("aux_delay")["return_mean"].mean()
        finals = {int(d): round(float(v), 1) for d, v in means.items()}
        print(f"{'final return / Δτ':>22}  {name}: {finals}")
    stops = pruned.groupby("aux_delay").agg(state=("trial_state", "first"), step=("step", "max"))
    print(f"{'pruned run':>22}  " + ", ".join(
        f"Δτ={d}: {r.state} at {r.step / 1000:g}k" for d, r in stops.iterrows()))
    for name, out in (("full grid", full_out), ("pruned", pruned_out)):
        if out is None:
            continue
        f = figures(out)
        print(f"{name:>22}: wall {f['wall_s']:.1f} s, Ray overhead {f['overhead_per_trial_s']:.1f}"
              f" s/trial, CPU utilisation {100 * f['cpu_util']:.0f}% of {WORKERS} workers "
              f"(trial-busy {100 * f['busy_util']:.0f}%)")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    key = group.key  # the study's name, as in the sweep (Hyperband hashes it)
    print(f"replayed on the full grid's curves (Δτ_best {best_full}):")
    for pr in replayed(budget):
        best, r = replay(full, pr, budget, key)
        print(f"{json.dumps(pr):>72}: Δτ_best {best}, steps ratio {r:.2f}")
    ok = same and ratio <= 0.5
    print(f"targets {'met' if ok else 'MISSED'}: same Δτ_best={same}, steps ratio {ratio:.2f}")
    return ok


if __name__ == "__main__":
    raise SystemExit(0 if main() else 1)
