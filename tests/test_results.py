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
