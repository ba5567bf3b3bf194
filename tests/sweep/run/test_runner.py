"""Smoke sweeps on local Ray: the toy race on 1 and 2 workers, Acrobot (AD-DQN), TPE."""

from __future__ import annotations

import io
import json
import sys

import pandas as pd
import pytest

from adrl.errors import ConfigError
from adrl.results import diagnostic_columns, read_table
from adrl.sweep.run.runner import run_sweep
from adrl.sweep.spec import parse_spec
from adrl.tb import read_scalars
from tests.sweep.conftest import (
    check_race_storage_agrees_with_table,
    check_storage_agrees_with_table,
    study_trials,
)

TOY = {"name": "toy-smoke", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
       "profile": "smoke",
       "profiles": {"smoke": {"total_steps": 600, "eval_interval": 200, "eval_episodes": 1,
                              "seeds": 4}},
       # A low confidence, so that a 600-step run already drops candidates (at 95 % nothing
       # separates at this budget). The race decides on whole rungs, so its decisions are a
       # pure function of (spec, seeds) and this test can name them.
       # The race before issue 20 (α split evenly, per pair): its decisions here are the ones
       # this test names by hand; the new defaults are checked in tests/sweep/decide/test_race.py.
       "pruner": {"type": "race", "rungs": [0.34, 1.0], "confidence": 0.6, "seeds_min": 2,
                  "seeds_step": 2, "spending": "bonferroni", "holm": False, "pool": False,
                  "futility_min_seeds": 2, "futility_spread": "point", "epsilon": 0.0},
       "env_kwargs": {"q": 0.1}}  # the toy's default, recorded in every row
NOT_VALUES = ("wall_s", "git_commit")  # timing and checkout, not results


def test_toy_race_is_identical_on_one_and_two_workers_and_rerun_resumes(ray_local, tmp_path):
    spec = parse_spec(TOY)
    one = run_sweep(spec, tmp_path / "w1", workers=1, probe=False, stream=io.StringIO())
    two = run_sweep(spec, tmp_path / "w2", workers=2, probe=False, stream=io.StringIO())
    t1, t2 = read_table(tmp_path / "w1"), read_table(tmp_path / "w2")
    # every cell but wall-clock and checkout: returns, states, ids, diagnostics
    pd.testing.assert_frame_equal(t1.drop(columns=list(NOT_VALUES)),
                                  t2.drop(columns=list(NOT_VALUES)))
    assert one.answers == two.answers
    key = spec.groups[0].key
    answer = two.answers[key]
    # Block 0 (seeds 0, 1) runs to the rung at 400 (0.34 of 600, rounded up to an
    # evaluation); Δτ=4 trails the leader there and is dropped; at 600 Δτ=1 and Δτ=0 are (the
    # reference only at the last rung); Δτ=2 and 3 get block 1 (seeds 2, 3), trained straight
    # to 600, after which Δτ=3 is dropped: Δτ=2 alone is plausible (at this 60 % confidence).
    # (Trial values v2: block 0's restore at the rung no longer skips an episode seed.)
    assert answer["dropped_at"] == {"4": 400, "3": 600, "0": 600, "1": 600}
    assert answer["plausible"] == [2] and answer["best"] == 2 and answer["decisive"]
    assert answer["env_steps"] == {"0": 1200, "1": 1200, "2": 2400, "3": 2400, "4": 800}
    assert answer["spend"] == pytest.approx(8000 / 12000)
    assert answer["confidence"] == 0.6 and answer["seeds_needed"] is None
    assert answer["line"] == (
        "toy-tradeoff Δ=5 ad-ql: Use Δτ = 2. Δτ = 0, 1, 3, 4 are worse. Tested at 60 % "
        "confidence; 67 % of the full grid's env steps.")
    assert answer["worse"] == [0, 1, 3, 4] and answer["evidence"]["2"] == {"verdict": "best"}
    states = {k: set(v) for k, v in t2.groupby("aux_delay")["trial_state"]}
    assert states == {0: {"COMPLETE"}, 1: {"COMPLETE"}, 2: {"COMPLETE"}, 3: {"COMPLETE"},
                      4: {"PRUNED"}}
    assert t2[t2["aux_delay"] == 4]["step"].max() == 400
    assert sorted(t2[t2["aux_delay"] == 1]["seed"].unique()) == [0, 1]
    check_race_storage_agrees_with_table(tmp_path / "w2", t2, key, spec)
    assert (t2["env_kwargs"] == '{"q": 0.1}').all()
    # AD-QL's diagnostics are columns of the table, and TensorBoard runs per (Δτ, seed)
    assert {"td_abs", "td_abs_aux", "q_states", "epsilon"} <= set(diagnostic_columns(t2))
    board = read_scalars(tmp_path / "w2" / "tb" / key / "dt4-s1")
    rows = t2[(t2["aux_delay"] == 4) & (t2["seed"] == 1)].sort_values("step")
    assert [s for s, _ in board["eval/return_mean"]] == rows["step"].tolist() == [200, 400]
    assert [v for _, v in board["train/td_abs"]] == pytest.approx(rows["td_abs"].tolist())
    runs = sorted(p.name for p in (tmp_path / "w2" / "tb" / key).iterdir())
    assert len(runs) == t2.groupby(["aux_delay", "seed"]).ngroups == 14
    import optuna

    from adrl.sweep.store.layout import open_storage

    attrs = optuna.load_study(study_name=key, storage=open_storage(tmp_path / "w2")).user_attrs
    assert attrs["env"] == "toy-tradeoff" and attrs["delay"] == 5 and attrs["total_steps"] == 600
    assert attrs["pruner"] == "race" and attrs["env_kwargs"] == {"q": 0.1}
    assert two.best == {key: answer["best"]}

    log = io.StringIO()
    again = run_sweep(spec, tmp_path / "w2", workers=2, probe=False, stream=log)
    assert "already finished" in log.getvalue() and answer["line"] in log.getvalue()
    assert again.table.equals(two.table)

    changed = parse_spec({**TOY, "eval_delay": "random"})  # what the trials compute
    with pytest.raises(ConfigError, match="different design"):
        run_sweep(changed, tmp_path / "w2", workers=2, probe=False, stream=io.StringIO())


