"""The Ray Tune function trainable: one Δτ candidate, all its seeds, in lockstep.

A Tune trial is one *candidate* (Δτ plus any searched hyper-parameters). It runs
:func:`adrl.trial.run_trial` once per seed, each in its own thread; every seed's evaluation
sink waits at a barrier, so when all seeds have evaluated step s the trainable reports

    score = mean over seeds of return_mean at s        (what the pruner and Optuna see)
    seeds = JSON list of the per-seed records         (what the results table stores)

together with one checkpoint holding every seed's trial state. The seeds share one CPU (the
threads interleave; each trial uses one torch thread), so a trial needs exactly one CPU and a
pruning decision is always taken on all seeds at the same step. Resuming restores every seed
from that checkpoint; the step counters agree because the checkpoint is taken at a barrier.
"""

from __future__ import annotations

import json
import shutil
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from adrl.results import eval_steps
from adrl.sweep.pruning import METRIC, STEP
from adrl.sweep.spec import Group, SweepSpec

__all__ = ["candidate_id", "candidate_params", "eval_steps", "segment_checkpoint",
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


class _Lockstep:
    """Barriers that hold every seed at an evaluation until the reporter has read them all."""

    def __init__(self, n: int):
        self.arrive = threading.Barrier(n + 1)
        self.leave = threading.Barrier(n + 1)
        self.records: list[Any] = [None] * n
        self.error: BaseException | None = None

    def fail(self, err: BaseException) -> None:
        if self.error is None:
            self.error = err
        self.arrive.abort()
        self.leave.abort()

    def wait(self, barrier: threading.Barrier) -> None:
        try:
            barrier.wait()
        except threading.BrokenBarrierError:
            if self.error is not None:
                raise self.error from None
            raise


def candidate_id(aux: int | None) -> str:
    """A candidate's id in the results table and on disk (one id over all its seed blocks)."""
    return f"dt{'-' if aux is None else aux}"


def _in_lockstep(n: int, names: list[str], run_seed: Callable[[int, Callable[[Any], None]], None],
                 todo: list[int], report: Callable[[int, list[Any]], None]) -> None:
    """Run ``run_seed(i, sink)`` for each of ``n`` seeds in its own thread, in lockstep.

    Each seed hands every evaluation after its start to ``sink`` and waits there; once all
    seeds have evaluated step s of ``todo``, ``report(s, records)`` runs (the seeds still held),
    then they go on. An error in a seed thread surfaces here; a stop inside ``report``
    (Tune ends a pruned session in ``tune.report``) releases the seed threads so none keeps
    training in a reused actor.
    """
    lock = _Lockstep(n)

    def seed_loop(i: int) -> None:
        def sink(record: Any) -> None:
            lock.records[i] = record
            lock.wait(lock.arrive)
            lock.wait(lock.leave)

        try:
            run_seed(i, sink)
        except BaseException as err:  # surfaces in the reporting thread, which raises it
            lock.fail(err)

    threads = [threading.Thread(target=seed_loop, args=(i,), daemon=True, name=names[i])
               for i in range(n)]
    for t in threads:
        t.start()
    try:
        for step in todo:
            lock.wait(lock.arrive)  # every seed has evaluated `step` (and saved if due)
            records = list(lock.records)
            assert all(r.step == step for r in records), [r.step for r in records]
            report(step, records)
            lock.wait(lock.leave)
    except BaseException as err:
        lock.fail(err)
        raise
    for t in threads:
        t.join()
    if lock.error is not None:
        raise lock.error


def train_candidate(config: dict[str, Any], *, spec: SweepSpec, group: Group) -> None:
    """Tune function trainable (see the module docstring)."""
    from ray import tune

    from adrl.trial import run_trial

    t0, cpu0 = time.perf_counter(), time.process_time()
    aux, extra = candidate_params(config)
    configs = [spec.trial_config(group, aux, seed, extra) for seed in spec.seeds]
    work = Path(tempfile.mkdtemp(prefix="adrl-trial-"))
    try:
        resume_dirs: list[Path | None] = [None] * len(configs)
        start = 0
        checkpoint = tune.get_checkpoint()
        if checkpoint is not None:
            with checkpoint.as_directory() as src:
                shutil.copytree(src, work / "resume")
            meta = json.loads((work / "resume" / "meta.json").read_text())
            start = int(meta["step"])
            resume_dirs = [work / "resume" / f"seed{s}" for s in spec.seeds]
        todo = [s for s in eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
                if s > start]
        if not todo:
            return
        stage = work / "stage"

        def run_seed(i: int, sink: Callable[[Any], None]) -> None:
            def on_eval(record: Any, trial: Any) -> None:
                if record.step <= start:
                    return
                if _wants_checkpoint(record.step, todo, spec.checkpoint_every):
                    trial.save(stage / f"seed{spec.seeds[i]}")
                sink(record)

            run_trial(configs[i], on_eval, resume_from=resume_dirs[i])

        def report(step: int, records: list[Any]) -> None:
            metrics = _metrics(step, records, spec.seeds)
            # Wall and CPU seconds of this trainable so far (benchmarks: overhead,
            # utilisation); a resumed trial counts from its restart.
            metrics["trial_wall_s"] = time.perf_counter() - t0
            metrics["trial_cpu_s"] = time.process_time() - cpu0
            if _wants_checkpoint(step, todo, spec.checkpoint_every):
                (stage / "meta.json").write_text(json.dumps({"step": step}))
                snapshot = work / f"ckpt{step}"
                shutil.copytree(stage, snapshot)
                tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(str(snapshot)))
                shutil.rmtree(snapshot, ignore_errors=True)
            else:
                tune.report(metrics)

        _in_lockstep(len(configs), [f"adrl-seed{s}" for s in spec.seeds], run_seed, todo,
                     report)
    finally:
        shutil.rmtree(work, ignore_errors=True)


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
def segment_checkpoint(root: Path, aux: int | None, seed: int, step: int) -> Path:
    """Where a race segment leaves a seed's trial state at a rung (``root``: the group's)."""
    return Path(root) / candidate_id(aux) / f"seed{seed}" / f"step{step}"


