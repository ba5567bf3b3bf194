"""Keeping a cluster busy, simulated: the retired round barrier against per-group + longest
first (what the runner does).

:func:`adrl.sweep.cost.simulator.simulate` replays the race's real decisions (``run_race`` round by
round) on synthetic curves (``synthetic(0)``) for the paper profile of
``sweeps/mujoco-stochastic.yaml`` and ``sweeps/mujoco-table1.yaml`` at 8, 64 and 256 workers,
with the reference rates of :func:`adrl.sweep.cost.model.reference_rate`
(docs/evidence/cluster-simulation.md), and prints the docs' table: makespan, utilization,
critical path and the lower bound max(critical path, work / workers), both schedulers.

Issue 23's target: ≥ 85 % utilization at 64 workers for both specs, or the reason it is
impossible. :func:`main` (``make bench``) checks that each 64-worker row either meets it or
cannot: the best any scheduler could do, work / (64 × lower bound), is below 85 %; and that
the per-group scheduler is never slower than the barrier.

``python benchmarks/bench_schedule.py`` prints the table, ``… rates`` the rates used,
``… explore`` variants that show what it would take (no VDPO; more groups interleaving).
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
SPECS = ("mujoco-stochastic", "mujoco-table1")
WORKERS = (8, 64, 256)
TARGET = 0.85


def load(name: str, **overrides):
    from adrl.sweep.spec import load_spec

    return load_spec(HERE.parent / "sweeps" / f"{name}.yaml", {"profile": "paper", **overrides})


def without(spec, algo: str):
    """The spec less one algorithm's groups (e.g. VDPO, which needs GPUs at paper scale)."""
    return dataclasses.replace(spec, groups=tuple(g for g in spec.groups if g.algo != algo))


def _h(seconds: float) -> str:
    return f"{seconds / 3600:,.0f} h"


def rows(label: str, spec, workers=WORKERS) -> list[tuple[str, int, object, object]]:
    from adrl.sweep.cost.model import model_rates
    from adrl.sweep.cost.simulator import simulate

    rates = model_rates(spec)
    return [(label, w, simulate(spec, rates, w, "barrier"), simulate(spec, rates, w, "per-group"))
            for w in workers]


def table(all_rows) -> str:
    out = ["| spec | workers | today (barrier): makespan, utilization | per-group + longest "
           "first: makespan, utilization | critical path | work / workers | lower bound |",
           "|---|---|---|---|---|---|---|"]
    for label, w, bar, new in all_rows:
        cp = new.critical_path
        out.append(f"| {label} | {w} | {_h(bar.makespan)}, {100 * bar.utilization:.0f} % | "
                   f"{_h(new.makespan)}, {100 * new.utilization:.0f} % | {_h(cp.seconds)} "
                   f"({cp.group}, {len(cp.rounds)} round{'s' * (len(cp.rounds) > 1)}) | "
                   f"{_h(new.work / w)} | {_h(new.lower_bound)} |")
    return "\n".join(out)


def totals(all_rows) -> str:
    seen = {}
    for label, _, _, new in all_rows:
        seen.setdefault(label, new)
    return "\n".join(f"- {label}: work {_h(s.work)} of a full grid of {_h(s.full_grid)} "
                     f"(spend {100 * s.work / s.full_grid:.0f} %)" for label, s in seen.items())


def rates_table() -> str:
    from adrl.sweep.cost.model import model_rates

    stoch, t1 = load("mujoco-stochastic"), load("mujoco-table1")
    r1, r2 = model_rates(stoch), model_rates(t1)
    envs = list(dict.fromkeys(g.env for g in t1.groups))
    algos = list(t1.algos)
    out = ["| env | ad-sac Δ=50 | " + " | ".join(f"{a} Δ=25" for a in algos) + " |",
           "|---|" + "---|" * (len(algos) + 1)]
    for e in envs:
        cells = [f"{r1[('ad-sac', e, 50)]:.1f}"] + [f"{r2[(a, e, 25)]:.3g}" for a in algos]
        out.append(f"| {e} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def reachable(new) -> bool:
    """At 64 workers: the target met, or impossible (the bound caps utilization below it)."""
    best = new.work / (new.workers * new.lower_bound)
    return new.utilization >= TARGET or best < TARGET


def main() -> bool:
    all_rows = [r for name in SPECS for r in rows(name, load(name))]
    print(table(all_rows))
    print(totals(all_rows))
    ok = True
    for label, w, bar, new in all_rows:
        if new.makespan > bar.makespan * (1 + 1e-9):
            print(f"per-group slower than the barrier: {label} at {w} workers")
            ok = False
        if w == 64:
            best = new.work / (w * new.lower_bound)
            verdict = "met" if new.utilization >= TARGET else (
                f"impossible: no scheduler exceeds {100 * best:.0f} % (critical path "
                f"{_h(new.critical_path.seconds)} > work / 64 = {_h(new.work / w)})"
                if best < TARGET else "MISSED though reachable")
            print(f"{label} at 64 workers: {100 * new.utilization:.0f} % → target "
                  f"{100 * TARGET:.0f} % {verdict}")
            ok = ok and reachable(new)
    return ok


def explore() -> None:
    """What would reach 85 % at 64 workers."""
    variants = [
        ("mujoco-table1 without vdpo", without(load("mujoco-table1"), "vdpo")),
        ("mujoco-stochastic, p ∈ {0, 0.1, 0.2}", load("mujoco-stochastic",
                                                      noises=[0.0, 0.1, 0.2])),
        ("mujoco-stochastic, p ∈ {0, 0.05, 0.1, 0.2}", load("mujoco-stochastic",
                                                            noises=[0.0, 0.05, 0.1, 0.2])),
    ]
    all_rows = [r for label, spec in variants for r in rows(label, spec, (64,))]
    print(table(all_rows))
    print(totals(all_rows))
    # How much the figures owe to one draw of synthetic curves: seeds 0-4 at 64 workers.
    from adrl.sweep.cost.model import model_rates
    from adrl.sweep.cost.simulator import simulate, synthetic

    for name in SPECS[:1]:
        spec = load(name)
        rates = model_rates(spec)
        for seed in range(5):
            bar, new = (simulate(spec, rates, 64, s, synthetic(seed)) for s in
                        ("barrier", "per-group"))
            cp = new.critical_path
            print(f"{name} synthetic({seed}), 64 workers: barrier {_h(bar.makespan)} "
                  f"{100 * bar.utilization:.0f} %, per-group {_h(new.makespan)} "
                  f"{100 * new.utilization:.0f} %, critical path {_h(cp.seconds)} "
                  f"({cp.group}, {len(cp.rounds)} rounds), spend "
                  f"{100 * new.work / new.full_grid:.0f} %")


if __name__ == "__main__":
    arg = sys.argv[1] if len(sys.argv) > 1 else ""
    if arg == "rates":
        print(rates_table())
    elif arg == "explore":
        explore()
    else:
        sys.exit(0 if main() else 1)
