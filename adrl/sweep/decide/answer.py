"""The answer of a finished race, as a record and as words (pure).

:func:`answer_record` holds the race's facts (``race.json`` per group; the report's answer card
reads them), :func:`verdicts` each candidate's standing, and :func:`answer_line` the answer
sentence, which :func:`adrl.results.answer_text` writes from the record, so the CLI,
``race.json`` and the report's card say the same words.
"""

from __future__ import annotations

import math
from typing import Any

from adrl.results import answer_text
from adrl.sweep.decide.race import Look, RaceResult
from adrl.sweep.decide.settings import Candidate, RaceSettings


def answer_line(label: str, res: RaceResult, settings: RaceSettings) -> str:
    """The answer sentence (:func:`adrl.results.answer_text` of :func:`answer_record`), e.g.
    "toy Δ=5 ad-ql: Use Δτ = 4. Δτ = 3 is as good as far as 3 seeds can tell (about 36 seeds
    in all would decide it); Δτ = 0, 1, 2 are worse. Tested at 95 % confidence; 50 % of the
    full grid's env steps." — the same words as the report's answer card."""
    return answer_text(label, answer_record(res, settings))


def verdicts(res: RaceResult) -> dict[Candidate, str]:
    """Each candidate's standing in a finished race: best, equivalent, not separable, worse
    (dropped with confidence) or failed — the answer card's words, one rule for all."""
    out: dict[Candidate, str] = {}
    for c in res.env_steps:
        if c == res.best and c in res.plausible:
            out[c] = "best"
        elif c in res.dropped:
            out[c] = "failed" if res.dropped[c][0] < 0 else "worse"
        elif c in res.settled:
            out[c] = "equivalent"
        else:
            out[c] = "not separable"
    return out


def answer_record(res: RaceResult, settings: RaceSettings) -> dict[str, Any]:
    """The JSON-able facts of a finished race (``race.json`` per group; the answer card's data).

    Per candidate: its verdict and the evidence of its latest comparison with the best (mean
    difference best − candidate, the one-sided bounds it was tested at, paired seeds), and for
    an open comparison about how many paired seeds would close it.
    """
    def key(c: Candidate) -> str:
        return _fmt(c)

    latest: dict[Candidate, Look] = {look.aux: look for look in res.looks}
    evidence = {}
    for c, verdict in verdicts(res).items():
        look = latest.get(c)
        item: dict[str, Any] = {"verdict": verdict}
        if look is not None and verdict != "best":
            item.update(vs=look.leader, diff=_num(look.diff), lo=_num(look.lo),
                        hi=_num(look.hi), seeds=look.n, step=look.step)
        if verdict == "not separable":
            item["seeds_needed"] = res.seeds_needed_by.get(c)
        evidence[key(c)] = item
    return {
        "best": res.best, "plausible": list(res.plausible), "decisive": res.decisive,
        "equivalent": list(res.settled), "not_separable": list(res.open),
        "worse": [c for c, v in verdicts(res).items() if v == "worse"],
        "confidence": settings.confidence, "epsilon": settings.epsilon,
        "rungs": list(settings.rungs), "spending": settings.spending, "holm": settings.holm,
        "pool": settings.pool,
        "seeds": {key(c): list(s) for c, s in res.seeds_used.items()},
        "env_steps": {key(c): n for c, n in res.env_steps.items()},
        "dropped_at": {key(c): at for c, (_, at) in res.dropped.items()},
        "scores": {key(c): v for c, v in res.scores.items()},
        "spend": res.spend, "full_grid_env_steps": res.full_grid_steps,
        "seeds_needed": res.seeds_needed,
        "seeds_needed_by": {key(c): n for c, n in res.seeds_needed_by.items()},
        "evidence": evidence,
        **({"continue": cont} if (cont := continuation(res, settings)) else {}),
    }


def continuation(res: RaceResult, settings: RaceSettings) -> dict[str, Any] | None:
    """What would settle a finished race's nearest open comparison, by the rule an extension
    runs: ``seeds`` paired seeds in all (the fewest any open comparison, ``vs`` against
    ``best``, needs at its current difference and spread, tested at the plan's last look), the
    ``env_steps`` the best and the open candidates would train to get them (every contested
    candidate gets the new seeds), the race's ``cap`` and whether the extension stays
    ``within_cap`` (the same plan, α kept). None where the race was decisive or no number of
    seeds would decide an open comparison."""
    needs = {c: n for c, n in res.seeds_needed_by.items() if n is not None}
    if not res.finished or res.decisive or not needs or not res.env_steps:
        return None
    vs = min(needs, key=lambda c: (needs[c], c is None, c or 0))
    n = needs[vs]
    total = res.full_grid_steps // max(len(res.env_steps) * settings.seeds_max, 1)
    todo = [c for c in (res.best, *res.open) if c is not None]
    more = sum(max(0, n - len(res.seeds_used.get(c, ()))) for c in todo)
    if more == 0:
        return None
    return {"seeds": n, "best": res.best, "vs": vs, "env_steps": more * total,
            "cap": settings.cap, "within_cap": n <= settings.cap}


def _num(x: float) -> float | None:
    """JSON has no infinity or NaN: an unbounded side is None."""
    return float(x) if math.isfinite(x) else None


def _fmt(c: Candidate) -> str:
    return "-" if c is None else str(c)
