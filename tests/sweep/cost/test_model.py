"""The cost model by hand: segment costs, rates (the width law, the plan's rates spread over a
spec's groups), longest-first packing."""

from __future__ import annotations

import subprocess
import sys

import pytest

from adrl.sweep.cost import model as M
from adrl.sweep.decide.race import Segment
from tests.sweep.cost.test_simulator import TWO_RATES, two_group_spec


# ---------------------------------------------------------------------------- cost model
def test_segment_seconds_is_seed_steps_over_the_block_rate():
    w = Segment(aux=0, block=1, seeds=(3, 4), start=500, stop=2000)
    assert M.segment_seconds(w, "ad-sac", "Ant-v4", {"ad-sac": 30.0}) == pytest.approx(100.0)


def test_rates_are_looked_up_per_algo_and_env_then_per_algo():
    rates = {("ad-sac", "Ant-v4"): 25.0, "ad-sac": 50.0, ("ad-sac", "Ant-v4", 25): 40.0}
    assert M.rate_for(rates, "ad-sac", "Ant-v4") == 25.0
    assert M.rate_for(rates, "ad-sac", "Hopper-v4") == 50.0
    assert M.rate_for(rates, "ad-sac", "Ant-v4", 25) == 40.0
    assert M.rate_for(rates, "ad-sac", "Ant-v4", 50) == 25.0
    with pytest.raises(KeyError, match="dcac"):
        M.rate_for(rates, "dcac", "Ant-v4")
    with pytest.raises(ValueError, match="nan"):
        M.rate_for({"sac": float("nan")}, "sac", "Ant-v4")


def test_the_width_law_passes_through_its_two_measured_rates():
    # Delay-free SAC on Ant (obs 27) 87; AD-SAC Ant Δ=50 (27 + 50 × 8 = 427) 25 (the anchor).
    assert M.input_width("ad-sac", "Ant-v4", 50) == 427
    assert M.input_width("sac", "Ant-v4", 50) == 27
    assert M.reference_rate("ad-sac", "Ant-v4", 50) == pytest.approx(25.0)
    assert M.reference_rate("sac", "Humanoid-v4", 25) == pytest.approx(
        87.0 * (27 + M.W0) / (376 + M.W0))
    # Under the same law, AD-SAC's rate at SAC's width is SAC's measured one (within W0's
    # rounding): the two anchors fix W0.
    assert 25.0 * (427 + M.W0) / (27 + M.W0) == pytest.approx(87.0, rel=0.01)
    # Humanoid Δ=50's input is ~8× Hopper's, its cost (w + W0) 4.6×.
    assert M.input_width("ad-sac", "Humanoid-v4", 50) / M.input_width(
        "ad-sac", "Hopper-v4", 50) == pytest.approx(7.6, abs=0.1)
    assert M.reference_rate("vdpo", "Ant-v4", 5) == pytest.approx(1 / 0.753)
    assert M.reference_rate("ad-ql", "toy-tradeoff", 5) is None


def test_segment_cost_orders_runner_pairs_in_seconds_or_else_in_seed_steps():
    spec = two_group_spec()
    ad, a = spec.groups
    pairs = [(ad, Segment(0, 0, (0, 1, 2), 0, 500)), (a, Segment(None, 0, (0, 1, 2), 0, 1000))]
    secs = M.segment_cost(spec, TWO_RATES)
    assert [secs(p) for p in pairs] == [1.0, 1.5]
    # A rate missing for one group: seed-steps for every pair (one unit), never a KeyError.
    steps = M.segment_cost(spec, {"ad-ql": 1500.0})
    assert [steps(p) for p in pairs] == [1500.0, 3000.0] == [M.segment_cost(spec)(p)
                                                            for p in pairs]
    assert M.longest_first(pairs, secs) == pairs[::-1]


# ---------------------------------------------------------------------------- packing
def test_longest_first_orders_by_cost_and_keeps_spec_order_on_ties():
    items = [("a", 2.0), ("b", 3.0), ("c", 2.0), ("d", 1.0), ("e", 3.0)]
    out = M.longest_first(items, lambda x: x[1])
    assert [x[0] for x in out] == ["b", "e", "a", "c", "d"]
    assert M.longest_first([], lambda x: 1.0) == []
    with pytest.raises(ValueError):
        M.longest_first([1], lambda x: float("nan"))


def test_the_plans_rates_per_group_win_over_its_algorithms():
    spec = two_group_spec()
    rates = M.model_rates(spec, {**TWO_RATES, ("ad-ql", "toy-tradeoff", 5): 700.0})
    assert rates[("ad-ql", "toy-tradeoff", 5)] == 700.0
    assert rates[("a-ql", "toy-tradeoff", 5)] == 2000.0  # the algorithm's, spread (here × 1)


@pytest.mark.parametrize("module", ["model", "simulator"])
def test_the_cost_modules_import_without_ray_or_the_runner(module: str):
    code = (f"import sys, adrl.sweep.cost.{module}; "
            "bad = [m for m in ('ray', 'adrl.sweep.run.runner', 'adrl.sweep.run.monitor', "
            "'adrl.sweep.run.trainable', 'adrl.trial') if m in sys.modules]; print(bad)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout
    assert out.strip() == "[]"
