"""adrl.sweep.run.monitor: the sweep's "best Δτ" uses the report's rules (window score, IQM,
ties)."""

from __future__ import annotations

import pandas as pd

from adrl.report.analysis import analyze
from adrl.report.load import paper_references, trial_summary
from adrl.sweep.run.monitor import best_aux_delays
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


def test_race_candidates_of_different_groups_keep_their_own_rows(tmp_path):
    # A race candidate's id (dt0) repeats in every group: two envs' rows at the same
    # (candidate, seed, step) must both be in the table, each with a sweep-unique trial_id,
    # and a re-report in one group must not drop the other's later rows. Resuming renames a
    # table's old-style ids ("dt0-s0") so one trial never carries two ids.
    import io
    import json
    from types import SimpleNamespace

    from adrl.results import read_table, results_path
    from adrl.sweep.cost.plan import make_plan
    from adrl.sweep.run.monitor import SweepMonitor
    from adrl.sweep.spec import parse_spec, resolve_sweep
    from adrl.sweep.store.log import make_record

    spec = parse_spec({"name": "m", "algo": "ad-ql", "envs": ["toy-tradeoff", "toy-stochastic"],
                       "delays": [3], "aux_delays": [0], "profile": "smoke"})
    monitor = SweepMonitor(resolve_sweep(spec), tmp_path, make_plan(spec, 1, probe=False),
                           io.StringIO(), 1e9)
    trial = SimpleNamespace(config={"work": {"aux_delay": 0}}, trial_id="x")

    def report(group, step, value):
        # what train_segment reports: its log record (written to log/ before it reports)
        rec = {"seed": 0, "return_mean": value, "return_std": 0.0, "return_count": 1,
               "wall_s": 1.0, "metrics": {}}
        record = make_record(group=group.key, candidate="dt0", aux_delay=0, extra={},
                             block=0, step=step, seeds=[rec])
        monitor.on_result(trial, {"step": step, "seeds": json.dumps([rec]), "candidate": "dt0",
                                  "record": json.dumps(record)})

    g1, g2 = spec.groups
    report(g1, 500, 1.0)
    report(g1, 1000, 2.0)
    report(g2, 500, 10.0)  # same (candidate, seed, step) as g1's first row; earlier than its 2nd
    table = monitor.table()
    assert len(table) == 3 and table["trial_id"].nunique() == 2
    assert set(table["trial_id"]) == {f"{g1.key}/dt0-s0", f"{g2.key}/dt0-s0"}
    assert monitor.curves(g1) == {0: {0: {500: 1.0, 1000: 2.0}}}
    assert monitor.curves(g2) == {0: {0: {500: 10.0}}}
    # A row says what trained it, as its record says: "" where that was not a git checkout,
    # never the commit of the run that read the record back.
    assert monitor.commit and set(table["git_commit"]) == {""}
    monitor.flush()
    old = read_table(results_path(tmp_path)).assign(trial_id="dt0-s0")  # a pre-fix table
    old.to_parquet(results_path(tmp_path))
    again = SweepMonitor(resolve_sweep(spec), tmp_path, make_plan(spec, 1, probe=False),
                         io.StringIO(), 1e9)
    assert set(again.table()["trial_id"]) == {f"{g1.key}/dt0-s0", f"{g2.key}/dt0-s0"}
    assert again.curves(g1) == monitor.curves(g1)


def test_the_progress_line_sums_up_groups_racing_side_by_side(tmp_path):
    import io

    from adrl.results import eval_steps
    from adrl.sweep.cost.plan import make_plan
    from adrl.sweep.decide.race import run_race
    from adrl.sweep.run.monitor import SweepMonitor
    from adrl.sweep.spec import parse_spec, resolve_sweep

    spec = parse_spec({"name": "m", "algos": ["ad-ql", "a-ql"], "envs": ["toy-tradeoff"],
                       "delays": [3], "aux_delays": [0, 1], "profile": "smoke"})
    monitor = SweepMonitor(resolve_sweep(spec), tmp_path, make_plan(spec, 1, probe=False),
                           io.StringIO(), 1e9)
    steps = eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
    for group in spec.groups:
        res = run_race(spec.race, group.aux_delays, spec.seeds, steps, {})
        monitor.set_race_states(group, res, frozenset())
    # ad-ql: 2 candidates × the first seed block to the first rung; a-ql (lone): every block
    assert monitor.progress_line().startswith(
        "[sweep] race: 0 of 2 groups decided; 3 segment(s) of 2 group(s) in this round; "
        "0 env steps = 0% of the full grids so far")


