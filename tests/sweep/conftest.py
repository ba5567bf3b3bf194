"""One local Ray session (2 CPUs) shared by every sweep test that needs Ray."""

from __future__ import annotations

import logging
import tempfile
from pathlib import Path

import pandas as pd
import pytest


@pytest.fixture(scope="session")
def ray_local():
    """A 2-CPU local Ray; its temp dir is short (Unix socket paths must stay < 108 chars)."""
    import ray

    temp = tempfile.mkdtemp(prefix="adrl-rt-")
    ray.init(num_cpus=2, _temp_dir=temp, include_dashboard=False, log_to_driver=False,
             logging_level=logging.ERROR)
    yield ray
    ray.shutdown()
    from adrl.sweep.store.layout import reap_stale_ray

    reap_stale_ray(Path(temp))


def study_trials(sweep_dir: Path, key: str):
    """The Optuna trials of one group's study, by Tune trial id."""
    import optuna

    from adrl.sweep.store.layout import open_storage

    study = optuna.load_study(study_name=key, storage=open_storage(sweep_dir))
    # A trial asked for just before a kill -9, which Tune never recorded, is closed as an
    # orphan (FAIL, user attr "orphaned") when the group finishes; it has no table rows.
    return {t.user_attrs["tune_trial_id"]: t for t in study.trials
            if not t.user_attrs.get("orphaned")}


def check_storage_agrees_with_table(sweep_dir: Path, table: pd.DataFrame, key: str) -> None:
    """Optuna states / intermediate values == the table's trial states / seed-mean returns."""
    trials = study_trials(sweep_dir, key)
    assert set(trials) == set(table["tune_trial_id"])
    for tid, rows in table.groupby("tune_trial_id"):
        t = trials[tid]
        state = rows["trial_state"].iloc[0]
        assert (rows["trial_state"] == state).all()
        assert t.state.name == {"COMPLETE": "COMPLETE", "PRUNED": "PRUNED",
                                "FAILED": "FAIL"}[state], tid
        means = rows.groupby("step")["return_mean"].mean()
        assert t.intermediate_values == pytest.approx(means.to_dict()), tid
        assert t.params["aux_delay"] == int(rows["aux_delay"].iloc[0])


def check_race_storage_agrees_with_table(sweep_dir: Path, table: pd.DataFrame, key: str,
                                         spec) -> None:
    """One Optuna trial per (candidate, seed block), mirroring the table's rows of that block."""
    import optuna

    from adrl.results import group_key
    from adrl.sweep.decide.settings import seed_blocks
    from adrl.sweep.store.layout import open_storage

    study = optuna.load_study(study_name=key, storage=open_storage(sweep_dir))
    blocks = seed_blocks(spec.race, spec.seeds)
    in_group = [group_key(*r) == key for r in table[["env", "delay", "noise", "algo"]]
                .itertuples(index=False)]
    table = table[in_group]  # candidate ids (dt0, ...) repeat in every group
    seen = set()
    for t in study.trials:
        tid, b = t.user_attrs["tune_trial_id"], t.user_attrs["block"]
        assert tuple(t.user_attrs["seeds"]) == blocks[b]
        rows = table[(table["tune_trial_id"] == tid) & table["seed"].isin(blocks[b])]
        assert not rows.empty and (rows["aux_delay"] == t.params["aux_delay"]).all()
        state = set(rows["trial_state"])
        assert len(state) == 1
        assert t.state.name == {"COMPLETE": "COMPLETE", "PRUNED": "PRUNED",
                                "FAILED": "FAIL"}[state.pop()], (tid, b)
        means = rows.groupby("step")["return_mean"].mean()
        assert t.intermediate_values == pytest.approx(means.to_dict()), (tid, b)
        seen.add((tid, b))
    blocks_in_table = {(tid, b) for tid, seed in table[["tune_trial_id", "seed"]].itertuples(
        index=False) for b, block in enumerate(blocks) if seed in block}
    assert seen == blocks_in_table
