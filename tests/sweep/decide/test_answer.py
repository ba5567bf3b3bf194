"""A finished race's answer (adrl.sweep.decide.answer): verdicts, evidence, the one sentence."""

from __future__ import annotations

import pytest

from adrl.sweep.decide.answer import answer_line, answer_record
from adrl.sweep.decide.race import run_race
from tests.sweep.decide.race_testing import STEPS, curves, legacy


def test_answer_says_equivalent_not_separable_and_worse_with_their_evidence():
    # Leader 3 (80 on every seed); 4 equals it exactly (equivalent, even at ε = 0); 2 trails
    # by 0.075 with spread 0.26 (open: needs many seeds); 0 trails by 20 (worse).
    data = curves({0: [60.0, 61.0, 59.0, 60.5], 2: [80.0, 79.6, 80.2, 79.9], 3: [80.0] * 4,
                   4: [80.0] * 4})
    s = legacy(rungs=(1.0,), confidence=0.9, seeds_min=4, seeds_max=4)
    res = run_race(s, [0, 2, 3, 4], range(4), STEPS, data)
    assert res.best == 3 and res.settled == (4,) and res.open == (2,)
    assert res.dropped == {0: (0, 100)} and not res.decisive
    line = answer_line("toy Δ=5", res, s)
    assert line.startswith(
        f"toy Δ=5: Use Δτ = 3. Δτ = 2 is as good as far as 4 seeds can tell (about "
        f"{res.seeds_needed} seeds in all would decide it); Δτ = 4 scored the same; "
        "Δτ = 0 is worse. Tested at 90 % confidence; 100 % of the full grid's env steps. To "
        f"settle Δτ = 2 against 3: the same command with --seeds {res.seeds_needed} (about ")
    assert res.seeds_needed_by[2] == res.seeds_needed and res.seeds_needed > 4
    rec = answer_record(res, s)
    assert (rec["equivalent"], rec["not_separable"], rec["worse"]) == ([4], [2], [0])
    ev = rec["evidence"]
    assert ev["3"] == {"verdict": "best"}
    assert ev["0"]["verdict"] == "worse" and ev["0"]["diff"] == pytest.approx(19.875)
    assert ev["0"]["seeds"] == 4 and ev["0"]["lo"] > 0 and ev["0"]["vs"] == 3
    assert ev["2"]["seeds_needed"] == res.seeds_needed
    assert ev["4"]["verdict"] == "equivalent" and ev["4"]["hi"] == 0.0
    # Without the open one the answer is decisive: 3, or 4 just as well.
    done = run_race(s, [0, 3, 4], range(4), STEPS, data)
    assert answer_line("g", done, s) == ("g: Use Δτ = 3, or equally Δτ = 4, which scored the "
                                         "same. Δτ = 0 is worse. Tested at 90 % confidence; "
                                         "100 % of the full grid's env steps.")


def test_the_cli_line_and_the_report_card_say_the_same_words():
    import json

    from adrl.report.build import answer_card

    data = curves({0: [60.0, 61.0, 59.0, 60.5], 2: [80.0, 79.6, 80.2, 79.9], 3: [80.0] * 4,
                   4: [80.0] * 4})
    s = legacy(rungs=(1.0,), confidence=0.9, seeds_min=4, seeds_max=4)
    for cands in ([0, 2, 3, 4], [0, 3, 4], [2, 3, 4], [3]):
        res = run_race(s, cands, range(4), STEPS, data)
        rec = json.loads(json.dumps({**answer_record(res, s), "line": answer_line("g", res, s)}))
        assert answer_card(rec)[0] == rec["line"], cands


def test_a_not_decisive_answer_offers_the_seeds_that_settle_its_nearest_comparison():
    """``continue``: the fewest seeds an open comparison needs, the env steps the best and the
    open candidates would train to reach them (by hand: 2 candidates × (n − 4) seeds × the
    100-step budget), and whether that stays within the race's cap; a decisive race offers
    nothing."""
    from adrl.results import continuation_text
    from adrl.sweep.decide.answer import continuation

    data = curves({0: [60.0, 61.0, 59.0, 60.5], 2: [80.0, 79.6, 80.2, 79.9], 3: [80.0] * 4})
    s = legacy(rungs=(1.0,), confidence=0.9, seeds_min=4, seeds_max=4)
    res = run_race(s, [0, 2, 3], range(4), STEPS, data)
    n = res.seeds_needed_by[2]
    assert n is not None and n > 4
    cont = continuation(res, s)
    assert cont == {"seeds": n, "best": 3, "vs": 2, "env_steps": 2 * (n - 4) * 100, "cap": 4,
                    "within_cap": False}
    text = continuation_text(cont)
    assert text.startswith(f"To settle Δτ = 2 against 3: the same command with --seeds {n} ")
    assert "past this race's cap of 4 seeds, that re-plans the race" in text
    assert answer_line("g", res, s).endswith(text + ".")
    assert "within this race's cap of 99 seeds: the same plan, its error rate kept" in \
        continuation_text({**cont, "cap": 99, "within_cap": True})
    assert "≈ 2 min of one worker" in continuation_text({**cont, "eta_s": 120.0})
    done = run_race(s, [0, 3], range(4), STEPS, data)
    assert done.decisive and continuation(done, s) is None
    assert "To settle" not in answer_line("g", done, s)


def test_an_open_comparison_never_asks_for_the_seeds_it_already_had():
    """Holm tested Δτ = 1 against 3 at α/2 and it stayed open on 4 paired seeds, while the
    estimate at all of α says 4 would do: the answer asks for at least 5, so the
    continuation is never "the same command" the race already ran."""
    from adrl.sweep.decide.answer import continuation
    from adrl.sweep.decide.race import RaceSettings, _needed

    data = curves({3: [80.0, 80.5, 79.5, 80.0], 0: [75.9, 74.8, 76.4, 72.1],
                   1: [77.0, 78.6, 76.8, 79.8], 2: [80.7, 78.3, 77.5, 78.7]})
    s = RaceSettings(rungs=(1.0,), confidence=0.9, seeds_min=4, seeds_max=4)
    res = run_race(s, [0, 1, 2, 3], range(4), STEPS, data)
    assert res.best == 3 and res.open == (1, 2) and set(res.dropped) == {0}
    (look,) = [x for x in res.looks if x.aux == 1]
    assert look.n == 4 and _needed(look, s.epsilon, 0.1) == 4  # the raw estimate: 4
    assert res.seeds_needed_by[1] == 5 and res.seeds_needed_by[2] > 5
    cont = continuation(res, s)
    assert cont is not None and cont["seeds"] == 5 and cont["vs"] == 1
    assert cont["env_steps"] == 3 * 1 * 100  # best, 1 and 2 each train one more seed
