"""The Ray Tune function trainables: one Δτ candidate's seed block as one batched trial.

A Tune trial is one *candidate* (Δτ plus any searched hyper-parameters). Its seeds train as
one block (:class:`adrl.trial.Trial` with ``seeds``): K envs in lockstep and one agent whose
networks are stacked over the seeds, so when the block has evaluated step s the trainable
reports

    score = mean over seeds of return_mean at s        (what the pruner and Optuna see)
    seeds = JSON list of the per-seed records         (what the results table stores)

together with one checkpoint of the block. A trial needs the resources of one block
(``resources`` in the spec: 1 CPU by default, a GPU fraction where the spec asks for one) and
a pruning decision is always taken on all seeds at the same step. Resuming restores the block
from that checkpoint.
"""

from __future__ import annotations

import functools
import json
import shutil
import tempfile
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from adrl.results import eval_steps
from adrl.sweep.run.optuna_pruning import METRIC, STEP
from adrl.sweep.spec import Group, SweepSpec
from adrl.sweep.store import layout, log
from adrl.sweep.store.layout import candidate_id

__all__ = ["candidate_params", "eval_steps", "segment_checkpoint", "segment_seed",
           "train_candidate", "train_segment"]


def candidate_params(config: Mapping[str, Any]) -> tuple[int | None, dict[str, Any]]:
    """Split a Tune config into (Δτ, searched hyper-parameter overrides).

    The one place that knows both config shapes: a candidate trial's ``{"aux_delay": …,
    <searched keys>}`` and a race segment's ``{"work": {"aux_delay": …, …}}`` (a race searches
    no hyper-parameters).
    """
    if "work" in config:
        return config["work"]["aux_delay"], {}
    extra = {k: v for k, v in config.items() if k != "aux_delay"}
    return config.get("aux_delay"), extra


def train_candidate(config: dict[str, Any], *, spec: SweepSpec, group: Group) -> None:
    """Tune function trainable (see the module docstring)."""
    from ray import tune

    from adrl.sweep.run.cluster import setup_errors
    from adrl.trial import Trial

    t0, cpu0 = time.perf_counter(), time.process_time()
    aux, extra = candidate_params(config)
    with setup_errors(group.env, spec.py_modules):  # the cluster's problem, not the candidate's
        base = spec.trial_config(group, aux, spec.seeds[0], extra)
    work = Path(tempfile.mkdtemp(prefix="adrl-trial-"))
    try:
        start = 0
        checkpoint = tune.get_checkpoint()
        if checkpoint is not None:
            with checkpoint.as_directory() as src:
                shutil.copytree(src, work / "resume")
            start = int(json.loads((work / "resume" / "meta.json").read_text())["step"])
        todo = [s for s in eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
                if s > start]
        if not todo:
            return
        with setup_errors(group.env, spec.py_modules):
            trial = (Trial.restore(base, work / "resume" / "block", spec.seeds, spec.device)
                     if start else Trial(base, spec.seeds, spec.device))

        def on_eval(records: list[Any], trial: Trial) -> None:
            step = records[0].step
            metrics = _metrics(step, records, spec.seeds)
            # Wall and CPU seconds of this trainable so far (benchmarks: overhead,
            # utilisation); a resumed trial counts from its restart.
            metrics["trial_wall_s"] = time.perf_counter() - t0
            metrics["trial_cpu_s"] = time.process_time() - cpu0
            if _wants_checkpoint(step, todo, spec.checkpoint_every):
                snapshot = work / f"ckpt{step}"
                trial.save(snapshot / "block")
                (snapshot / "meta.json").write_text(json.dumps({"step": step}))
                tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(snapshot)))
                shutil.rmtree(snapshot, ignore_errors=True)
            else:
                tune.report(metrics)

        try:
            trial.run(on_eval)
        finally:
            trial.close()
    finally:
        shutil.rmtree(work, ignore_errors=True)


@functools.cache
def _provenance() -> tuple[str, str]:
    """adrl's version and git commit in this worker process (git runs once per process)."""
    from adrl.provenance import git_commit, package_versions

    return package_versions().get("adrl") or "", git_commit() or ""


def _wants_checkpoint(step: int, todo: list[int], every: int) -> bool:
    index = todo.index(step) + 1 if step in todo else 0
    return index % every == 0 or step == todo[-1]


def _metrics(step: int, records: list[Any], seeds: tuple[int, ...]) -> dict[str, Any]:
    returns = np.array([r.return_mean for r in records], dtype=np.float64)
    per_seed = [
        {"seed": seed, "return_mean": r.return_mean, "return_std": r.return_std,
         "return_count": r.return_count, "wall_s": r.wall_s, "env_steps_per_s": r.env_steps_per_s,
         "metrics": dict(r.metrics), "random_return_mean": r.random_return_mean,
         "random_return_std": r.random_return_std}
        for seed, r in zip(seeds, records, strict=True)
    ]
    return {
        STEP: step,
        METRIC: float(returns.mean()),
        "score_std": float(returns.std()),
        "env_steps": step * len(records),
        "seeds": json.dumps(per_seed),
    }