def test_the_table_is_compacted_from_the_log_and_each_survives_the_others_loss(tmp_path):
    import io
    import json
    import shutil
    from types import SimpleNamespace

    import pandas as pd

    from adrl.results import conform, read_table, results_path
    from adrl.sweep.cost.plan import make_plan
    from adrl.sweep.run.monitor import SweepMonitor
    from adrl.sweep.spec import parse_spec, resolve_sweep
    from adrl.sweep.store import log

    spec = parse_spec({"name": "m", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
                       "aux_delays": [0, 2], "profile": "smoke"})
    (group,) = spec.groups
    plan = make_plan(spec, 1, probe=False)

    def monitor():
        return SweepMonitor(resolve_sweep(spec), tmp_path, plan, io.StringIO(), 1e9)

    first = monitor()
    for aux in (0, 2):
        for step in (100, 200):
            rec = [{"seed": s, "return_mean": aux * 10.0 + step + s, "return_std": 0.0,
                    "return_count": 1, "wall_s": 1.0, "metrics": {"td_abs": 0.5}}
                   for s in (0, 1)]
            record = log.make_record(group=group.key, candidate=f"dt{aux}", aux_delay=aux,
                                     extra={}, block=0, step=step, seeds=rec)
            log.append(log.segment_log(tmp_path, group.key, f"dt{aux}", 0, 0), record)
            first.on_result(SimpleNamespace(config={"work": {"aux_delay": aux}},
                                            trial_id="x"),
                            {"step": step, "seeds": json.dumps(rec), "candidate": f"dt{aux}",
                             "record": json.dumps(record)})
    table = read_table(tmp_path)
    assert len(table) == 8 and first.notices == []

    # the table lost: rebuilt from the log, one notice
    results_path(tmp_path).unlink()
    rebuilt = monitor()
    assert len(rebuilt.notices) == 1 and "was missing: rebuilt 8 row(s)" in rebuilt.notices[0]
    pd.testing.assert_frame_equal(conform(rebuilt.table()), table)
    rebuilt.flush()  # what the runner does next

    # the log lost (or a sweep made before it): the table's rows kept and logged again
    shutil.rmtree(tmp_path / "log")
    kept = monitor()
    assert len(kept.notices) == 1 and "the log lacked 8 row(s)" in kept.notices[0]
    pd.testing.assert_frame_equal(conform(kept.table()), table)
    assert [p.name for p in log.log_files(tmp_path)] == [f"{log.TABLE_PREFIX}dt0.jsonl",
                                                          f"{log.TABLE_PREFIX}dt2.jsonl"]
    results_path(tmp_path).unlink()  # ... so that losing the table next loses nothing
    pd.testing.assert_frame_equal(conform(monitor().table()), table)

    # a restart that replaced a row in the log: the table's stale row is not brought back
    log.append(log.segment_log(tmp_path, group.key, "dt2", 0, 0), log.make_record(
        group=group.key, candidate="dt2", aux_delay=2, extra={}, block=0, step=100,
        seeds=[{"seed": 0, "return_mean": 120.0, "return_std": 0.0, "return_count": 1,
                "wall_s": 1.0, "metrics": {"td_abs": 0.5}}]))
    table.to_parquet(results_path(tmp_path))
    after = monitor().table()
    assert len(after) == 7  # dt2 seed 0 at 200 was replaced by the restart at 100
    assert not ((after["aux_delay"] == 2) & (after["seed"] == 0) & (after["step"] == 200)).any()


def test_the_progress_line_counts_fresh_seeds_apart_from_the_grid(tmp_path):
    # The full grid is the race's seeds × candidates × budget; the confirmation seeds' steps
    # are named apart, so a race never reads "106 % of the full grid" while it confirms.
    import io

    from adrl.results import eval_steps
    from adrl.sweep.cost.plan import make_plan
    from adrl.sweep.decide.race import run_race
    from adrl.sweep.run.monitor import SweepMonitor
    from adrl.sweep.spec import parse_spec, resolve_sweep
    from adrl.sweep.spec.design import CONFIRM_SEED_BASE

    spec = parse_spec({"name": "m", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
                       "aux_delays": [0, 1], "profile": "smoke", "seeds": 2})
    monitor = SweepMonitor(resolve_sweep(spec), tmp_path, make_plan(spec, 1, probe=False),
                           io.StringIO(), 1e9)
    (group,) = spec.groups
    steps = eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
    monitor.set_race_states(group, run_race(spec.race, group.aux_delays, spec.seeds, steps, {}),
                            frozenset())
    budget = spec.budget.total_steps
    for seed in (0, 1):
        monitor.rows[(group.key, "dt0", seed, budget)] = {"step": budget}
    monitor.rows[(group.key, "dt0", CONFIRM_SEED_BASE, budget)] = {"step": budget}
    grid = 2 * 2 * budget
    line = monitor.progress_line()
    assert f"{2 * budget:,} env steps ({2 * budget:,} in running segments) = " \
        f"{2 * budget / grid:.0%} of the full grid so far, " in line
    assert f"and {budget:,} on fresh seeds" in line
    assert monitor.trained_steps() == {group.key: 2 * budget}
    assert monitor.trained_steps(fresh=True) == {group.key: budget}