def test_acrobot_smoke_sweep_prunes_all_but_the_reference(ray_local, tmp_path):
    spec = parse_spec({
        "name": "acro-smoke", "algo": "ad-dqn", "envs": ["Acrobot-v1"], "delays": [10],
        "noises": [0.1], "aux_delays": [0, 3, 5], "profile": "smoke",
        "profiles": {"smoke": {"total_steps": 1200, "eval_interval": 400, "eval_episodes": 1,
                               "seeds": 2, "hparams": {"learning_starts": 300,
                                                       "eps_decay_steps": 800,
                                                       "buffer_size": 1200}}},
        # Acrobot returns are <= 0, so a threshold at 1 condemns every candidate it may judge.
        "pruner": {"type": "threshold", "lower": 1.0},
    })
    run_sweep(spec, tmp_path / "a", workers=2, probe=False, stream=io.StringIO())
    table = read_table(tmp_path / "a")
    states = table.groupby("aux_delay")["trial_state"].first().to_dict()
    assert states == {0: "COMPLETE", 3: "PRUNED", 5: "PRUNED"}
    last = table.groupby("aux_delay")["step"].max().to_dict()
    # Judged at their first step (400); a candidate that got there before the reference is
    # judged at its next report, so it may show one more evaluation.
    assert last[0] == 1200 and last[3] in (400, 800) and last[5] in (400, 800)
    trials = study_trials(tmp_path / "a", spec.groups[0].key)
    assert sorted(t.user_attrs.get("pruned_at_step", -1) for t in trials.values()) == [-1, 400,
                                                                                        400]
    assert (table["return_mean"] <= 0).all() and (table["noise"] == 0.1).all()
    check_storage_agrees_with_table(tmp_path / "a", table, spec.groups[0].key)


def test_tpe_search_over_an_extra_hyper_parameter(ray_local, tmp_path):
    spec = parse_spec({
        "name": "tpe", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
        "aux_delays": [0, 2], "profile": "smoke", "num_samples": 3, "pruner": "none",
        "search": {"epsilon": {"type": "uniform", "low": 0.05, "high": 0.3}},
        "profiles": {"smoke": {"total_steps": 300, "eval_interval": 150, "eval_episodes": 1,
                               "seeds": 1}},
    })
    assert spec.sampler == "tpe"
    run_sweep(spec, tmp_path / "t", workers=2, probe=False, stream=io.StringIO())
    table = read_table(tmp_path / "t")
    assert table["tune_trial_id"].nunique() == 3 and set(table["trial_state"]) == {"COMPLETE"}
    eps = {json.loads(h)["epsilon"] for h in table["hparams"]}
    assert len(eps) == 3 and all(0.05 <= e <= 0.3 for e in eps)
    check_storage_agrees_with_table(tmp_path / "t", table, spec.groups[0].key)


