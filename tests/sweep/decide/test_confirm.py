"""The winner's curse, measured (adrl.sweep.decide.confirm): pure functions, values by hand."""

from __future__ import annotations

import pytest

from adrl.results import eval_steps
from adrl.sweep.decide.answer import answer_record
from adrl.sweep.decide.confirm import CONFIRM_BLOCK0, confirm_pair, confirm_summary, confirm_work
from adrl.sweep.decide.race import Segment, run_race
from adrl.sweep.decide.settings import parse_race

pytestmark = pytest.mark.unit

STEPS = eval_steps(400, 100)  # [100, 200, 300, 400]; the score is the last evaluation's
SETTINGS = parse_race({"rungs": [0.5, 1.0], "confidence": 0.6, "seeds_min": 2,
                       "seeds_step": 2, "epsilon": 0.0}, 4, None)
MEANS = {0: 10.0, 1: 30.0, 2: 12.0}


def _curves(seeds, means=MEANS):
    return {c: {s: {t: m + s + t / 100 for t in STEPS} for s in seeds} for c, m in means.items()}


def _race(means=MEANS):
    return run_race(SETTINGS, sorted(means), range(4), STEPS, _curves(range(4), means))


def test_the_answer_is_confirmed_against_dtau_0_or_else_the_runner_up():
    res = _race()
    assert res.finished and res.best == 1
    assert confirm_pair(res) == (1, 0)
    won_by_0 = _race({0: 30.0, 1: 10.0, 2: 12.0})
    assert won_by_0.best == 0 and confirm_pair(won_by_0) == (0, 2)  # 2 scored above 1


def test_confirmation_segments_are_whole_budget_blocks_of_the_fresh_seeds_until_stored():
    res = _race()
    fresh = (4, 5, 6)
    work = confirm_work(res, fresh, 2, STEPS, _curves(range(4)))
    b0, b1 = CONFIRM_BLOCK0, CONFIRM_BLOCK0 + 1
    assert work == (Segment(1, b0, (4, 5), 0, 400), Segment(1, b1, (6,), 0, 400),
                    Segment(0, b0, (4, 5), 0, 400), Segment(0, b1, (6,), 0, 400))
    stored = _curves(range(7))
    stored[0][6].pop(400)  # seed 6 of Δτ=0 has not reached the budget yet
    assert confirm_work(res, fresh, 2, STEPS, stored) == (Segment(0, b1, (6,), 0, 400),)
    assert confirm_work(res, fresh, 2, STEPS, _curves(range(7))) == ()
    assert confirm_work(res, (), 2, STEPS, {}) == ()


def test_the_out_of_sample_gain_beside_the_in_race_one():
    res = _race()
    evidence = answer_record(res, SETTINGS)["evidence"]
    fresh = (4, 5, 6)
    curves = _curves(range(4))
    # On the fresh seeds Δτ=1 leads Δτ=0 by 12, 14 and 16 (the race saw 20): shrinkage 6.
    for s, gap in zip(fresh, (12.0, 14.0, 16.0), strict=True):
        curves[1][s] = {t: 10.0 + gap + t / 100 for t in STEPS}
        curves[0][s] = {t: 10.0 + t / 100 for t in STEPS}
        curves[2][s] = {}
    assert confirm_summary(res, SETTINGS, fresh, STEPS, _curves(range(4)), evidence) is None
    out = confirm_summary(res, SETTINGS, fresh, STEPS, curves, evidence)
    assert out is not None
    assert out["best"] == 1 and out["reference"] == 0 and out["seeds"] == [4, 5, 6]
    assert out["gain"] == pytest.approx(14.0)
    # one-sided 60 % bounds: 14 ∓ t_{0.6, 2} · 2 / √3, t_{0.6, 2} = 0.288675
    half = 0.2886751 * 2.0 / 3 ** 0.5
    assert out["lo"] == pytest.approx(14.0 - half, abs=1e-4)
    assert out["hi"] == pytest.approx(14.0 + half, abs=1e-4)
    assert evidence["0"]["vs"] == 1
    assert out["in_race_gain"] == pytest.approx(evidence["0"]["diff"]) == pytest.approx(20.0)
    assert out["in_race_seeds"] == evidence["0"]["seeds"]
    assert out["shrinkage"] == pytest.approx(20.0 - 14.0)