def train_segment(config: dict[str, Any], *, spec: SweepSpec, group: Group,
                  ckpt_root: str) -> None:
    """Tune function trainable of the race: one seed block of one candidate, rung to rung.

    ``config["work"]`` holds ``aux_delay``, ``block``, ``seeds``, ``start`` and ``stop``. Each
    seed restores its trial state saved at ``start`` (none at 0), trains to ``stop`` and, unless
    ``stop`` is the budget, saves its state at ``stop`` *before* that evaluation is reported, so
    a row in the results table at a rung step always has its checkpoint. A segment always
    starts from a rung checkpoint (Tune checkpoints are not used: a retried or resumed segment
    restarts from its rung), so every run of the race restores at the same steps and its
    values do not depend on interruptions, retries or the worker count.
    """
    from ray import tune

    from adrl.trial import run_trial

    t0, cpu0 = time.perf_counter(), time.process_time()
    work = config["work"]
    aux, extra = candidate_params(config)
    seeds = tuple(int(s) for s in work["seeds"])
    start, stop = int(work["start"]), int(work["stop"])
    configs = [spec.trial_config(group, aux, seed, extra) for seed in seeds]
    root = Path(ckpt_root)
    resume = [segment_checkpoint(root, aux, s, start) if start > 0 else None for s in seeds]
    for seed, path in zip(seeds, resume, strict=True):
        if path is not None and not (path / "trial.pt").exists():
            raise FileNotFoundError(f"race checkpoint of Δτ={aux} seed {seed} at step {start} "
                                    f"is missing: {path}")
    todo = [s for s in eval_steps(spec.budget.total_steps, spec.budget.eval_interval)
            if start < s <= stop]
    final = stop >= spec.budget.total_steps

    def run_seed(i: int, sink: Callable[[Any], None]) -> None:
        def on_eval(record: Any, trial: Any) -> None:
            if record.step <= start:
                return
            if record.step == stop and not final:
                trial.save(segment_checkpoint(root, aux, seeds[i], stop))
            sink(record)

        run_trial(configs[i], on_eval, resume_from=resume[i], stop_at=stop)

    def report(step: int, records: list[Any]) -> None:
        metrics = _metrics(step, records, seeds)
        metrics.update(candidate=candidate_id(aux), aux_delay=aux, block=int(work["block"]),
                       trial_wall_s=time.perf_counter() - t0,
                       trial_cpu_s=time.process_time() - cpu0)
        tune.report(metrics)

    _in_lockstep(len(configs), [f"adrl-seed{s}" for s in seeds], run_seed, todo, report)
