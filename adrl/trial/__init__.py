"""One trial: a block of K seeds of one config trained, evaluated and streamed to a sink.

Where to look:

- :mod:`adrl.trial.loop`: the trial itself. :class:`Trial` (env loop, agent updates,
  evaluation, ``save`` / ``restore``), :class:`EvalRecord`, ``build_agent``,
  ``derived_seed``; its docstring gives the per-step loop and the seeding.
- :mod:`adrl.trial.checkpoint`: a checkpoint's files (written atomically) and the agent's
  random streams, put back around a side evaluation.
- :mod:`adrl.trial.run_dir`: ``adrl train``'s run directory (``config.json``, ``evals.csv``,
  TensorBoard, the final checkpoint) and its progress line: ``train_in_dir``.

:func:`run_trial`, here, runs a block to its end with a sink of the caller's.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from adrl.config import TrialConfig
from adrl.trial.loop import EvalRecord, EvalSink, ProgressDisplay, Trial

__all__ = ["EvalRecord", "Trial", "run_trial"]


def run_trial(config: TrialConfig, on_eval: EvalSink | None = None, *,
              resume_from: str | Path | None = None, progress: ProgressDisplay | None = None,
              stop_at: int | None = None, seeds: Sequence[int] | None = None,
              device: Any = None) -> list[list[EvalRecord]]:
    """Run one block of seeds to completion, streaming each evaluation to
    ``on_eval(records, trial)``.

    Args:
        config: validated config.
        on_eval: sink called after every evaluation (it may call ``trial.save(dir)``).
        resume_from: a checkpoint directory written by :meth:`Trial.save`, or None.
        progress: optional progress display.
        stop_at: train only up to this env step (see :meth:`Trial.run`).
        seeds: the block's seeds (default: ``config.seed`` alone).
        device: where the networks live (default CPU).

    Returns:
        Per seed, the evaluation records.
    """
    if resume_from is not None and (Path(resume_from) / "trial.pt").exists():
        trial = Trial.restore(config, resume_from, seeds, device)
    else:
        trial = Trial(config, seeds, device)
    try:
        return trial.run(on_eval, progress, stop_at=stop_at)
    finally:
        trial.close()
