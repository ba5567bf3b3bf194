"""adrl.sweep.monitor: the sweep's "best Δτ" uses the report's rules (window score, IQM, ties)."""

from __future__ import annotations

import pandas as pd

from adrl.report.load import paper_references, trial_summary
from adrl.report.tables import analyze
from adrl.sweep.monitor import best_aux_delays
from tests.report.report_synth import BUDGET, ramp, trial_rows


def _table(finals: dict[int, list[float]]) -> pd.DataFrame:
    rows = []
    for aux, per_seed in finals.items():
        for seed, f in enumerate(per_seed):
            for r in trial_rows("toy-tradeoff", 5, 0.0, "ad-ql", aux, seed, ramp(f)):
                rows.append({**r, "tune_trial_id": f"t{aux}"})
    return pd.DataFrame(rows)


def test_iqm_not_mean_picks_the_best_and_agrees_with_the_report():
    # 4 seeds: IQM drops one value at each end. Δτ=1: mean 27.75 (one lucky seed), IQM 5;
    # Δτ=2: mean = IQM = 6; Δτ=0: 2. The mean would pick 1; the IQM picks 2.
    table = _table({0: [2, 2, 2, 2], 1: [1, 5, 5, 100], 2: [6, 6, 6, 6]})
    assert best_aux_delays(table) == {"toy-tradeoff_d5_p0_ad-ql": 2}
    trials, _ = trial_summary(table)
    report = analyze(trials, paper_references()).best_aux_delay
    assert int(report["aux_delay_best"].iloc[0]) == 2
    assert int(report["total_steps"].iloc[0]) == BUDGET


def test_an_exact_tie_goes_to_the_smaller_aux_delay():
    table = _table({3: [4, 4], 0: [1, 1], 1: [4, 4]})
    assert best_aux_delays(table) == {"toy-tradeoff_d5_p0_ad-ql": 1}


def test_scores_average_the_last_window_evaluations():
    # Δτ=0 ends on one lucky evaluation (its last), Δτ=1 is steadily better before it: with a
    # window of 2 the sweep ranks by the mean of the last two evaluations, as the report does.
    rows = []
    for aux, curve in {0: [0, 1, 2, 10], 1: [0, 5, 7, 7]}.items():
        for seed in (0, 1):
            for r in trial_rows("toy-tradeoff", 5, 0.0, "ad-ql", aux, seed, curve):
                rows.append({**r, "tune_trial_id": f"t{aux}"})
    table = pd.DataFrame(rows)
    assert best_aux_delays(table, window=1) == {"toy-tradeoff_d5_p0_ad-ql": 0}
    assert best_aux_delays(table, window=2) == {"toy-tradeoff_d5_p0_ad-ql": 1}
    trials, _ = trial_summary(table, window=2)
    assert trials.groupby("aux_delay")["final"].first().to_dict() == {0: 6.0, 1: 7.0}
