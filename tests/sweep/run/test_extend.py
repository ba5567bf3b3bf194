"""A finished race extended in its own directory (issue 31's acceptance): more seeds, more Δτ
candidates, another confidence. Each new design is replayed on the stored trials; only the work
it is missing is trained, and its answer and rows are a fresh sweep's of the same design, value
for value. What a trial computes (the trial layer) cannot change: tests/sweep/run/test_faults.py.
"""

from __future__ import annotations

import io
import json
from collections import Counter
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from adrl.results import COLUMNS, race_path, read_table
from adrl.sweep.run.runner import run_sweep
from adrl.sweep.spec import SweepSpec, parse_spec
from adrl.sweep.store import log
from adrl.sweep.store.layout import design_changes

# The toy demo's smoke profile (sweeps/toy.yaml), its race as shipped.
RAW: dict[str, Any] = {
    "name": "extend", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
    "aux_delays": [0, 2, 4], "profile": "smoke", "behavior": "paper",
    "profiles": {"smoke": {"total_steps": 2000, "eval_interval": 500, "eval_episodes": 2,
                           "seeds": 2}},
    "pruner": {"type": "race", "rungs": [0.5, 1.0], "confidence": 0.95, "epsilon": 2.0,
               "seeds_step": 1}}
VALUES = [c for c in COLUMNS if c not in ("wall_s", "git_commit", "sweep")]
KEY = ["aux_delay", "seed", "step"]


def _spec(seeds: int = 2, aux: list[int] | None = None, **pruner: Any) -> SweepSpec:
    raw = json.loads(json.dumps(RAW))
    raw["profiles"]["smoke"]["seeds"] = seeds
    raw["aux_delays"] = aux or RAW["aux_delays"]
    raw["pruner"].update(pruner)
    return parse_spec(raw)


def _sweep(spec: SweepSpec, out: Path) -> str:
    stream = io.StringIO()
    run_sweep(spec, out, workers=2, probe=False, stream=stream)
    return stream.getvalue()


def _trained(out: Path) -> Counter[tuple[str, int, int]]:
    """Every (candidate, seed, step) the log holds a record of, with repeats."""
    return Counter((str(r["candidate"]), int(s["seed"]), int(r["step"]))
                   for r in log.read_log(out).records for s in r["seeds"])


def _rows(out: Path) -> pd.DataFrame:
    table = read_table(out)
    return table[VALUES].sort_values(KEY, kind="stable").reset_index(drop=True)


def _answer(out: Path) -> dict[str, Any]:
    (answer,) = json.loads(race_path(out).read_text()).values()
    return {k: v for k, v in answer.items() if k != "history"}


def _extend(spec: SweepSpec, out: Path, fresh_dir: Path) -> tuple[Counter, str]:
    """Run ``spec`` into ``out`` (holding an earlier design) and fresh into ``fresh_dir``;
    check the extension is the fresh sweep and trained only missing work; returns the work it
    trained and what it printed."""
    before = _trained(out)
    printed = _sweep(spec, out)
    new = _trained(out) - before
    again = set(new) & set(before)
    assert not again, f"the extension trained stored work again: {sorted(again)[:5]}"
    _sweep(spec, fresh_dir)
    assert _answer(out) == _answer(fresh_dir)
    mine, fresh = _rows(out), _rows(fresh_dir)
    # Every row of the fresh sweep is the extension's, value for value; the extension may
    # hold more: trials an earlier design trained that this one does not ask for.
    merged = fresh.merge(mine, on=KEY, how="left", suffixes=("", "_ext"), indicator=True)
    assert (merged["_merge"] == "both").all(), "a fresh row is missing from the extension"
    for col in (c for c in VALUES if c not in KEY):
        pd.testing.assert_series_equal(merged[col], merged[f"{col}_ext"], check_names=False)
    extra = mine.merge(fresh[KEY], on=KEY, how="left", indicator=True)
    extra = extra[extra["_merge"] == "left_only"]
    for r in extra.itertuples():
        assert (f"dt{r.aux_delay}", r.seed, r.step) in before, "an extra row not stored before"
    return new, printed


@pytest.fixture(scope="module")
def chain(ray_local, tmp_path_factory):
    """One directory taken through three designs, each beside its fresh sweep."""
    root = tmp_path_factory.mktemp("extend")
    out = root / "extended"
    _sweep(_spec(2, [0, 2, 4]), out)
    return root, out


def test_more_candidates_then_more_seeds_then_another_confidence(chain):
    root, out = chain
    first = _trained(out)
    # Δτ 1 and 3 join: they are trained; of the others only what the new race asks for and
    # the first did not train.
    new, printed = _extend(_spec(2, [0, 1, 2, 3, 4]), out, root / "fresh-aux")
    assert {c for c, _, _ in new} >= {"dt1", "dt3"}
    assert "a new design" in printed and "replayed" in printed
    assert design_changes(out) == [["groups", "num_samples"]]
    # Two more seeds: seeds 0 and 1 are stored for every candidate that reached its rung.
    new, _ = _extend(_spec(4, [0, 1, 2, 3, 4]), out, root / "fresh-seeds")
    assert {s for _, s, _ in new} <= {0, 1, 2, 3} and {2, 3} & {s for _, s, _ in new}
    assert not any(k in first for k in new)
    history = json.loads(race_path(out).read_text())
    (answer,) = history.values()
    assert [h["design"] for h in answer["history"]] == \
        [h["design"] for h in answer["history"]] and len(answer["history"]) == 2
    assert all(h["line"] for h in answer["history"]) and answer["design"] not in \
        {h["design"] for h in answer["history"]}
    # Another confidence: the stored trials decide it; nothing or little more is trained.
    _extend(_spec(4, [0, 1, 2, 3, 4], confidence=0.8), out, root / "fresh-confidence")
    assert len(design_changes(out)) == 3


def test_a_resume_of_an_extended_directory_changes_nothing(chain):
    """The same command again: the design is the directory's now; nothing is trained and
    race.json keeps its history."""
    _, out = chain
    spec = _spec(4, [0, 1, 2, 3, 4], confidence=0.8)
    _sweep(spec, out)  # the design the chain ended with (run alone: taken here)
    before, answers = _trained(out), race_path(out).read_text()
    _sweep(spec, out)
    assert _trained(out) == before
    assert race_path(out).read_text() == answers
    from adrl.sweep.check import run_check

    code, lines = run_check(out)  # --check reads the extended directory as a resume would
    assert code == 0, lines
