"""Tabular ground truth: solver speed and the tabular learners' env steps/s in the trial loop.

Figures (printed side by side):
- solver: seconds to compute Q*_Δ and both AD fixed points with their values for every Δτ on
  toy-tradeoff Δ=5 (the issue's table). Target: < 5 s, so tests and reports can call it freely.
- learners: env steps/s of AD-QL and A-QL trials on toy-tradeoff Δ=5 beside the floor of the
  same loop with the random agent (env stack + replay + trial bookkeeping, measured in the
  same run). Target: ≥ 50% of the floor (a sweep over the toys should take seconds).
"""

from __future__ import annotations

import time

from adrl.config import TrialConfig
from adrl.tabular import solver as so
from adrl.tabular.toys import TradeoffToy
from adrl.trial import run_trial

STEPS = 20_000


def _solver_seconds() -> tuple[float, list[float]]:
    t0 = time.perf_counter()
    mdp, delay = TradeoffToy().tabular(), 5
    best = so.uniform_value([q.max(-1) for q in so.optimal_q(mdp, delay)])
    ratios = []
    for aux in range(delay):
        for kind in so.AD_KINDS:
            v = so.policy_value(mdp, delay, so.ad_policy(mdp, delay, aux, kind=kind))
            if kind == "paper":
                ratios.append(round(so.uniform_value(v) / best, 3))
    return time.perf_counter() - t0, ratios


def _steps_per_s(algo: str, aux: int | None) -> float:
    cfg = TrialConfig(algo=algo, env="toy-tradeoff", delay=5, aux_delay=aux, seed=0,
                      total_steps=STEPS, eval_interval=STEPS, eval_episodes=1)
    t0 = time.perf_counter()
    run_trial(cfg)
    return STEPS / (time.perf_counter() - t0)


def main() -> bool:
    seconds, ratios = _solver_seconds()
    floor = _steps_per_s("random", None)
    ad = _steps_per_s("ad-ql", 3)
    a = _steps_per_s("a-ql", None)
    print(f"solver  toy-tradeoff Δ=5, all Δτ: {seconds:.2f} s (target < 5 s); "
          f"paper-fixed-point ratios {ratios} (issue: [0.878, 0.878, 0.928, 1.0, 1.0])")
    print(f"learner env steps/s on toy-tradeoff Δ=5: random floor {floor:.0f} | "
          f"ad-ql(3) {ad:.0f} ({ad / floor:.0%}) | a-ql {a:.0f} ({a / floor:.0%}) "
          "(target ≥ 50% of the floor)")
    return (seconds < 5.0 and ratios == [0.878, 0.878, 0.928, 1.0, 1.0]
            and min(ad, a) >= 0.5 * floor)


if __name__ == "__main__":
    main()
