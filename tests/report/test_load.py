"""adrl.report.load: clear errors for bad input, per-trial scores, references."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pytest
from report_synth import golden_table, ramp, trial_rows

from adrl.report.load import (
    ReportError,
    find_reference,
    load_sweep,
    paper_references,
    trial_summary,
)


def test_bad_directories_give_clear_messages(tmp_path: Path) -> None:
    with pytest.raises(ReportError, match="does not exist"):
        load_sweep(tmp_path / "nope")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("hi")
    with pytest.raises(ReportError, match="not a sweep directory"):
        load_sweep(tmp_path / "foreign")
    (tmp_path / "file").write_text("x")
    with pytest.raises(ReportError, match="not a directory"):
        load_sweep(tmp_path / "file")


def test_missing_columns_and_empty_tables_are_named(tmp_path: Path) -> None:
    d = tmp_path / "s"
    d.mkdir()
    df = pd.DataFrame(trial_rows("toy", 2, 0.0, "ad-ql", 0, 0, [1.0]))
    df.drop(columns=["trial_state", "seed"]).to_parquet(d / "results.parquet")
    with pytest.raises(ReportError, match=r"lacks required columns \['seed', 'trial_state'\]"):
        load_sweep(d)
    df.iloc[:0].to_parquet(d / "results.parquet")
    with pytest.raises(ReportError, match="has no rows"):
        load_sweep(d)
    (d / "results.parquet").write_text("not parquet")
    with pytest.raises(ReportError, match="cannot read"):
        load_sweep(d)


def test_trial_summary_scores_final_and_auc(make_sweep: Callable[..., Path]) -> None:
    rows = trial_rows("toy", 2, 0.0, "ad-ql", 1, 0, [0.0, 0.0, 0.0, 10.0])
    rows.append({**rows[1], "return_mean": 99.0})  # a resumed trial re-reports step 2000
    data = load_sweep(make_sweep(pd.DataFrame(rows)))
    assert any("repeated" in p for p in data.problems)
    trials, problems = trial_summary(data.table)
    assert problems == []
    t = trials.iloc[0]
    assert (t["final"], t["last_step"], t["n_evals"], t["aux_delay"]) == (10.0, 4000, 4, 1)
    # The re-reported 99 at step 2000 won: (0 + 99)/2 + (99 + 0)/2 + (0 + 10)/2, ÷ 3 steps.
    assert t["auc"] == pytest.approx((49.5 + 49.5 + 5) / 3)


def test_complete_trial_short_of_budget_is_flagged() -> None:
    df = pd.DataFrame(trial_rows("toy", 2, 0.0, "ad-ql", 0, 0, [1.0, 2.0]))
    _, problems = trial_summary(df)
    assert "last evaluation is at step 2000 < budget 4000" in problems[0]


def test_paper_references_ship_with_their_source() -> None:
    paper = paper_references()
    assert len(paper) == 9
    ant = paper.set_index("env").loc["Ant-v4"]
    assert (ant["delay_free_return"], ant["random_return"]) == (5053.30, -123.88)
    assert (paper["total_steps"] == 1_000_000).all()
    assert paper["source"].str.contains("Wu et al").all()


def test_references_never_mix_budgets_or_sources() -> None:
    trials, _ = trial_summary(golden_table())
    paper = paper_references()
    ref = find_reference(trials, paper, "toy-stochastic", 0.1, 4000)
    assert ref is not None and (ref.source, ref.ret_rand, ref.ret_df) == ("measured", 0.0, 10.0)
    assert ref.label == "measured@4000"
    assert find_reference(trials, paper, "toy-stochastic", 0.1, 8000) is None  # other budget
    assert find_reference(trials, paper, "toy-stochastic", 0.0, 4000) is None  # other noise
    hop = find_reference(trials, paper, "Hopper-v4", 0.0, 4000)
    assert hop is not None and hop.label == "paper@1000000" and hop.ret_df == 2455.18
    # Only a random run measured: the paper's pair is used whole, never half of each.
    extra = pd.DataFrame(trial_rows("Hopper-v4", 5, 0.0, "random", None, 0, ramp(50.0)))
    t2, _ = trial_summary(pd.concat([golden_table(), extra]))
    hop2 = find_reference(t2, paper, "Hopper-v4", 0.0, 4000)
    assert hop2 is not None and (hop2.source, hop2.ret_rand) == ("paper", 12.93)


def test_final_score_is_the_mean_of_the_last_window_evaluations() -> None:
    # Budget 4000 at interval 200 → evaluations 200..4000; the default window is those past
    # 90 % of the budget (3800, 4000): the final score averages the last two returns.
    curve = [float(i) for i in range(20)]
    rows = trial_rows("toy", 2, 0.0, "ad-ql", 0, 0, curve)
    rows = [{**r, "step": 200 * (i + 1)} for i, r in enumerate(rows)]
    df = pd.DataFrame(rows).astype({"aux_delay": "Int64"})
    trials, _ = trial_summary(df)
    assert trials["final"].iloc[0] == pytest.approx((18 + 19) / 2)
    trials, _ = trial_summary(df, window=4)  # the sweep's score.window, when it set one
    assert trials["final"].iloc[0] == pytest.approx((16 + 17 + 18 + 19) / 4)
    trials, _ = trial_summary(df, window=1)
    assert trials["final"].iloc[0] == 19.0


def test_load_sweep_reads_the_race_answers_and_the_score_window(
        make_sweep: Callable[..., Path]) -> None:
    import json

    d = make_sweep(golden_table())
    (d / "sweep.json").write_text(json.dumps({"identity": {"score_window": 3}}))
    (d / "race.json").write_text(json.dumps({"g": {"line": "g: use Δτ=1"}}))
    data = load_sweep(d)
    assert data.window == 3 and data.answers == {"g": {"line": "g: use Δτ=1"}}


def test_toys_are_normalized_by_the_exact_solver() -> None:
    # toy-tradeoff q=0.1, Δ=5: optimal delayed 100-step return 80.32 (docs/tabular.md); a
    # uniformly random policy earns 45 in expectation (reward 0.45 a step on average).
    trials, _ = trial_summary(pd.DataFrame(
        trial_rows("toy-tradeoff", 5, 0.0, "ad-ql", 3, 0, [50.0])).astype(
        {"aux_delay": "Int64"}))
    paper = paper_references()
    ref = find_reference(trials, paper, "toy-tradeoff", 0.0, 4000, delay=5)
    assert ref is not None and ref.source == "solver"
    assert ref.ret_df == pytest.approx(80.32) and ref.ret_rand == pytest.approx(45.0)
    # toy-stochastic with action noise p: P' = (1-p) P + p · mean_a P enters the solver
    noisy = find_reference(trials, paper, "toy-stochastic", 0.1, 4000, delay=4)
    clean = find_reference(trials, paper, "toy-stochastic", 0.0, 4000, delay=4)
    assert noisy is not None and clean is not None and noisy.ret_df < clean.ret_df
    assert clean.ret_df == pytest.approx(90.1)  # 1 + 0.9 · 99 for every Δ >= 1
    assert find_reference(trials, paper, "toy-tradeoff", 0.0, 4000) is None  # no Δ given


def test_no_exact_toy_reference_for_a_table_mixing_toy_settings() -> None:
    rows = [{**r, "env_kwargs": kw} for seed, kw in enumerate(('{"q": 0.1}', '{"q": 0.3}'))
            for r in trial_rows("toy-tradeoff", 5, 0.0, "ad-ql", 3, seed, [50.0])]
    trials, _ = trial_summary(pd.DataFrame(rows).astype({"aux_delay": "Int64"}))
    assert find_reference(trials, paper_references(), "toy-tradeoff", 0.0, 4000, delay=5) is None
    one, _ = trial_summary(pd.DataFrame(rows[:1]).astype({"aux_delay": "Int64"}))
    ref = find_reference(one, paper_references(), "toy-tradeoff", 0.0, 4000, delay=5)
    assert ref is not None and ref.ret_df == pytest.approx(80.32)  # q = 0.1
