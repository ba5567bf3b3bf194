"""Synthetic results tables with hand-checkable answers (schema of ``adrl.results``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import pandas as pd

INTERVAL = 1000
BUDGET = 4000


def trial_rows(env: str, delay: int, noise: float, algo: str, aux: int | None, seed: int,
               curve: Sequence[float], state: str = "COMPLETE", budget: int = BUDGET,
               sweep: str = "synthetic") -> list[dict[str, Any]]:
    """One trial: evaluations at INTERVAL, 2·INTERVAL, … with the given returns."""
    tid = f"{env}-d{delay}-p{noise}-{algo}-a{aux}-s{seed}-T{budget}"
    return [{
        "sweep": sweep, "env": env, "delay": delay, "aux_delay": aux, "noise": noise,
        "algo": algo, "seed": seed, "trial_id": tid, "step": INTERVAL * (i + 1),
        "return_mean": float(r), "return_std": 0.0, "return_count": 2, "total_steps": budget,
        "trial_state": state, "wall_s": float(i), "hparams": "{}", "adrl_version": "0.1.0",
        "git_commit": "abc123",
    } for i, r in enumerate(curve)]


def ramp(final: float, n: int = BUDGET // INTERVAL) -> list[float]:
    """A curve rising linearly to ``final`` at the last of n evaluations."""
    return [final * (i + 1) / n for i in range(n)]


def golden_table() -> pd.DataFrame:
    """The golden sweep; its answers are worked out in test_build.py / test_tables.py.

    toy-stochastic, p=0.1, budget 4000, references measured: random final 0, dqn final 10
    (so normalized = return / 10).
      ad-ql Δ=4: Δτ=0 finals 2,3,2,3; Δτ=1 finals 5,6,5,6 (the planted best); Δτ=2 finals 4×4
                 plus one trial PRUNED at step 2000.
      ad-ql Δ=8: Δτ=0 finals 3,4,3,4; Δτ=3 finals 3,5,3,5 (overlapping intervals: a tie).
      ad-ql Δ=6: only Δτ=2 (no Δτ=0 run: reported as a problem, left out of best).
      a-ql  Δ=4: finals 1,2,1,2 (a baseline method, normalized 0.15 ± 0.05).
    Hopper-v4, p=0, budget 4000, no measured references (the paper's are used):
      ad-sac Δ=5: Δτ=0 finals 1000×3, Δτ=2 finals 1200×3.
    """
    rows: list[dict[str, Any]] = []
    env, p = "toy-stochastic", 0.1
    for s in range(2):
        rows += trial_rows(env, 4, p, "random", None, s, [0.0] * 4)
        rows += trial_rows(env, 4, p, "dqn", None, s, ramp(10.0))
    for s, f in enumerate([2, 3, 2, 3]):
        rows += trial_rows(env, 4, p, "ad-ql", 0, s, ramp(f))
    for s, f in enumerate([5, 6, 5, 6]):
        rows += trial_rows(env, 4, p, "ad-ql", 1, s, ramp(f))
    for s in range(4):
        rows += trial_rows(env, 4, p, "ad-ql", 2, s, ramp(4))
    rows += trial_rows(env, 4, p, "ad-ql", 2, 4, [1.0, 1.0], state="PRUNED")
    for s, f in enumerate([3, 4, 3, 4]):
        rows += trial_rows(env, 8, p, "ad-ql", 0, s, ramp(f))
    for s, f in enumerate([3, 5, 3, 5]):
        rows += trial_rows(env, 8, p, "ad-ql", 3, s, ramp(f))
    for s in range(2):
        rows += trial_rows(env, 6, p, "ad-ql", 2, s, ramp(4))
    for s, f in enumerate([1, 2, 1, 2]):
        rows += trial_rows(env, 4, p, "a-ql", None, s, ramp(f))
    for s in range(3):
        rows += trial_rows("Hopper-v4", 5, 0.0, "ad-sac", 0, s, ramp(1000.0))
        rows += trial_rows("Hopper-v4", 5, 0.0, "ad-sac", 2, s, ramp(1200.0))
    return pd.DataFrame(rows)
