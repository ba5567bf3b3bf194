"""Smoke sweeps on local Ray with 2 workers: toy MDP (peer pruner) and Acrobot (AD-DQN)."""

from __future__ import annotations

import io
import json

import pytest

from adrl.errors import ConfigError
from adrl.results import read_table
from adrl.sweep.runner import best_aux_delays, run_sweep
from adrl.sweep.spec import parse_spec
from tests.sweep.conftest import check_storage_agrees_with_table, study_trials

TOY = {"name": "toy-smoke", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
       "profile": "smoke",
       "profiles": {"smoke": {"total_steps": 600, "eval_interval": 200, "eval_episodes": 1,
                              "seeds": 2}},
       "pruner": {"type": "peer"}}


def test_toy_smoke_sweep_storage_and_table_agree_and_rerun_resumes(ray_local, tmp_path):
    spec = parse_spec(TOY)
    out = run_sweep(spec, tmp_path / "s", workers=2, probe=False, stream=io.StringIO())
    table = read_table(tmp_path / "s")
    key = spec.groups[0].key
    assert sorted(table["aux_delay"].unique()) == [0, 1, 2, 3, 4]
    assert set(table["trial_state"]) <= {"COMPLETE", "PRUNED"}
    ref = table[table["aux_delay"] == 0]
    assert set(ref["trial_state"]) == {"COMPLETE"} and ref["step"].max() == 600
    assert sorted(ref["step"].unique()) == [200, 400, 600]
    pruned = table[table["trial_state"] == "PRUNED"]
    # The peer pruner judges beside the running reference: the lowest candidates at step 400
    # (seed means ≈ 40 against the reference's ≈ 46; training is seeded) are stopped there.
    assert not pruned.empty and (pruned.groupby("tune_trial_id")["step"].max() < 600).all()
    # every (candidate, seed) has the same steps for both seeds: decisions were seed-aggregated
    per = table.groupby(["tune_trial_id", "seed"])["step"].apply(tuple)
    assert per.groupby(level=0).nunique().eq(1).all()
    check_storage_agrees_with_table(tmp_path / "s", table, key)
    assert out.best == best_aux_delays(table) and out.best[key] in range(5)

    log = io.StringIO()
    again = run_sweep(spec, tmp_path / "s", workers=2, probe=False, stream=log)
    assert "already finished" in log.getvalue()
    assert again.table.equals(out.table)

    changed = parse_spec({**TOY, "aux_delays": [0, 1]})
    with pytest.raises(ConfigError, match="different design"):
        run_sweep(changed, tmp_path / "s", workers=2, probe=False, stream=io.StringIO())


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
