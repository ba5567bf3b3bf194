"""adrl.results: the rules both wings share (score, ranking, group key) and the table's files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from adrl.results import (
    default_window,
    eval_steps,
    group_key,
    interquartile_mean,
    race_path,
    rank_candidates,
    results_path,
    seed_score,
)


def test_eval_steps_and_the_default_score_window():
    assert eval_steps(250, 100) == [100, 200, 250]
    assert eval_steps(200, 100) == [100, 200]
    # evaluations past 90 % of the budget: 200k at 10k → 190k, 200k
    assert default_window(200_000, 10_000) == 2
    assert default_window(600, 200) == 1  # none past 540 but the last
    assert default_window(1000, 10) == 10  # 910..1000


def test_seed_score_is_the_mean_of_the_last_window_returns():
    assert seed_score([1.0, 2.0, 3.0, 10.0], 2) == 6.5
    assert seed_score([1.0, 2.0], 5) == 1.5  # fewer than the window: all of them
    assert seed_score([4.0], 1) == 4.0
    with pytest.raises(ValueError):
        seed_score([], 1)


def test_rank_candidates_highest_iqm_first_ties_to_the_smaller_aux_delay():
    assert rank_candidates({0: 1.0, 3: 5.0, 1: 5.0, 2: 4.0}) == [1, 3, 2, 0]
    assert rank_candidates({2: math.nan, 0: -1.0}) == [0, 2]  # non-finite ranks last
    assert rank_candidates({None: 2.0, 1: 2.0}) == [1, None]


def test_iqm_cuts_a_quarter_at_each_end_from_four_values():
    assert interquartile_mean(np.array([1.0, 5.0, 5.0, 100.0])) == 5.0
    assert interquartile_mean(np.array([1.0, 2.0, 6.0])) == 3.0  # n < 4: the mean


def test_group_key_and_file_locations(tmp_path):
    assert group_key("Acrobot-v1", 10, 0.1, "ad-dqn") == "Acrobot-v1_d10_p0.1_ad-dqn"
    assert group_key("toy-tradeoff", 5, 0.0, "ad-ql") == "toy-tradeoff_d5_p0_ad-ql"
    assert results_path(tmp_path) == tmp_path / "results.parquet"
    assert race_path(tmp_path) == tmp_path / "race.json"


# ---------------------------------------------------------------------------- the answer's words
def _ev(**verdicts):
    return {k.removeprefix("d"): v if isinstance(v, dict) else {"verdict": v, "seeds": 3}
            for k, v in verdicts.items()}


def test_a_tie_is_never_presented_as_a_winner() -> None:
    from adrl.results import answer_text

    # Nothing shown worse than the highest score: no "Use", and the sentence says so.
    tie = answer_text("g", {"best": 4, "evidence": _ev(
        d4="best", d3={"verdict": "not separable", "seeds": 3, "seeds_needed": 36})})
    assert tie.startswith("g: No Δτ is shown better on 3 seeds yet; Δτ = 4 scored highest.")
    assert "Use" not in tie and "best" not in tie
    assert "About 36 seeds in all would decide Δτ = 4 against Δτ = 3." in tie
    # Some shown worse: "Use" the highest, and the tied one named as just as good.
    part = answer_text("g", {"best": 4, "spend": 0.5, "evidence": _ev(
        d4="best", d3={"verdict": "not separable", "seeds": 3, "seeds_needed": 36},
        d0="worse", d1="worse")})
    assert part == ("g: Use Δτ = 4. Δτ = 3 is as good as far as 3 seeds can tell (about 36 "
                    "seeds in all would decide it); Δτ = 0, 1 are worse. 50 % of the full "
                    "grid's env steps.")


def test_equal_scores_never_claim_that_more_seeds_would_separate_them() -> None:
    from adrl.results import answer_text

    same = {"0": 5.0, "1": 5.0, "2": 5.0}
    settled = answer_text("g", {"best": 0, "epsilon": 0.0, "scores": same, "evidence": _ev(
        d0="best", d1="equivalent", d2="equivalent")})
    assert settled == "g: Use Δτ = 0, or equally Δτ = 1, 2, which scored the same."
    open_ = answer_text("g", {"best": 0, "epsilon": 0.0, "scores": same, "evidence": _ev(
        d0="best", d1={"verdict": "not separable", "seeds": 3, "seeds_needed": None},
        d2={"verdict": "not separable", "seeds": 3, "seeds_needed": None})})
    assert open_ == "g: No Δτ is shown better on 3 seeds yet: Δτ = 0, 1, 2 scored the same."
    for text in (settled, open_):
        assert "seeds in all" not in text and "separate" not in text


def test_every_figure_follows_one_precision_rule() -> None:
    from adrl.results import figure, figures

    assert figures(1.41, -1.076, 3.896) == ["1.41", "-1.08", "3.90"]
    assert figures(9.74, 6.59, 12.89) == ["9.7", "6.6", "12.9"]
    assert figure(8.647) == "8.65" and figure(9.996) == "10.0" and figure(3012.4) == "3012"
    assert figures(-0.0001, 0.5) == ["0.000", "0.500"]  # no "-0.000"
    assert figures(None, float("nan"), float("inf"), -float("inf"), 4) == \
        ["—", "—", "∞", "−∞", "4"]
    import re

    # Within a group every figure has the same decimals.
    for group in ([0.2, -7.027, 7.427], [0.09, 0.08, 0.1], [123.456, 0.001]):
        assert len({len(x.partition(".")[2]) for x in figures(*group)}) == 1
        assert all(re.fullmatch(r"-?\d+(\.\d+)?", x) for x in figures(*group))