# ---------------------------------------------------------------------------- race segments
def segment_seed(algo: str, seeds: tuple[int, ...] | list[int]) -> int | None:
    """The seed of a one-seed segment of a per-seed learner (its checkpoint and log are its
    own, apart from its block mates': :func:`adrl.sweep.cost.model.per_seed_segments`); None
    for a block's segment."""
    from adrl.sweep.cost.model import per_seed_segments

    return int(seeds[0]) if len(seeds) == 1 and per_seed_segments(algo) else None


def segment_checkpoint(root: Path, aux: int | None, seeds: Sequence[int], step: int) -> Path:
    """Where a race segment leaves its trial state at a rung (``root``: the group's):
    ``dt<Δτ>/seeds<ids>/step<n>`` (:func:`adrl.sweep.store.layout.seeds_dir`), keyed by the
    seeds it holds, not by a design's block number: a trial's values depend on its seed alone,
    so any design that needs those seeds continued from that step can restore it."""
    return Path(root) / candidate_id(aux) / layout.seeds_dir(seeds) / f"step{step}"


def train_segment(config: dict[str, Any], *, spec: SweepSpec, sweep_dir: str) -> None:
    """Tune function trainable of the race: one seed block of one candidate, rung to rung.

    ``config["work"]`` holds the ``group`` key, ``aux_delay``, ``block``, ``seeds``, ``start``
    and ``stop``; the group's rung checkpoints live under its race root. The
    block restores its trial state saved at ``start`` (none at 0), trains to ``stop`` and,
    unless ``stop`` is the budget, saves its state at ``stop`` *before* that evaluation is
    reported, so a row in the results table at a rung step always has its checkpoint. A
    segment always starts from a rung checkpoint (Tune checkpoints are not used: a retried or
    resumed segment restarts from its rung), so every run of the race restores at the same
    steps and its values do not depend on interruptions, retries or the worker count.
    """
    from ray import tune

    from adrl.sweep.run.cluster import setup_errors
    from adrl.trial import Trial

    t0, cpu0 = time.perf_counter(), time.process_time()
    work = config["work"]
    group = spec.group(work["group"])
    ckpt_root = layout.race_root(Path(sweep_dir)) / group.key
    aux, extra = candidate_params(config)
    seeds = tuple(int(s) for s in work["seeds"])
    block, start, stop = int(work["block"]), int(work["start"]), int(work["stop"])
    with setup_errors(group.env, spec.py_modules):  # the cluster's problem, not the candidate's
        base = spec.trial_config(group, aux, seeds[0], extra)
    root = Path(ckpt_root)
    alone = segment_seed(group.algo, seeds)  # a per-seed segment's files are its own
    resume = segment_checkpoint(root, aux, seeds, start) if start > 0 else None
    if resume is not None and not (resume / "trial.pt").exists():
        raise FileNotFoundError(f"race checkpoint of Δτ={aux} block {block} (seeds "
                                f"{list(seeds)}) at step {start} is missing: {resume}")
    final = stop >= spec.budget.total_steps
    with setup_errors(group.env, spec.py_modules):
        trial = (Trial.restore(base, resume, seeds, spec.device) if resume is not None
                 else Trial(base, seeds, spec.device))

    log_file = log.segment_log(sweep_dir, group.key, candidate_id(aux), block, start, alone,
                               seeds=None if alone is not None else seeds)
    version, commit = _provenance()

    def on_eval(records: list[Any], trial: Trial) -> None:
        step = records[0].step
        if step == stop and not final:
            trial.save(segment_checkpoint(root, aux, seeds, stop))
        metrics = _metrics(step, records, seeds)
        record = log.sealed(log.make_record(  # with its checksum, as on disk
            group=group.key, candidate=candidate_id(aux), aux_delay=aux, extra={},
            block=block, step=step, seeds=json.loads(metrics["seeds"]), adrl_version=version,
            git_commit=commit))
        # Durable before it counts: a report the driver never received (killed) is on disk.
        log.append(log_file, record)
        metrics.update(group=group.key, candidate=candidate_id(aux), aux_delay=aux,
                       block=block, record=json.dumps(record, sort_keys=True),
                       trial_wall_s=time.perf_counter() - t0,
                       trial_cpu_s=time.process_time() - cpu0)
        tune.report(metrics)

    try:
        trial.run(on_eval, stop_at=stop)
    finally:
        trial.close()