def test_the_table1_spec_gives_every_method_a_row_on_all_seeds(ray_local, tmp_path):
    # sweeps/mujoco-table1.yaml's smoke profile on one of its tasks: every method of the
    # paper's Table 1 (and the two references) is one lone candidate, trained on every seed to
    # the end, and lands in the normalized-score and robustness tables.
    from adrl.report.build import build_report
    from adrl.sweep.command import SPEC_DIR
    from adrl.sweep.spec import load_spec

    # Δ=5 instead of the spec's 25: the wiring is the same, and DC/AC's per-Δ actor passes
    # and VDPO's belief tokens cost a third of the test's time at Δ=25.
    spec = load_spec(SPEC_DIR / "mujoco-table1.yaml",
                     {"profile": "smoke", "envs": ["Reacher-v4"], "delays": [5]})
    methods = ["ad-sac", "a-sac", "dcac", "dida", "bpql", "vdpo"]
    assert spec.algos == (*methods, "sac", "random")
    run_sweep(spec, tmp_path, workers=2, probe=False, stream=io.StringIO())
    table = read_table(tmp_path)
    finals = table[table["step"] == 400]
    assert sorted(finals["algo"].unique()) == sorted(spec.algos)
    for algo, rows in finals.groupby("algo"):
        assert sorted(rows["seed"]) == [0, 1], algo
        assert set(rows["trial_state"]) == {"COMPLETE"}, algo
    assert table["trial_id"].nunique() == 2 * len(spec.algos)
    answers = json.loads((tmp_path / "race.json").read_text())
    assert {a["algo"]: a["seeds"] for a in answers.values()} == {
        "ad-sac": {"0": [0, 1]}, **{a: {"-": [0, 1]} for a in spec.algos[1:]}}
    report = build_report(tmp_path, tmp_path / "report", n_boot=200)
    normalized = report.tables["normalized_scores"].csv
    assert sorted(normalized["algo"]) == sorted(methods)
    assert set(normalized["reference"]) == {"measured@400"}
    assert normalized.set_index("algo")["n_seeds"].to_dict() == dict.fromkeys(methods, 2)
    from adrl.report.analysis import method_ranking

    wide = report.tables["normalized_scores"]
    best, _ = method_ranking(normalized)
    assert wide.headers[-1] == "best" and best in methods and wide.rows[0][-1].startswith(best)
    robust = report.tables["robustness"].csv
    assert set(methods) <= set(robust["algo"])
    assert robust[robust["algo"].isin(methods)]["random_mean"].notna().all()


