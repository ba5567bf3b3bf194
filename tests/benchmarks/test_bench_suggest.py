"""benchmarks/bench_suggest.py: leave-one-cell-out of ``adrl suggest`` on the atlas, its pieces
checked by hand on tiny synthetic libraries and curves, then one run over the atlas's finished
directories (copied, so a cell being re-run meanwhile cannot change it between two runs)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from adrl.results import eval_steps
from adrl.suggest import Cell, Task
from adrl.sweep.decide.settings import RaceSettings
from tests.benchmarks import BENCHMARKS, load

REPO = Path(__file__).resolve().parents[2]
STEPS = eval_steps(100, 10)
SETTINGS = RaceSettings(rungs=(0.5, 1.0), epsilon=0.0, seeds_min=3, seeds_step=2,
                        seeds_max=5)
SEEDS = list(range(5))


@pytest.fixture(scope="module")
def bench():
    return load("bench_suggest")


def _cell(delay: int, noise: float, best: int, plausible: tuple[int, ...],
          env: str = "toy-tradeoff", budget: int = 100_000, algo: str = "ad-ql") -> Cell:
    return Cell(env, delay, noise, algo, budget, best, plausible, "measured", "synthetic")


def _curves(means: dict[int, float], noise: float = 1.0, seed: int = 0):
    """Flat curves: return = mean + per-(Δτ, seed) offset + per-eval noise."""
    rng = np.random.default_rng(seed)
    out = {}
    for aux, m in means.items():
        out[aux] = {}
        for s in SEEDS:
            off = rng.normal(0.0, noise)
            out[aux][s] = {t: float(m + off + rng.normal(0.0, noise / 4)) for t in STEPS}
    return out


# ---------------------------------------------------------------------------- the library
def test_the_held_out_suggestion_by_hand(bench):
    held = _cell(5, 0.0, 3, (3,))
    other_budget = _cell(5, 0.0, 2, (2,), budget=50_000)  # the same task: must not be used
    near = _cell(10, 0.0, 6, (6, 8))  # Δ=10 → Δ=5: 6 → 3, 8 → 4
    far_p = _cell(5, 0.1, 1, (1,))  # farther in p
    other_env = _cell(5, 0.0, 0, (0,), env="toy-stochastic")
    lib = bench.library_without(held, [other_budget, near, far_p, other_env, held])
    assert lib == [near, far_p, other_env]
    preds = bench.predictions(bench.task_of(held), lib)
    assert preds == {"rule: candidate set": {0, 3, 4}, "lowest Δτ, same size": {0, 1, 2},
                     "rule: suggested Δτ": {3}, "always 0": {0}, "middle of range": {2},
                     "nearest cell": {4}}
    assert bench.hit(preds["rule: candidate set"], held.plausible) is True
    assert bench.hit(preds["always 0"], held.plausible) is False
    assert bench.hit((0,), None) is None
    # No cell of this env nor of this algorithm elsewhere: no usable library.
    assert bench.predictions(Task("toy-tradeoff", 5, 0.0, "ad-ql"),
                             [_cell(50, 0.1, 4, (4,), env="Hopper-v5", algo="ad-sac")]) is None


def test_restriction_always_keeps_zero(bench):
    assert bench.restrict((2, 3, 7), (0, 1, 2, 3)) == (0, 2, 3)
    assert bench.restrict((3,), (1, 2, 3)) == (0, 3)
    assert bench.restrict((), (0, 1)) == (0,)
    rng = np.random.default_rng(0)
    for _ in range(50):
        sug = {int(x) for x in rng.integers(0, 8, rng.integers(0, 5))}
        grid = {int(x) for x in rng.integers(0, 8, rng.integers(1, 6))}
        got = bench.restrict(sug, grid)
        assert 0 in got and list(got) == sorted(set(got))
        assert set(got) - {0} == sug & grid - {0}


def test_table_curves_leave_out_confirmation_rows_and_other_groups(bench):
    rows = [("toy-tradeoff", 5, 0.0, "ad-ql", 0, 0, 10, 1.0, "COMPLETE"),
            ("toy-tradeoff", 5, 0.0, "ad-ql", 1, 0, 10, 2.0, "PRUNED"),
            ("toy-tradeoff", 5, 0.0, "ad-ql", 0, 1_000_000, 10, 9.0, "CONFIRM"),
            ("toy-tradeoff", 4, 0.0, "ad-ql", 0, 0, 10, 7.0, "COMPLETE"),
            ("toy-tradeoff", 5, 0.0, "ad-ql", 0, 0, 20, 3.0, "COMPLETE")]
    table = pd.DataFrame(rows, columns=["env", "delay", "noise", "algo", "aux_delay", "seed",
                                        "step", "return_mean", "trial_state"])
    assert bench.table_curves(table, "toy-tradeoff", 5, 0.0, "ad-ql") == {
        0: {0: {10: 1.0, 20: 3.0}}, 1: {0: {10: 2.0}}}


# ---------------------------------------------------------------------------- the replay
def test_restricted_race_equals_the_full_race_with_those_candidates_dropped_first(bench):
    curves = _curves({0: 50.0, 1: 20.0, 2: 90.0, 3: 89.0, 4: 10.0}, noise=2.0)
    full = list(curves)
    for keep in [(0, 2, 3), (0, 2), (0, 1, 4), (0, 3)]:
        dropped = [c for c in full if c not in keep]
        sub = bench.replay(SETTINGS, keep, SEEDS, STEPS, curves)
        first = bench.replay(SETTINGS, full, SEEDS, STEPS, curves, failed=dropped)
        assert sub["finished"] and first["finished"]
        assert sub == first, keep
    whole = bench.replay(SETTINGS, full, SEEDS, STEPS, curves)
    assert whole["finished"] and whole["best"] == 2 and 1 not in whole["plausible"]
    assert bench.compare_replay({"best": 2, "plausible": [2], "env_steps": 600},
                                whole["best"], 1200) == {
        "agrees": True, "full_best_plausible": True, "compute_saved": 0.5}
    assert bench.compare_replay({"best": 3, "plausible": [0, 3], "env_steps": 900}, 2,
                                1200) == {
        "agrees": False, "full_best_plausible": False, "compute_saved": 0.25}


def test_a_replay_lacking_stored_data_needs_training_and_says_how_much(bench):
    curves = _curves({0: 50.0, 1: 60.0, 2: 70.0})
    half = {a: {s: {t: r for t, r in c.items() if t <= 50} for s, c in by.items()}
            for a, by in curves.items()}
    rep = bench.replay(SETTINGS, (0, 1, 2), SEEDS, STEPS, half)
    assert rep["finished"] is False
    # The first look at 50 steps is there; the second needs each survivor's block 0 (3 seeds)
    # from 50 to 100.
    n = len(rep["pending"])
    assert 1 <= n <= 3 and {p["start"] for p in rep["pending"]} == {50}
    assert rep["pending_seed_steps"] == n * 3 * 50
    # Nothing stored at all: every candidate's first block from 0 to the first rung.
    rep = bench.replay(SETTINGS, (0, 2), SEEDS, STEPS, {})
    assert rep["pending_seed_steps"] == 2 * 3 * 50


def test_render_and_summary_on_hand_made_records(bench):
    hits = {k: {"race": True, "exact": None, "set": [0]} for k in bench.PREDICTORS}
    recs = [
        {"cell": "a", "candidates": [0, 1], "race_plausible": [1], "narrowed": True, "exact": None,
         "status": "replayed", "suggested": 1, "candidate_set": [0, 1], "hits": hits,
         "replay_candidates": [0, 1], "replay": {"best": 1, "plausible": [1],
                                                 "env_steps": 30},
         "agrees": True, "full_best_plausible": True, "compute_saved": 0.25,
         "full_env_steps": 40},
        {"cell": "b", "candidates": [0, 1], "race_plausible": [1], "narrowed": True, "exact": [1],
         "status": "needs training", "suggested": 1, "candidate_set": [0, 1], "hits": hits,
         "replay_candidates": [0, 1], "replay": {"finished": False, "pending": [],
                                                 "pending_seed_steps": 150},
         "full_env_steps": 40},
        {"cell": "c", "candidates": [0], "race_plausible": [0], "narrowed": False, "exact": None,
         "status": "no usable library", "hits": {}, "full_env_steps": 10},
    ]
    recs[0]["baseline_replay"] = {"finished": True, "agrees": False, "compute_saved": 0.5}
    recs[1]["baseline_replay"] = {"finished": False}
    s = bench.summary(recs)
    assert s["baseline"] == {"replayed": 1, "agree": 0, "mean_compute_saved": 0.5,
                             "needs_training": 1}
    assert (s["predicted"], s["no_library"], s["replayed"], s["agree"],
            s["needs_training"]) == (2, 1, 1, 1, 1)
    assert s["mean_compute_saved"] == 0.25 and s["hits"]["always 0"]["race"] == [2, 2]
    # "a" and "b" narrowed {0, 1} to {1}; a cell keeping its whole grid would not count there.
    assert s["hits"]["always 0"]["narrowed"] == [2, 2]
    wide = dict(recs[0], cell="w", race_plausible=[0, 1], narrowed=False)
    assert bench.summary([*recs, wide])["hits"]["always 0"]["narrowed"] == [2, 2]
    assert bench.summary([*recs, wide])["hits"]["always 0"]["race"] == [3, 3]
    text = bench.render(recs, [("d", "not finished")])
    assert "needs training (150 seed-steps pending)" in text and "no usable library" in text
    assert "`d` (not finished)" in text and "| 25% |" in text
    assert "hits the race's plausible set 2/2 (2/2 where the race narrowed the grid)" in text
    assert ("replay of lowest Δτ, same size: 1 replayable, Δτ_best agrees in 0/1; mean compute "
            "saved 50.0%; 1 need training") in text


# ---------------------------------------------------------------------------- the atlas
def _finished_copy(bench, tmp_path: Path) -> tuple[list, Path]:
    """The finished cells' directories, the files the bench reads, copied under tmp_path."""
    atlas = bench.atlas
    cells, _ = atlas.load_cells()
    root = tmp_path / "sweeps"
    done = []
    for c in cells:
        if not atlas.finished(c):
            continue
        src, dst = c.directory(), c.directory(root)
        dst.mkdir(parents=True)
        for name in ("race.json", "sweep.json", "results.parquet", "references.json"):
            if (src / name).is_file():
                shutil.copy2(src / name, dst / name)
        if (src / "race").is_dir():
            shutil.copytree(src / "race", dst / "race")
        if atlas.finished(c, root):  # finished still after the copy (not re-run meanwhile)
            done.append(c)
    return done, root


