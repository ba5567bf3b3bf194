"""The resume contract of a trial (``adrl.trial.Trial.save`` / ``Trial.restore``), as one
helper that every registered algorithm's test reuses (``tests/test_trial.py``).

The contract: a checkpoint holds the whole block — the agent's networks, optimisers, every
random stream and counter, the replay, the records — and restoring it gives that state back
exactly. Every evaluation step cuts the episodes in progress (the trial layer's cut grid), run
on or stopped there; training continues from each seed's next episode (its reset seed is the
next episode's, so nothing is drawn afresh). Hence, for a save at an evaluation step:

1. the records up to the save are the uninterrupted run's;
2. the restored block's state is the saved one, tensor for tensor;
3. resuming is deterministic: every restore of one checkpoint continues to the same records;
4. the resumed run is the uninterrupted run, value for value: a trial's values do not depend
   on where it was cut (a race's rungs, a resume). The sweep relies on this to replay a new
   design over stored trials and continue any of them.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from adrl.config import TrialConfig
from adrl.trial import EvalRecord, Trial


def same_state(a: Any, b: Any, path: str = "state") -> list[str]:
    """Where two ``state_dict`` trees differ (tensors, arrays, mappings, sequences, scalars)."""
    import torch

    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        ok = isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor) and a.shape == b.shape \
            and torch.equal(a.cpu(), b.cpu())
        return [] if ok else [path]
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return [] if np.array_equal(np.asarray(a), np.asarray(b)) else [path]
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{path} keys {sorted(map(str, set(a) ^ set(b)))}"]
        return [d for k in a for d in same_state(a[k], b[k], f"{path}.{k}")]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{path} length"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in same_state(x, y, f"{path}[{i}]")]
    return [] if a == b or (a != a and b != b) else [path]  # NaN equals NaN here


def values(records: Sequence[Sequence[EvalRecord]]) -> list[list[tuple[Any, ...]]]:
    """Per seed, every record's values except the wall-clock ones (NaN as None, so that
    equal records compare equal)."""
    def v(x: float) -> float | None:
        return None if x != x else x

    return [[(r.step, v(r.return_mean), v(r.return_std), v(r.random_return_mean),
              tuple(sorted((k, v(m)) for k, m in r.metrics.items()))) for r in mine]
            for mine in records]


def check_resume(config: TrialConfig, seeds: Sequence[int] | None, at: int,
                 directory: Path) -> list[list[tuple[Any, ...]]]:
    """Save a block at env step ``at``, restore it twice, and check the contract above.

    Returns:
        The resumed run's record values (per seed).
    """
    first = Trial(config, seeds=seeds)
    first.run(stop_at=at)
    assert first.step == at
    first.save(directory)
    saved = first.agent.state_dict()

    back = Trial.restore(config, directory, seeds=seeds)
    assert back.step == at
    assert back.episodes == first.episodes  # cut at the evaluation step, before the save
    assert values(back.records) == values(first.records)
    assert same_state(back.agent.state_dict(), saved) == []
    assert same_state(back.replay.state_dict(), first.replay.state_dict()) == []
    resumed = values(back.run())

    again = Trial.restore(config, directory, seeds=seeds).run()
    assert values(again) == resumed, "two restores of one checkpoint diverged"
    # Up to the save, a run that is stopped there is the uninterrupted run: nothing in
    # the loop looks ahead to ``stop_at`` (tests/test_trial.py checks it against run_trial).
    assert [m[: len(first.records[0])] for m in resumed] == values(first.records)
    uncut = values(Trial(config, seeds=seeds).run())
    assert resumed == uncut, "the resumed run is not the uninterrupted one"
    return resumed
