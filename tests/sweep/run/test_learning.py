"""Slow: on toy-tradeoff (q=0.1, Δ=5) a converged sweep picks a Δτ the exact solver rates optimal.

The solver rates the "paper" fixed points of Δτ ∈ {3, 4} optimal and Δτ=0 12% worse (see
tests/tabular/test_solver.py); the sweep (sweeps/toy.yaml, profile quick: 200k steps, the race
with up to 6 seeds) must land on one of the optimal ones, keep an optimum in its plausible set
and leave Δτ=0 (BPQL, 12 % worse) out of it.
"""

from __future__ import annotations

import io
from pathlib import Path

import pytest

from adrl.sweep.run.runner import run_sweep
from adrl.sweep.spec import load_spec

REPO = Path(__file__).resolve().parents[3]


@pytest.mark.slow
def test_toy_tradeoff_sweep_picks_a_solver_optimal_aux_delay(tmp_path):
    from adrl.tabular import solver as so
    from adrl.tabular.toys import TradeoffToy

    mdp = TradeoffToy(q=0.1).tabular()
    best_value = so.uniform_value(so.policy_value(mdp, 5, so.greedy(so.optimal_q(mdp, 5))))
    ratio = {k: so.uniform_value(so.policy_value(mdp, 5, so.ad_policy(mdp, 5, k))) / best_value
             for k in range(5)}
    optimal = {k for k, r in ratio.items() if r > 1 - 1e-9}
    assert optimal == {3, 4} and ratio[0] < 0.9

    spec = load_spec(REPO / "sweeps" / "toy.yaml", {"profile": "quick"})
    out = run_sweep(spec, tmp_path / "toy", workers=2, probe=False, stream=io.StringIO())
    key = spec.groups[0].key
    chosen, answer = out.best[key], out.answers[key]
    assert chosen in optimal, (chosen, out.table.groupby("aux_delay")["return_mean"].max())
    assert set(answer["plausible"]) & optimal and 0 not in answer["plausible"], answer["line"]
    assert answer["spend"] < 1.0  # the race stopped spending somewhere
