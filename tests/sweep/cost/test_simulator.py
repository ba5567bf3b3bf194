"""The simulator of the rounds by hand: list scheduling, barrier vs per-group, the critical path,
utilization, ties, determinism, a stored table, and the plan's lines."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pandas as pd
import pytest

from adrl.sweep.cost import model as M
from adrl.sweep.cost import simulator as S
from adrl.sweep.decide.race import run_race
from adrl.sweep.spec import parse_spec

FIXTURES = Path(__file__).resolve().parents[3] / "benchmarks" / "fixtures"
SMOKE = {"total_steps": 1000, "eval_interval": 250, "eval_episodes": 1, "seeds": 3}


def lone_groups_spec(race: bool = True):
    """Four one-candidate groups (Δ = 2, 3, 4, 5), 2 seeds (one block), 1200 steps."""
    return parse_spec({
        "name": "lone", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [2, 3, 4, 5],
        "aux_delays": [0], "profile": "smoke",
        "profiles": {"smoke": {"total_steps": 1200, "eval_interval": 600, "eval_episodes": 1,
                               "seeds": 2}},
        "pruner": {"type": "race", "rungs": [1.0], "epsilon": 0.0} if race else "none"})


# Group Δ=d's only job: 1200 steps × 2 seeds / rate → 1, 2, 2, 3 s in spec order.
LONE_RATES = {("ad-ql", "toy-tradeoff", 2): 2400.0, ("ad-ql", "toy-tradeoff", 3): 1200.0,
              ("ad-ql", "toy-tradeoff", 4): 1200.0, ("ad-ql", "toy-tradeoff", 5): 800.0}


def two_group_spec():
    """AD-QL (Δτ 0, 1: a race with looks at 500 and 1000) beside A-QL (one candidate)."""
    return parse_spec({
        "name": "two", "algos": ["ad-ql", "a-ql"], "envs": ["toy-tradeoff"], "delays": [5],
        "aux_delays": [0, 1], "profile": "smoke", "profiles": {"smoke": SMOKE},
        "pruner": {"type": "race", "rungs": [0.5, 1.0], "epsilon": 0.0}})


def two_group_curves(spec, group):
    """Δτ 1 differs from Δτ 0 by +5, −5, +1 on seeds 0, 1, 2: nothing is dropped at 500 (Δτ 0
    is protected there, Δτ 1 leads), nothing settles at 1000 (ε = 0): the race takes both
    looks and ends, its one seed block spent."""
    steps = (250, 500, 750, 1000)
    diff = {0: 5.0, 1: -5.0, 2: 1.0}
    return {c: {s: {t: 10.0 * s + (diff[s] if c == 1 else 0.0) for t in steps}
                for s in spec.seeds} for c in group.aux_delays}


# Both rounds of the race: 2 segments of 500 steps × 3 seeds at 1500/s = 1 s each; A-QL's
# block 1000 × 3 / 2000 = 1.5 s.
TWO_RATES = {"ad-ql": 1500.0, "a-ql": 2000.0}


@pytest.fixture
def blocks(monkeypatch):
    """The hand computations below are of seed-block segments; a tabular block is split into
    one segment per seed (:func:`adrl.sweep.cost.model.per_seed_segments`), tested apart."""
    monkeypatch.setattr(M, "per_seed_segments", lambda algo: False)


# ---------------------------------------------------------------------------- the simulator
def _job(seconds: float, name: str = "g") -> S.Job:
    return S.Job(name, 0, 0, 0, (0,), 0, 1, seconds)


def test_list_scheduling_by_hand_spec_order_against_longest_first():
    # Jobs of 1, 2, 2, 3 s on 2 workers. Spec order: w1 1 (0-1), w2 2 (0-2), w1 2 (1-3),
    # w2 3 (2-5) → 5 s. Longest first: 3 | 2, then 2 on w2 (2-4), 1 on w1 (3-4) → 4 s.
    jobs = [_job(x) for x in (1.0, 2.0, 2.0, 3.0)]
    spec_order = S.list_schedule(jobs, 2)
    assert max(j.ended for j in spec_order) == 5.0
    assert [j.began for j in spec_order] == [0.0, 0.0, 1.0, 2.0]
    lpt = S.list_schedule(M.longest_first(jobs, lambda j: j.seconds), 2)
    assert max(j.ended for j in lpt) == 4.0


def test_simulated_lone_groups_spec_order_barrier_against_longest_first(blocks):
    spec = lone_groups_spec()
    bar = S.simulate(spec, LONE_RATES, 2, "barrier")
    new = S.simulate(spec, LONE_RATES, 2, "per-group")
    assert [j.seconds for j in sorted(bar.jobs, key=lambda j: j.group)] == [1, 2, 2, 3]
    assert (bar.makespan, new.makespan) == (5.0, 4.0)
    # Utilization = busy / (workers × makespan) = 8 / (2 × 5) and 8 / (2 × 4).
    assert bar.work == new.work == 8.0
    assert bar.utilization == pytest.approx(0.8) and new.utilization == pytest.approx(1.0)
    # Each group is one round of one job: the critical path is the longest job.
    assert new.critical_path == S.CriticalPath("toy-tradeoff_d5_p0_ad-ql", (3.0,))
    assert new.lower_bound == max(3.0, 8.0 / 2) == 4.0


def test_without_the_race_groups_run_one_after_the_other_today(blocks):
    # pruner none: one Tune experiment per group, in turn (runner._run_group) → 1+2+2+3 s;
    # per-group: every trial ready at once, longest first → 4 s.
    spec = lone_groups_spec(race=False)
    assert spec.race is None
    bar = S.simulate(spec, LONE_RATES, 2, "barrier")
    new = S.simulate(spec, LONE_RATES, 2, "per-group")
    assert (bar.makespan, new.makespan) == (8.0, 4.0)
    assert bar.full_grid == pytest.approx(8.0) and len(new.jobs) == 4


def test_a_short_group_does_not_wait_for_a_long_ones_rounds(blocks):
    # 3 workers. Barrier: round 0 = AD-QL's two 1-s segments + A-QL's 1.5-s block → 1.5 s;
    # round 1 = AD-QL's two 1-s segments → 2.5 s. Per-group: AD-QL's round 1 starts at 1 s,
    # ends at 2 s; A-QL ends at 1.5 s → 2 s.
    spec = two_group_spec()
    bar = S.simulate(spec, TWO_RATES, 3, "barrier", two_group_curves)
    new = S.simulate(spec, TWO_RATES, 3, "per-group", two_group_curves)
    assert bar.makespan == pytest.approx(2.5) and new.makespan == pytest.approx(2.0)
    assert bar.work == new.work == pytest.approx(5.5)
    assert bar.utilization == pytest.approx(5.5 / 7.5)
    assert new.utilization == pytest.approx(5.5 / 6.0)
    # The critical path: AD-QL's two rounds (1 s each) beat A-QL's one 1.5-s round.
    assert new.critical_path == bar.critical_path == S.CriticalPath(
        "toy-tradeoff_d5_p0_ad-ql", (1.0, 1.0))
    assert new.critical_path.seconds == 2.0 and new.lower_bound == 2.0
    rounds = sorted((j.group, j.round, j.start, j.stop, j.began) for j in new.jobs)
    assert rounds == [("toy-tradeoff_d5_p0_a-ql", 0, 0, 1000, 0.0),
                      ("toy-tradeoff_d5_p0_ad-ql", 0, 0, 500, 0.0),
                      ("toy-tradeoff_d5_p0_ad-ql", 0, 0, 500, 0.0),
                      ("toy-tradeoff_d5_p0_ad-ql", 1, 500, 1000, 1.0),
                      ("toy-tradeoff_d5_p0_ad-ql", 1, 500, 1000, 1.0)]


def test_per_group_feeds_the_longest_ready_segment_to_a_free_worker(blocks):
    # 1 worker: A-QL's 1.5-s block goes first (longest), then AD-QL's round 0, then round 1.
    spec = two_group_spec()
    new = S.simulate(spec, TWO_RATES, 1, "per-group", two_group_curves)
    assert [(j.group[-5:], j.began) for j in new.jobs] == [
        ("_a-ql", 0.0), ("ad-ql", 1.5), ("ad-ql", 2.5), ("ad-ql", 3.5),
        ("ad-ql", 4.5)]
    assert new.makespan == pytest.approx(5.5) and new.utilization == pytest.approx(1.0)


def test_a_tabular_block_is_simulated_as_one_segment_per_seed():
    # As the runner does: AD-QL's rounds are 2 candidates × 3 seeds of 500 steps at 1500/s
    # (1/3 s each), A-QL's lone block 3 seeds × 1000 / 2000 (0.5 s each). On 3 workers A-QL's
    # three go first (longest), then each AD-QL round in two waves: 0.5 + 4 × 1/3 = 11/6 s,
    # the 5.5 s of work with no worker idle (blocks: 2 s, 92 % busy).
    spec = two_group_spec()
    new = S.simulate(spec, TWO_RATES, 3, "per-group", two_group_curves)
    assert len(new.jobs) == 3 + 2 * 6 and all(len(j.seeds) == 1 for j in new.jobs)
    assert new.work == pytest.approx(5.5)
    assert new.makespan == pytest.approx(11 / 6) and new.utilization == pytest.approx(1.0)
    ad = sorted((j.round, j.aux, j.seeds) for j in new.jobs if j.group.endswith("ad-ql"))
    assert ad == [(r, a, (s,)) for r in (0, 1) for a in (0, 1) for s in (0, 1, 2)]


# ---------------------------------------------------------------------------- invariants
def test_rounds_wait_for_their_own_group_and_the_barrier_for_everyone():
    from adrl.sweep.spec import load_spec

    spec = load_spec(Path(__file__).resolve().parents[3] / "sweeps" / "toy.yaml",
                     {"profile": "quick", "delays": [4, 5]})
    rates = {"ad-ql": 3000.0}
    for sched in S.SCHEDULERS:
        sim = S.simulate(spec, rates, 4, sched, S.synthetic(1))
        events = sorted([(j.began, 1) for j in sim.jobs] + [(j.ended, -1) for j in sim.jobs],
                        key=lambda e: (e[0], e[1]))
        running = 0
        for _, d in events:
            running += d
            assert running <= 4
        for g in {j.group for j in sim.jobs}:
            mine = [j for j in sim.jobs if j.group == g]
            for r in range(1, max(j.round for j in mine) + 1):
                assert min(j.began for j in mine if j.round == r) >= max(
                    j.ended for j in mine if j.round == r - 1) - 1e-9
        if sched == "barrier":  # no job of round r + 1 of any group before all of round r
            for r in range(1, max(j.round for j in sim.jobs) + 1):
                assert min(j.began for j in sim.jobs if j.round == r) >= max(
                    j.ended for j in sim.jobs if j.round == r - 1) - 1e-9
        assert sim.makespan >= sim.lower_bound - 1e-9
    bar = S.simulate(spec, rates, 4, "barrier", S.synthetic(1))
    new = S.simulate(spec, rates, 4, "per-group", S.synthetic(1))
    assert new.work == pytest.approx(bar.work)  # the same decisions, whatever the timing
    assert new.critical_path == bar.critical_path


def test_same_inputs_same_schedule_and_the_curves_are_seeded():
    spec = two_group_spec()
    a = S.simulate(spec, TWO_RATES, 2, "per-group", S.synthetic(3))
    b = S.simulate(spec, TWO_RATES, 2, "per-group", S.synthetic(3))
    assert a == b and a.jobs == b.jobs
    g = spec.groups[0]
    assert S.synthetic(3)(spec, g) == S.synthetic(3)(spec, g)
    assert S.synthetic(3)(spec, g) != S.synthetic(4)(spec, g)


def test_stored_curves_replay_the_races_own_spend():
    # The toy's stored 100-seed grid: the simulated work at one rate is the race's env steps
    # over that rate (run_race on the whole table decides the same thing round by round).
    from adrl.results import eval_steps
    from adrl.sweep.spec import load_spec

    table = pd.read_parquet(FIXTURES / "toy_tradeoff_d5_200k.parquet")
    spec = load_spec(Path(__file__).resolve().parents[3] / "sweeps" / "toy.yaml",
                     {"profile": "quick"})
    curves = S.table_curves(table)
    sim = S.simulate(spec, {"ad-ql": 1000.0}, 3, "per-group", curves)
    group = spec.groups[0]
    res = run_race(spec.race_for(group), group.aux_delays, spec.seeds,
                   eval_steps(spec.budget.total_steps, spec.budget.eval_interval),
                   curves(spec, group))
    assert res.finished
    assert sim.work == pytest.approx(sum(res.env_steps.values()) / 1000.0)
    assert sim.work / sim.full_grid == pytest.approx(res.spend)
    # A table with fewer seeds than the race asks for is refused, naming what is missing.
    with pytest.raises(ValueError, match="curves lack"):
        S.simulate(spec, {"ad-ql": 1000.0}, 3, "per-group",
                   S.table_curves(table[table["seed"] < 2]))


def test_bad_arguments_are_refused():
    spec = two_group_spec()
    with pytest.raises(ValueError, match="scheduler"):
        S.simulate(spec, TWO_RATES, 2, "fifo")
    with pytest.raises(ValueError, match="workers"):
        S.simulate(spec, TWO_RATES, 0)


# ---------------------------------------------------------------------------- the plan
def test_plan_lines_compare_both_schedulers_in_three_lines():
    spec = two_group_spec()
    lines = S.plan_lines(spec, 3, {"ad-ql": 1500.0, "a-ql": 2000.0})
    assert len(lines) == 3
    assert "3 worker(s)" in lines[0] and "probe rates" in lines[0]
    assert lines[1].startswith("[sweep]     the runner's per-group rounds, longest first ")
    assert "with one barrier per round instead" in lines[1] and "today" not in lines[1]
    assert "critical path" in lines[2] and "bound" in lines[2]
    assert S.plan_lines(spec, 3, None) == [
        "[sweep]   not simulated: no probe rate and no reference rate for a-ql, ad-ql "
        "(drop --no-probe)"]


def test_plan_lines_name_the_runner_of_a_spec_without_the_race():
    spec = dataclasses.replace(two_group_spec(), race=None)
    line = S.plan_lines(spec, 3, TWO_RATES)[1]
    assert line.startswith("[sweep]     the runner's groups one after the other ")
    assert "all groups' trials at once, longest first" in line


def test_plan_lines_name_where_the_rates_come_from():
    spec = two_group_spec()
    line = S.plan_lines(spec, 3, {("ad-ql", "toy-tradeoff", 5): 700.0,
                                  ("a-ql", "toy-tradeoff", 5): 2000.0})[0]
    assert "the plan's rates per (algo, env, Δ)" in line


def test_plan_only_prints_the_simulation(tmp_path, monkeypatch, capsys):
    from adrl.sweep import command
    from adrl.sweep.cost import plan as plan_mod
    from adrl.sweep.cost.probe_cache import CACHE_ENV
    from tests.sweep.test_command import sweep_args

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv(CACHE_ENV, str(tmp_path / "probes.json"))
    monkeypatch.setattr(plan_mod, "probe_costs",
                        lambda spec, steps, algo=None, **kw: {"learning steps": 1 / 1500,
                                                              "eval episodes": 0.01})
    code, _ = command.run(sweep_args("--spec", "toy", "--profile", "smoke", "--plan-only",
                                     "--workers", "3"))
    out = capsys.readouterr().out
    assert code == 0 and "simulated on 3 worker(s)" in out and "critical path" in out

