"""adrl.report.analysis and adrl.report.tables on the golden synthetic sweep (answers worked out
in conftest.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pandas as pd
import pytest
from report_synth import golden_table, ramp, trial_rows

from adrl.report.analysis import Analysis, analyze, method_ranking
from adrl.report.load import paper_references, trial_summary
from adrl.report.tables import (
    _ranking_cell,
    render_best,
    render_normalized,
    tex_cell,
    to_latex,
    to_markdown,
)


def _analyze(df: pd.DataFrame, **kw: object) -> Analysis:
    trials, _ = trial_summary(df)
    return analyze(trials, paper_references(), n_boot=500, **kw)  # type: ignore[arg-type]


@pytest.fixture(scope="module")
def golden() -> Analysis:
    return _analyze(golden_table())


def _best(a: Analysis, env: str, delay: int) -> pd.Series:
    b = a.best_aux_delay
    rows = b[(b["env"] == env) & (b["delay"] == delay)]
    assert len(rows) == 1
    return rows.iloc[0]


def test_planted_best_is_found_with_its_scores(golden: Analysis) -> None:
    r = _best(golden, "toy-stochastic", 4)
    assert r["aux_delay_best"] == 1
    assert (r["score_mean"], r["score_std"], r["iqm"]) == pytest.approx((0.55, 0.05, 0.55))
    assert r["iqm_lo"] <= 0.55 <= r["iqm_hi"]
    assert r["relative_score"] == pytest.approx(1.2)  # (5.5 − 2.5) / (2.5 − 0)
    assert r["p_beats_zero"] == 1.0
    assert r["runner_up"] == 2 and not r["tie"] and r["tied_with"] == ""
    assert (r["n_seeds"], r["scale"], r["reference"]) == (4, "normalized", "measured@4000")


def test_overlapping_runner_up_is_flagged_as_a_tie(golden: Analysis) -> None:
    r = _best(golden, "toy-stochastic", 8)
    assert r["aux_delay_best"] == 3 and r["runner_up"] == 0 and r["tie"]
    assert r["tied_with"] == "0"
    assert r["iqm"] == pytest.approx(0.40) and r["p_beats_zero"] == pytest.approx(0.625)
    assert r["relative_score"] == pytest.approx((4 - 3.5) / 3.5)


def test_group_without_zero_is_reported_and_others_still_render(golden: Analysis) -> None:
    assert not ((golden.best_aux_delay["env"] == "toy-stochastic")
                & (golden.best_aux_delay["delay"] == 6)).any()
    assert any("Δ=6" in p and "no completed Δτ=0" in p for p in golden.problems)
    assert len(golden.best_aux_delay) == 3  # the complete groups
    per = golden.per_aux_delay
    assert len(per[per["delay"] == 6]) == 1  # still listed as a candidate


def test_pruning_facts_and_paper_reference(golden: Analysis) -> None:
    per = golden.per_aux_delay.set_index(["env", "delay", "aux_delay"])
    row = per.loc[("toy-stochastic", 4, 2)]
    assert (row["n_seeds"], row["n_pruned"], row["pruned_at"]) == (4, 1, "2000")
    hop = _best(golden, "Hopper-v4", 5)
    assert hop["aux_delay_best"] == 2 and hop["reference"] == "paper@1000000"
    assert hop["score_mean"] == pytest.approx((1200 - 12.93) / (2455.18 - 12.93))
    assert any("paper@1000000" in p and "different budget" in p for p in golden.problems)


def test_normalized_scores_use_best_aux_delay_and_skip_references(golden: Analysis) -> None:
    n = golden.normalized_scores.set_index(["env", "delay", "algo"])
    assert set(golden.normalized_scores["algo"]) == {"a-ql", "ad-ql", "ad-sac"}
    assert n.loc[("toy-stochastic", 4, "a-ql"), ["score_mean", "score_std"]].tolist() == \
        pytest.approx([0.15, 0.05])
    assert n.loc[("toy-stochastic", 4, "ad-ql"), "aux_delay"] == 1
    wide = render_normalized(golden)
    # The paper's columns first (adrl.algos.method_order), then the others in registry order.
    assert wide.headers[-4:] == ["ad-sac", "ad-ql", "a-ql", "best"]
    assert "0.550 ± 0.050 (Δτ=1)" in wide.rows[1]


def test_normalized_columns_follow_the_papers_order_then_the_others(golden: Analysis) -> None:
    """A-SAC, DC/AC, DIDA, BPQL, AD-SAC (the paper's Table 1), then VDPO and the rest, whatever
    order the rows come in (here: the golden rows relabelled as a Table 1 sweep's methods)."""
    long = golden.normalized_scores
    names = ["vdpo", "ad-sac", "bpql", "dida", "dcac", "a-sac", "old-method", "ad-dqn"]
    relabel = {a: names[i] for i, a in enumerate(sorted(set(long["algo"])))}
    extra = long.iloc[[0] * 5].assign(algo=names[3:])  # one row each for the other names
    table1 = pd.concat([long.assign(algo=long["algo"].map(relabel)), extra], ignore_index=True)
    wide = render_normalized(dataclasses.replace(golden, normalized_scores=table1))
    assert wide.headers[7:-1] == ["a-sac", "dcac", "dida", "bpql", "ad-sac", "vdpo", "ad-dqn",
                                  "old-method"]


def _methods(seed_scores: dict[str, list[float]]) -> pd.DataFrame:
    """Long-table rows of methods on seeds 0, 1, …: the IQM and the per-seed scores."""
    from adrl.report.analysis import seed_scores_text
    from adrl.results import interquartile_mean

    return pd.DataFrame([{"algo": a, "iqm": float(interquartile_mean(np.array(v))),
                          "seed_scores": seed_scores_text(range(len(v)), v)}
                         for a, v in seed_scores.items()])


def test_the_best_method_is_shown_with_every_method_it_is_tied_with() -> None:
    # dida is best. bpql trails it by 0.01 on average (paired differences 0.01, 0.01, 0.02,
    # −0.01, 0.02: sd 0.0122, T = 1.83 on 4 df, p = 0.071): not shown worse. a-sac trails by
    # 0.5: worse (Holm: its p ≈ 1e-7 ≤ 0.05/2, then bpql's 0.071 > 0.05).
    dida = [0.70, 0.72, 0.68, 0.71, 0.69]
    rows = _methods({"a-sac": [0.20, 0.25, 0.18, 0.22, 0.21], "dida": dida,
                     "bpql": [0.69, 0.71, 0.66, 0.72, 0.67]})
    assert method_ranking(rows) == ("dida", ["bpql"])
    assert _ranking_cell(rows) == "dida, tied with bpql"
    assert method_ranking(rows, alpha=0.2) == ("dida", [])  # 0.071 ≤ 0.2/1: bpql worse too
    apart = _methods({"a-sac": [0.20, 0.25, 0.18, 0.22, 0.21], "dida": dida})
    assert _ranking_cell(apart) == "dida, ahead of every other"
    # Wide spreads tie the best with all the others; a method run on other seeds than the
    # best shares no pair with it and is never shown worse.
    wide = _methods({"a": [0.9, 0.1, 0.8, 0.2], "b": [0.1, 0.9, 0.2, 0.7],
                     "c": [0.5, 0.4, 0.6, 0.3]})
    assert _ranking_cell(wide) == "a, tied with all others"
    # Exact IQM tie: the first name, whatever the row order; one method: nothing compared.
    tie = _methods({"z": [0.5, 0.4, 0.6], "m": [0.6, 0.4, 0.5]})
    assert method_ranking(tie) == method_ranking(tie.iloc[::-1]) == ("m", ["z"])
    assert _ranking_cell(_methods({"a": [0.5, 0.4, 0.6]})) == "—"
    assert method_ranking(_methods({"a": (float("nan"),) * 3})) == ("", [])


def test_normalized_rows_carry_the_iqm_and_interval_the_ranking_uses(golden: Analysis) -> None:
    n = golden.normalized_scores
    assert (n["iqm_lo"] <= n["iqm"]).all() and (n["iqm"] <= n["iqm_hi"]).all()
    best = golden.best_aux_delay.set_index(["env", "delay", "algo"])
    row = n.set_index(["env", "delay", "algo"]).loc[("toy-stochastic", 4, "ad-ql")]
    # the same seeds as Δτ_best's row, so the same IQM
    assert row["iqm"] == pytest.approx(best.loc[("toy-stochastic", 4, "ad-ql"), "iqm"])


def test_auc_selection_prefers_the_early_learner() -> None:
    rows = []
    for s in range(3):
        rows += trial_rows("toy", 3, 0.0, "ad-ql", 0, s, [0.0, 0.0, 0.0, 10.0])  # late, higher
        rows += trial_rows("toy", 3, 0.0, "ad-ql", 1, s, [8.0, 8.0, 8.0, 8.0])   # early, flat
    df = pd.DataFrame(rows)
    final = _analyze(df, selection="final").best_aux_delay.iloc[0]
    auc = _analyze(df, selection="auc").best_aux_delay.iloc[0]
    assert (final["aux_delay_best"], auc["aux_delay_best"]) == (0, 1)
    assert final["scale"] == "raw" and math.isnan(final["relative_score"])
    assert auc["score_mean"] == pytest.approx(8.0)


def test_tied_with_lists_every_candidate_not_shown_worse_not_only_the_runner_up() -> None:
    # Finals on seeds 0, 1 (IQM = mean): Δτ=1 (9, 11) is best. The one interval rule
    # (adrl.compare.plausible_set: paired on seeds, Holm over the 4 others at α = 0.05):
    # Δτ=0 (4, 6) trails by exactly 5 on both seeds (sd 0: shown worse, p = 0 ≤ 0.05/4);
    # next, Δτ=4 (1, 2) trails by 8 and 9 — T = 17 on 1 df, p = 0.0187 > 0.05/3, so Holm
    # stops: with two seeds it is not shown worse, and neither is the runner-up Δτ=2
    # (8.5, 9.5) or Δτ=3 (2, 12).
    finals = {0: (4.0, 6.0), 1: (9.0, 11.0), 2: (8.5, 9.5), 3: (2.0, 12.0), 4: (1.0, 2.0)}
    rows = []
    for aux, pair in finals.items():
        for s, f in enumerate(pair):
            rows += trial_rows("toy", 5, 0.0, "ad-ql", aux, s, ramp(f))
    r = _analyze(pd.DataFrame(rows)).best_aux_delay.iloc[0]
    assert r["aux_delay_best"] == 1 and r["runner_up"] == 2 and r["tie"]
    assert (r["tied_with"], r["worse"], r["equivalent"]) == ("2 3 4", "0", "")
    # A third seed on which Δτ=4 again trails by 8.5 gives 2 df: now it is shown worse too.
    more = rows + trial_rows("toy", 5, 0.0, "ad-ql", 4, 2, ramp(1.5)) + trial_rows(
        "toy", 5, 0.0, "ad-ql", 1, 2, ramp(10.0))
    r = _analyze(pd.DataFrame(more)).best_aux_delay.iloc[0]
    assert "4" in r["worse"].split() and "4" not in r["tied_with"].split()


def test_exact_tie_goes_to_the_smaller_aux_delay() -> None:
    rows = []
    for s in range(2):
        rows += trial_rows("toy", 3, 0.0, "ad-ql", 0, s, ramp(5.0))
        rows += trial_rows("toy", 3, 0.0, "ad-ql", 2, s, ramp(5.0))
    r = _analyze(pd.DataFrame(rows)).best_aux_delay.iloc[0]
    assert r["aux_delay_best"] == 0 and r["tie"] and math.isnan(r["p_beats_zero"])


def test_renderers_markdown_and_booktabs(golden: Analysis) -> None:
    t = render_best(golden)
    md = to_markdown(t)
    assert md.splitlines()[0].startswith("| env | Δ | p | algo |")
    assert len(md.splitlines()) == 2 + len(golden.best_aux_delay)
    tex = to_latex(t)
    for rule in (r"\toprule", r"\midrule", r"\bottomrule", r"\begin{tabular}"):
        assert rule in tex
    assert r"0.550 $\pm$ 0.050" in tex and "measured@4000" in tex
    assert tex_cell("a_b & 5% ±") == r"a\_b \& 5\% $\pm$"
    assert to_markdown(type(t)("x", ["a"], ["a"], [["p|q"]], pd.DataFrame())) == \
        "| a |\n|---|\n| p\\|q |\n"


def test_robustness_table_compares_constant_and_random_delay_scores() -> None:
    from adrl.report.analysis import analyze
    from adrl.report.tables import render_robustness

    rows = []
    for seed, (c, r) in enumerate([(60.0, 50.0), (70.0, 54.0)]):
        for row in trial_rows("toy-tradeoff", 5, 0.0, "ad-ql", 3, seed, [c / 2, c]):
            rows.append({**row, "random_return_mean": row["return_mean"] * r / c})
    trials, _ = trial_summary(pd.DataFrame(rows).astype({"aux_delay": "Int64"}), window=1)
    a = analyze(trials, paper_references(), n_boot=50)
    rob = a.robustness
    assert len(rob) == 1 and int(rob["n_seeds"].iloc[0]) == 2
    # normalized by the exact solver: (x − 45) / (80.32 − 45)
    span = 80.32 - 45.0
    assert rob["constant_mean"].iloc[0] == pytest.approx((65.0 - 45.0) / span, abs=1e-3)
    assert rob["random_mean"].iloc[0] == pytest.approx((52.0 - 45.0) / span, abs=1e-3)
    assert rob["change"].iloc[0] == pytest.approx(-13.0 / span, abs=1e-3)
    t = render_robustness(a)
    assert t.rows[0][5] == "3" and t.rows[0][-1] == "normalized"
    plain = analyze(trial_summary(pd.DataFrame(rows).drop(columns="random_return_mean").astype(
        {"aux_delay": "Int64"}))[0], paper_references(), n_boot=50)
    assert plain.robustness.empty  # no random-delay evaluation: no section
