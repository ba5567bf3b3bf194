"""The one interval rule (adrl.compare): published boundaries and hand-computed numbers."""

from __future__ import annotations

import math

import pytest
from scipy.stats import norm
from scipy.stats import t as student_t

from adrl.compare import (
    LookPlan,
    group_sequential_bounds,
    holm,
    paired_test,
    plausible_set,
    pooled_tests,
    seeds_for_margin,
    sequential_levels,
    spent,
)

pytestmark = pytest.mark.unit

INFOS = [0.2, 0.4, 0.6, 0.8, 1.0]


@pytest.mark.parametrize("kind, published", [
    # gsDesign (R) 3.x, k = 5 equally spaced looks, one-sided α = 0.025, upper bounds of
    # gsDesign(k=5, test.type=1, alpha=0.025, sfu=sfLDOF) and sfu=sfLDPocock.
    ("obf", (4.8769, 3.3569, 2.6803, 2.2898, 2.0310)),
    ("pocock", (2.4380, 2.4268, 2.4101, 2.3966, 2.3859)),
])
def test_boundaries_match_published_lan_demets_designs(kind, published):
    bounds = group_sequential_bounds(INFOS, [spent(t, 0.025, kind) for t in INFOS])
    assert bounds == pytest.approx(published, abs=1.5e-3)


def test_spending_functions_by_hand():
    # OBF: 2 − 2Φ(z_{0.975}/√0.5) = 2 − 2Φ(2.77180) = 0.005575; Pocock: 0.05 ln(1 + (e−1)/2).
    assert spent(0.5, 0.05, "obf") == pytest.approx(0.0055746, abs=1e-6)
    assert spent(0.5, 0.05, "pocock") == pytest.approx(0.05 * math.log(1.859141), abs=1e-7)
    for kind in ("obf", "pocock"):
        assert spent(1.0, 0.05, kind) == pytest.approx(0.05)
        assert spent(0.0, 0.05, kind) == 0.0


def test_a_single_look_keeps_all_of_alpha_and_a_mid_look_spends_alone():
    assert sequential_levels((LookPlan(1.0, True),), 0.05, "obf") == pytest.approx((0.05,))
    # A mid-budget look at t = 0.25 spends its increment alone (union bound); the last look
    # gets the rest, and one final look's boundary is exactly its own level.
    a_mid = spent(0.25, 0.05, "pocock")
    levels = sequential_levels((LookPlan(0.25, False), LookPlan(1.0, True)), 0.05, "pocock")
    assert levels == pytest.approx((a_mid, 0.05 - a_mid), rel=1e-6)
    # Two nested full-budget looks: their levels together exceed α (they are correlated), but
    # the exact crossing probability is α: P(Z1 ≥ c1) + P(Z1 < c1, Z2 ≥ c2) = α.
    l1, l2 = sequential_levels((LookPlan(0.5, True), LookPlan(1.0, True)), 0.05, "pocock")
    assert l1 == pytest.approx(spent(0.5, 0.05, "pocock"), rel=1e-6)
    assert l1 + l2 > 0.05 > l2
    assert sequential_levels((LookPlan(0.5, True), LookPlan(1.0, True)), 0.05,
                             "bonferroni") == (0.025, 0.025)


def test_holm_steps_down_and_stops_at_the_first_failure():
    # m = 3 at α = 0.05: thresholds 0.05/3, 0.05/2, 0.05.
    assert holm({"a": 0.01, "b": 0.02, "c": 0.04}, lambda x: x, 0.05) == {"a", "b", "c"}
    # b fails at 0.025, so c (0.04 ≤ 0.05) is not reached: a step-down, not a per-pair test.
    assert holm({"a": 0.01, "b": 0.03, "c": 0.04}, lambda x: x, 0.05) == {"a"}
    assert holm({"a": 0.02}, lambda x: x, 0.05) == {"a"}
    assert holm({"a": 0.02, "b": 0.9}, lambda x: x, 0.05) == {"a"}  # 0.02 ≤ 0.05/2
    assert holm({"a": 0.03, "b": 0.9}, lambda x: x, 0.05) == set()  # 0.03 > 0.05/2
    assert holm({}, lambda x: x, 0.05) == set()


