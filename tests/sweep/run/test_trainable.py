"""The block trainable (a candidate's seeds as one batched trial), run in-process with
``tune.report`` captured (no Ray session)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
import ray.tune

from adrl.errors import DivergenceError
from adrl.sweep.run.trainable import _metrics, candidate_params, eval_steps, train_candidate
from adrl.sweep.spec import parse_spec
from adrl.trial import EvalRecord, run_trial


def _spec(**changes):
    raw = {"name": "t", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
           "profile": "smoke", "profiles": {"smoke": {"total_steps": 250, "eval_interval": 100,
                                                      "eval_episodes": 1, "seeds": [4, 9]}}}
    raw.update(changes)
    return parse_spec(raw)


class _Capture:
    def __init__(self, keep: Path, checkpoint=None):
        self.reports: list[dict] = []
        self.keep = keep
        self.checkpoint = checkpoint

    def report(self, metrics, checkpoint=None):
        self.reports.append(dict(metrics))
        if checkpoint is not None:
            dst = self.keep / f"step{metrics['step']}"
            shutil.copytree(checkpoint.path, dst)

    def get_checkpoint(self):
        return self.checkpoint


def test_eval_steps_and_candidate_params():
    assert eval_steps(250, 100) == [100, 200, 250]
    assert eval_steps(200, 100) == [100, 200]
    assert candidate_params({"aux_delay": 2, "lr": 0.1}) == (2, {"lr": 0.1})


def test_metrics_are_seed_means():
    recs = [EvalRecord(100, r, 0.0, 1, 1.0, 10.0) for r in (2.0, 6.0)]
    m = _metrics(100, recs, (4, 9))
    assert m["score"] == 4.0 and m["score_std"] == 2.0 and m["env_steps"] == 200
    assert [s["seed"] for s in json.loads(m["seeds"])] == [4, 9]


def test_seeds_report_together_and_match_a_direct_block_run(tmp_path, monkeypatch):
    spec = _spec()
    cap = _Capture(tmp_path)
    monkeypatch.setattr(ray.tune, "report", cap.report)
    monkeypatch.setattr(ray.tune, "get_checkpoint", cap.get_checkpoint)
    train_candidate({"aux_delay": 1}, spec=spec, group=spec.groups[0])
    assert [r["step"] for r in cap.reports] == [100, 200, 250]
    # The trainable changes nothing about the block's run: every seed's records are those of
    # the block run directly, and (the tabular learners run per seed) of the seed alone.
    config = spec.trial_config(spec.groups[0], 1, spec.seeds[0])
    block = run_trial(config, seeds=spec.seeds)
    for seed, mine in zip(spec.seeds, block, strict=True):
        got = [next(s for s in json.loads(r["seeds"]) if s["seed"] == seed)
               for r in cap.reports]
        assert [g["return_mean"] for g in got] == [r.return_mean for r in mine]
        assert [g["return_std"] for g in got] == [r.return_std for r in mine]
        assert [g["metrics"] for g in got] == [r.metrics for r in mine]
        (solo,) = run_trial(spec.trial_config(spec.groups[0], 1, seed))
        assert [r.return_mean for r in solo] == [r.return_mean for r in mine]
    for report, step in zip(cap.reports, (100, 200, 250), strict=True):
        recs = [mine[[100, 200, 250].index(step)] for mine in block]
        expected = _metrics(step, recs, spec.seeds)
        assert report["score"] == expected["score"] and report["env_steps"] == 2 * step
    ckpt = tmp_path / "step200"
    assert json.loads((ckpt / "meta.json").read_text()) == {"step": 200}
    assert (ckpt / "block" / "trial.pt").exists()  # one checkpoint of the whole block
    assert not (ckpt / "seed4").exists() and not (ckpt / "seed9").exists()


def test_resume_from_a_checkpoint_reports_only_the_remaining_steps(tmp_path, monkeypatch):
    spec = _spec()
    first = _Capture(tmp_path / "a")
    (tmp_path / "a").mkdir()
    monkeypatch.setattr(ray.tune, "report", first.report)
    monkeypatch.setattr(ray.tune, "get_checkpoint", first.get_checkpoint)
    train_candidate({"aux_delay": 2}, spec=spec, group=spec.groups[0])
    second = _Capture(tmp_path / "b", ray.tune.Checkpoint.from_directory(
        str(tmp_path / "a" / "step100")))
    (tmp_path / "b").mkdir()
    monkeypatch.setattr(ray.tune, "report", second.report)
    monkeypatch.setattr(ray.tune, "get_checkpoint", second.get_checkpoint)
    train_candidate({"aux_delay": 2}, spec=spec, group=spec.groups[0])
    assert [r["step"] for r in second.reports] == [200, 250]


def test_a_seed_that_diverges_fails_the_trial(tmp_path, monkeypatch):
    spec = _spec()
    cap = _Capture(tmp_path)
    monkeypatch.setattr(ray.tune, "report", cap.report)
    monkeypatch.setattr(ray.tune, "get_checkpoint", cap.get_checkpoint)
    import adrl.trial.loop  # Trial.__init__ looks build_agent up there

    real = adrl.trial.loop.build_agent

    def flaky(config, spaces, seeds, device=None):
        agent = real(config, spaces, seeds, device)
        poisoned = agent.agents[list(seeds).index(9)]  # the tabular block: one per seed
        poisoned.metrics = lambda: {"td_abs": float("nan")}
        return agent

    monkeypatch.setattr(adrl.trial.loop, "build_agent", flaky)
    with pytest.raises(DivergenceError, match="seed 9 diverged"):
        train_candidate({"aux_delay": 0}, spec=spec, group=spec.groups[0])
    assert cap.reports == []  # no half-seeded score ever reaches the pruner


def test_candidate_params_of_a_race_segment():
    work = {"aux_delay": 3, "block": 1, "seeds": [3, 4], "start": 100, "stop": 200}
    assert candidate_params({"work": work}) == (3, {})
    assert candidate_params({"aux_delay": 2, "lr": 0.1}) == (2, {"lr": 0.1})


def _race_spec():
    return _spec(pruner={"type": "race", "rungs": [0.5, 1.0], "seeds_min": 2, "seeds_step": 2})


def test_a_segment_logs_each_evaluation_before_it_reports(tmp_path, monkeypatch):
    from adrl.sweep.run.trainable import train_segment
    from adrl.sweep.store import log

    spec = _race_spec()
    group = spec.groups[0]
    logged_at_report: list[int] = []

    def report(metrics, checkpoint=None):
        read = log.read_log(tmp_path)
        logged_at_report.append(len(read.records))
        assert json.loads(metrics["record"]) == read.records[-1]  # what the driver ingests

    monkeypatch.setattr(ray.tune, "report", report)
    work = {"group": group.key, "aux_delay": 0, "block": 0, "seeds": [4, 9], "start": 0,
            "stop": 200}
    train_segment({"work": work}, spec=spec, sweep_dir=str(tmp_path))
    assert logged_at_report == [1, 2]  # record n is on disk when report n is made
    (path,) = log.log_files(tmp_path)
    assert path == log.segment_log(tmp_path, group.key, "dt0", 0, 0, seeds=(4, 9))
    assert path.name == "dt0-b0k4.9-0.jsonl"  # the seeds trained together: their own file
    rows = log.compact(log.read_log(tmp_path).records)
    assert sorted(rows) == [(group.key, "dt0", s, t) for s in (4, 9) for t in (100, 200)]


def test_a_full_disk_fails_the_segment_before_it_reports(tmp_path, monkeypatch):
    """Fault matrix, full disk (default tier): the record cannot be logged, so the
    evaluation is not reported; the error is the disk's (the runner stops the sweep on it
    instead of failing the candidate)."""
    import errno
    import os

    from adrl.sweep.run.trainable import train_segment
    from adrl.sweep.store import log
    from adrl.sweep.store.layout import storage_problem

    spec = _race_spec()
    group = spec.groups[0]
    cap = _Capture(tmp_path)
    monkeypatch.setattr(ray.tune, "report", cap.report)
    full = log.segment_log(tmp_path, group.key, "dt0", 0, 0, seeds=(4, 9))
    full.parent.mkdir(parents=True)
    os.symlink("/dev/full", full)
    work = {"group": group.key, "aux_delay": 0, "block": 0, "seeds": [4, 9], "start": 0,
            "stop": 200}
    with pytest.raises(OSError) as err:
        train_segment({"work": work}, spec=spec, sweep_dir=str(tmp_path))
    assert err.value.errno == errno.ENOSPC and storage_problem(err.value) is not None
    assert cap.reports == []


def test_a_per_seed_segment_keeps_its_own_checkpoint_and_log_and_trains_as_in_its_block(
        tmp_path, monkeypatch):
    """A tabular block's seeds run as one segment each (adrl.sweep.run.rounds.segments): the
    rung checkpoint and the log are the seed's own, and the rows equal the block's."""
    from adrl.sweep.cost.model import per_seed_segments
    from adrl.sweep.run.trainable import segment_checkpoint, train_segment
    from adrl.sweep.store import log

    spec = _race_spec()
    group = spec.groups[0]
    assert per_seed_segments(group.algo) and not per_seed_segments("ad-dqn")
    monkeypatch.setattr(ray.tune, "report", lambda metrics, checkpoint=None: None)

    def rows(sweep: Path) -> dict:
        recs = log.read_log(sweep).records
        return {(r["candidate"], s["seed"], r["step"]): s["return_mean"]
                for r in recs for s in r["seeds"]}

    block = {"group": group.key, "aux_delay": 1, "block": 0, "seeds": [4, 9]}
    for stop, start in ((200, 0), (250, 200)):  # the rung, then the end of the budget
        train_segment({"work": {**block, "start": start, "stop": stop}}, spec=spec,
                      sweep_dir=str(tmp_path / "block"))
        for seed in (4, 9):
            train_segment({"work": {**block, "seeds": [seed], "start": start, "stop": stop}},
                          spec=spec, sweep_dir=str(tmp_path / "alone"))
    root = tmp_path / "alone" / "race" / group.key
    assert (segment_checkpoint(root, 1, (9,), 200) / "trial.pt").exists()
    assert segment_checkpoint(root, 1, (9,), 200) == root / "dt1/seeds9/step200"
    assert not segment_checkpoint(root, 1, (4, 9), 200).exists()  # no block checkpoint
    assert log.segment_log(tmp_path / "alone", group.key, "dt1", 0, 200, 9).name == \
        "dt1-b0s9-200.jsonl"
    assert sorted(p.name for p in log.log_files(tmp_path / "alone")) == [
        "dt1-b0s4-0.jsonl", "dt1-b0s4-200.jsonl", "dt1-b0s9-0.jsonl", "dt1-b0s9-200.jsonl"]
    alone, together = rows(tmp_path / "alone"), rows(tmp_path / "block")
    assert len(alone) == 2 * 3 and alone == together  # every seed, every evaluation
