"""The winner's curse, measured: Δτ_best and a reference re-trained on fresh seeds.

A race picks the candidate that looked best on its seeds, so its in-race gain over the
reference is biased upwards (it is the maximum of noisy estimates). With ``confirm_seeds: N``
the sweep trains, after a group's race, the chosen Δτ and the reference on N seeds the race
never saw (the ids after the spec's seeds), each over the whole budget, and reports the
out-of-sample gain next to the in-race one.

The reference is Δτ = 0 (the paper's baseline: AD-RL without an auxiliary shortcut) when it is
a candidate and not the answer; when the answer *is* Δτ = 0, the race's runner-up (highest
score after it). Pure functions of (race result, stored returns): no Ray, and a resumed sweep
computes the same segments and the same summary.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from adrl.compare import paired_bounds
from adrl.sweep.decide.race import Curves, RaceResult, Segment
from adrl.sweep.decide.settings import RaceSettings, score_window

__all__ = ["CONFIRM_BLOCK0", "confirm_pair", "confirm_summary", "confirm_work"]

# Confirmation blocks are numbered from here, apart from the race's own blocks (0, 1, …), so
# their segment logs and trial ids never meet the race's.
CONFIRM_BLOCK0 = 1000


def confirm_pair(res: RaceResult) -> tuple[Any, Any] | None:
    """(chosen Δτ, reference) to confirm, or None when there is nothing to compare (one
    candidate, or the race not finished).

    The reference is Δτ = 0 when it is another candidate; else the runner-up: the candidate
    closest to the leader at its last comparison (smallest difference; ties: smaller Δτ).
    """
    if not res.finished:
        return None
    cands = [c for c in res.seeds_used if c != res.best]
    if not cands:
        return None
    if 0 in cands:
        return res.best, 0
    last = {look.aux: look.diff for look in res.looks}  # later looks overwrite earlier ones
    runner_up = min(cands, key=lambda c: (last.get(c, float("inf")),
                                          -1 if c is None else c))
    return res.best, runner_up


def confirm_work(res: RaceResult, seeds: Sequence[int], block: int,
                 eval_steps: Sequence[int], curves: Curves) -> tuple[Segment, ...]:
    """The segments still to train: both candidates of :func:`confirm_pair` on ``seeds``
    (the fresh ones) in blocks of ``block`` seeds, from 0 to the budget in one go; a block
    whose every seed already has its last evaluation is done."""
    pair = confirm_pair(res)
    if pair is None or not seeds:
        return ()
    total = eval_steps[-1]
    out = []
    for cand in pair:
        for b, start in enumerate(range(0, len(seeds), block)):
            chunk = tuple(seeds[start:start + block])
            have = curves.get(cand, {})
            if all(total in have.get(s, {}) for s in chunk):
                continue
            out.append(Segment(cand, CONFIRM_BLOCK0 + b, chunk, 0, total))
    return tuple(out)


def confirm_summary(res: RaceResult, settings: RaceSettings, seeds: Sequence[int],
                    eval_steps: Sequence[int], curves: Curves,
                    evidence: dict[str, Any]) -> dict[str, Any] | None:
    """The out-of-sample gain beside the in-race one (None while rows are missing).

    Args:
        res: the finished race.
        settings: its settings (score window, confidence).
        seeds: the confirmation seeds.
        eval_steps: every evaluation step of a trial.
        curves: stored returns (Δτ → seed → step → return), confirmation seeds included.
        evidence: the answer's per-candidate evidence (``answer_record``), for the in-race
            difference of the reference.

    Returns:
        ``best``, ``reference``, ``seeds``, ``gain`` (mean over the fresh seeds of the paired
        score difference best − reference), ``lo``/``hi`` (one-sided bounds at the race's
        confidence; None with fewer than 2 seeds), ``in_race_gain`` and ``in_race_seeds``
        (the race's own difference at its last comparison of the two; None if it never
        compared them), and ``shrinkage`` = in-race − out-of-sample gain.
    """
    pair = confirm_pair(res)
    if pair is None or confirm_work(res, seeds, max(1, len(seeds)), eval_steps, curves):
        return None
    best, ref = pair
    window = score_window(settings, eval_steps)

    def score(c: Any, s: int) -> float:
        returns = curves[c][s]
        return float(np.mean([returns[t] for t in eval_steps if t in returns][-window:]))

    diffs = [score(best, s) - score(ref, s) for s in seeds]
    gain = float(np.mean(diffs))
    lo = hi = None
    if len(diffs) >= 2:
        lo, hi = paired_bounds(diffs, 1.0 - settings.confidence)
    key = "-" if ref is None else str(ref)
    ev = evidence.get(key, {})
    in_race = ev.get("diff") if ev.get("vs") == best else None
    return {"best": best, "reference": ref, "seeds": list(seeds), "gain": gain,
            "lo": lo, "hi": hi, "in_race_gain": in_race,
            "in_race_seeds": ev.get("seeds") if in_race is not None else None,
            "shrinkage": None if in_race is None else float(in_race) - gain}