def test_paired_test_by_hand_and_exact_ties():
    # diffs 1, 2, 3 vs ε = 0.5: mean 2, sd 1, se 1/√3, T = 1.5·√3 = 2.598 on 2 df.
    t = paired_test([1.0, 2.0, 3.0], 0.5)
    assert (t.n, t.diff, t.sd) == (3, 2.0, pytest.approx(1.0))
    assert t.p_drop == pytest.approx(student_t.sf(1.5 * math.sqrt(3), 2))
    assert t.p_settle == pytest.approx(student_t.sf(-1.5 * math.sqrt(3), 2))
    # Exactly equal scores are equivalent, even at ε = 0; a constant gap above ε is worse.
    tie = paired_test([0.0, 0.0, 0.0], 0.0)
    assert (tie.p_settle, tie.p_drop) == (0.0, 1.0)
    gap = paired_test([3.0, 3.0], 2.0)
    assert (gap.p_drop, gap.p_settle) == (0.0, 1.0)
    assert paired_test([1.0], 0.0).p_drop == 1.0  # one seed shows nothing


def test_pooled_variance_over_seeds_as_blocks_by_hand():
    # Leader L and two others on 4 seeds. Two-way residuals (y − row mean − column mean +
    # grand mean) have sum of squares 6 on (3 − 1)(4 − 1) = 6 df: σ² = 1, sd of a difference
    # √2, se √2/√4. Both differences average 2.5: T = 2.5 / 0.7071 = 3.5355 on 6 df.
    scores = {"L": [12, 14, 13, 15], "A": [10, 13, 10, 11], "B": [9, 11, 12, 12]}
    tests = pooled_tests(scores, "L", 0.0, homogeneity=0.2)
    assert tests is not None and set(tests) == {"A", "B"}
    for t in tests.values():
        assert (t.n, t.df, t.diff) == (4, 6, 2.5)
        assert t.sd == pytest.approx(math.sqrt(2))
        assert t.p_drop == pytest.approx(student_t.sf(3.5355339, 6), rel=1e-6)
    # Per pair, A's differences 2, 1, 3, 4 have 3 df and a larger p: pooling bought power.
    assert paired_test([2, 1, 3, 4], 0.0).p_drop > 2 * tests["A"].p_drop
    # Unlike spreads are not pooled: a candidate without spread, or Bartlett rejecting.
    assert pooled_tests({"L": [5, 5, 5], "A": [1, 2, 3], "B": [2, 4, 1]}, "L", 0.0, 0.2) is None
    wild = {"L": [10, 10.1, 9.9, 10], "A": [0, 20, 5, 15], "B": [9, 9.2, 8.9, 9.1]}
    assert pooled_tests(wild, "L", 0.0, 0.2) is None
    assert pooled_tests({"L": [1, 2], "A": [0, 1]}, "L", 0.0, 0.2) is None  # two: per pair


def test_seeds_for_margin_by_hand():
    # Need t_{1−0.05, n−1} · 1 / √n < 1: n = 4 gives 1.177, n = 5 gives 0.953.
    assert seeds_for_margin(2.0, 1.0, 1.0, 0.05) == 5
    assert seeds_for_margin(1.0, 1.0, 1.0, 0.05) is None  # the difference sits at ε
    assert seeds_for_margin(3.0, 0.0, 1.0, 0.05) == 2


def test_plausible_set_one_look_holm():
    # Leader 3 on 5 seeds; 0 trails by about 10 (worse), 4 equals 3 exactly (equivalent at
    # ε = 1), 2 trails by 0.4 with spread 2 (not separable either way).
    seeds = range(5)
    lead = [80.0, 81.0, 79.0, 80.5, 79.5]
    scores = {3: dict(zip(seeds, lead, strict=True)),
              4: dict(zip(seeds, lead, strict=True)),
              0: {s: v - 10 + 0.3 * (s % 2) for s, v in zip(seeds, lead, strict=True)},
              2: {s: v - 0.4 + (2.0 if s % 2 else -2.0) for s, v in
                  zip(seeds, lead, strict=True)}}
    v = plausible_set(scores, 3, epsilon=1.0, alpha=0.05)
    assert {c: x.verdict for c, x in v.items()} == {4: "equivalent", 0: "worse",
                                                     2: "not separable"}
    assert v[0].lo > 1.0 and v[4].hi <= 1.0 and v[2].lo <= 1.0 < v[2].hi
    assert norm.sf(0) == 0.5  # scipy's normal is the one the boundaries use