def test_groups_racing_side_by_side_give_the_same_table_on_one_and_two_workers(ray_local,
                                                                             tmp_path):
    # Two groups whose candidates share ids (dt0, dt1) race in common Tune rounds: each
    # group's rows stay its own, and the worker count changes no value.
    # With confirm_seeds each group's answer is then re-trained with Δτ=0 on seeds 4 and 5.
    raw = {**TOY, "name": "two-groups", "delays": [3, 4], "aux_delays": [0, 1],
           "profiles": {"smoke": {"total_steps": 400, "eval_interval": 200,
                                  "eval_episodes": 1, "seeds": 4}}, "confirm_seeds": 2}
    spec = parse_spec(raw)
    one = run_sweep(spec, tmp_path / "w1", workers=1, probe=False, stream=io.StringIO())
    two = run_sweep(spec, tmp_path / "w2", workers=2, probe=False, stream=io.StringIO())
    t1, t2 = read_table(tmp_path / "w1"), read_table(tmp_path / "w2")
    pd.testing.assert_frame_equal(t1.drop(columns=list(NOT_VALUES)),
                                  t2.drop(columns=list(NOT_VALUES)))
    assert one.answers == two.answers and set(two.answers) == {g.key for g in spec.groups}
    assert t2.groupby("delay")["trial_id"].nunique().to_dict() == {
        d: int(t2[t2["delay"] == d].groupby(["aux_delay", "seed"]).ngroups) for d in (3, 4)}
    assert t2["trial_id"].nunique() == t2.groupby(["delay", "aux_delay", "seed"]).ngroups
    for group in spec.groups:
        check_race_storage_agrees_with_table(tmp_path / "w2", t2, group.key, spec)
        conf = two.answers[group.key]["confirm"]
        fresh = list(spec.confirm_seed_ids)
        rows = t2[(t2["delay"] == group.delay) & t2["seed"].isin(fresh)]
        assert conf["seeds"] == fresh and {conf["best"], conf["reference"]} == {0, 1}
        assert set(rows["trial_state"]) == {"CONFIRM"} and set(rows["aux_delay"]) == {0, 1}
        assert rows["step"].max() == 400 and len(rows) == 2 * 2 * 2  # 2 Δτ × 2 seeds × 2 evals
        final = rows[rows["step"] == 400].pivot(index="seed", columns="aux_delay",
                                                values="return_mean")
        gain = (final[conf["best"]] - final[conf["reference"]]).mean()
        assert conf["gain"] == pytest.approx(gain)
    # the report's tables never mix the fresh seeds into the race's comparisons
    assert not t2[t2["trial_state"] == "COMPLETE"]["seed"].isin(spec.confirm_seed_ids).any()


def test_a_failing_group_leaves_the_others_racing_and_is_recorded(ray_local, tmp_path):
    # a-ql diverges at its first evaluation (q_init overflows: DivergenceError); it races in
    # the same rounds as ad-ql's candidates, is recorded FAILED with its rows kept, and ad-ql's
    # race ends as it would alone.
    raw = {**TOY, "name": "one-fails", "delays": [3], "aux_delays": [0, 1], "retries": 0,
           "algos": ["ad-ql", "a-ql"], "algo_hparams": {"a-ql": {"q_init": 1e308, "lr": 0.5}},
           "profiles": {"smoke": {"total_steps": 400, "eval_interval": 200,
                                  "eval_episodes": 1, "seeds": 4}}}
    raw.pop("algo")
    spec = parse_spec(raw)
    out = io.StringIO()
    outcome = run_sweep(spec, tmp_path / "s", workers=2, probe=False, stream=out)
    table = read_table(tmp_path / "s")
    bad, good = spec.groups[1].key, spec.groups[0].key
    assert f"[sweep] {bad}: Δτ=None failed after 0 retries" in out.getvalue()
    assert "DivergenceError" in out.getvalue()
    # it failed before its first report: no row of it (nothing it computed is lost)
    assert set(table["algo"]) == {"ad-ql"}
    answers = outcome.answers
    assert answers[bad]["line"].endswith(": No Δτ to choose, and it failed: no score (see its "
                                         "trials' errors).")
    assert answers[bad]["plausible"] == [] and answers[bad]["dropped_at"] == {"-": 0}
    assert json.loads((tmp_path / "s" / "race" / bad / "failed.json").read_text()) == [None]
    alone = run_sweep(parse_spec({**raw, "algos": ["ad-ql"], "algo_hparams": {}}),
                      tmp_path / "alone", workers=2, probe=False, stream=io.StringIO())
    # the same answer, of another spec (its design's name aside)
    assert {k: v for k, v in answers[good].items() if k != "design"} == \
        {k: v for k, v in alone.answers[good].items() if k != "design"}


def test_tunes_pickles_from_before_the_rooms_load_while_restoring():
    """A tuner.pkl written before sweep/ had rooms names adrl.sweep.pruning (and .monitor,
    .cluster): the restore maps them to the new modules, and only while it restores."""
    import pickle

    from adrl.sweep.run import runner
    from adrl.sweep.run.optuna_pruning import OptunaPruningScheduler

    old = b"cadrl.sweep.pruning\nOptunaPruningScheduler\n."
    with pytest.raises(ModuleNotFoundError):
        pickle.loads(old)
    with runner._pre_move_names():
        assert pickle.loads(old) is OptunaPruningScheduler
        assert pickle.loads(b"cadrl.sweep.monitor\nMonitorProxy\n.") is runner.MonitorProxy
    assert "adrl.sweep.pruning" not in sys.modules