def test_a_run_over_the_atlas_is_deterministic_and_imports_no_ray(bench, tmp_path):
    done, root = _finished_copy(bench, tmp_path)
    if not done:
        pytest.skip("no atlas cell is finished now: the units above still ran")
    first, skipped = bench.run(done, root)
    second, _ = bench.run(done, root)
    assert first == second
    # Only cells that barely learn are left out, as the shipped library leaves them out.
    weak = [c.name for c in done if not bench.atlas.measured_row(c, root).learns]
    assert skipped == [(n, f"barely learns (below {bench.atlas.LEARNS:g} normalized)")
                       for n in weak]
    assert [r["cell"] for r in first] == [c.name for c in done if c.name not in weak]
    for r in first:
        assert r["status"] in ("replayed", "needs training", "no usable library")
        if r["status"] != "no usable library":
            assert 0 in r["replay_candidates"]
            assert set(r["replay_candidates"]) <= set(r["candidates"])
        if r["status"] == "replayed":
            assert r["replay"]["env_steps"] <= r["full_env_steps"] or r["compute_saved"] < 0
        if r["status"] != "no usable library":  # the size-matched prefix, raced the same way
            k = min(len(r["candidate_set"]), r["delay"])
            assert r["baseline_replay"]["candidates"] == list(
                bench.restrict(tuple(range(k)), r["candidates"]))
    assert bench.render(first, skipped).count("\n| `") == len(first)
    # As a script, in a fresh interpreter: the same records, and Ray never imported.
    code = ("import json, sys; sys.argv = ['bench_suggest.py']; "
            f"sys.path.insert(0, {str(BENCHMARKS)!r}); import bench_suggest as b, atlas; "
            f"cells = [c for c in atlas.load_cells()[0] if c.name in {[c.name for c in done]!r}]; "
            f"recs, _ = b.run(cells, __import__('pathlib').Path({str(root)!r})); "
            "b.render(recs, []); assert 'ray' not in sys.modules, 'ray imported'; "
            "print(json.dumps(recs, sort_keys=True))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == json.loads(json.dumps(first, sort_keys=True))
