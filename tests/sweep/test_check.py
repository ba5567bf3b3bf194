"""``adrl sweep --check``'s decisions (adrl.sweep.check.decide) by hand, on plain facts."""

from __future__ import annotations

import errno
import math

import pytest

from adrl.sweep.check import (
    Facts,
    GroupFacts,
    compare_rows,
    decide,
    exit_code,
    spec_from_identity,
)
from adrl.sweep.store.layout import storage_problem


def _levels(facts: Facts) -> list[tuple[str, str]]:
    return [(f.level, f.text) for f in decide(facts)]


def test_a_sound_directory_is_ok_and_exits_0():
    got = decide(Facts("d", table_rows=40, log_files=15, log_rows=40))
    assert [f.level for f in got] == ["ok"] and exit_code(got) == 0
    assert "40 rows" in got[0].text


def test_a_damaged_table_is_rebuilt_from_the_log_or_is_a_problem_without_one():
    (f,) = decide(Facts("d", table="damaged", table_error="unreadable", log_rows=40,
                        log_files=3))
    assert f.level == "repair" and "rebuilds it from log/ (40 rows)" in f.text
    (g,) = decide(Facts("d", table="damaged", log_rows=0, log_files=0))
    assert g.level == "problem" and "tb/" in g.text and exit_code([g]) == 1
    new = decide(Facts("d", table="missing"))  # a new directory
    assert [f.level for f in new] == ["note", "ok"] and exit_code(new) == 0


def test_table_and_log_disagreements_each_get_a_line():
    got = _levels(Facts("d", table_rows=10, log_rows=12, only_in_log=2, only_in_table=1,
                        stale_in_table=3, differ=["g dt0 seed 0 step 100"]))
    texts = " | ".join(t for _, t in got)
    assert [lv for lv, _ in got] == ["repair"] * 4
    assert "lacks 2 row(s) the log has" in texts and "log/ lacks 1 row(s)" in texts
    assert "3 row(s) that a restarted trial replaced" in texts and "takes the log's" in texts


def test_journal_race_json_and_checkpoints():
    groups = [GroupFacts("g1", race=True, done=True, race_finished=True, answer="stale",
                         study="stale"),
              GroupFacts("g2", race=True, done=False, race_finished=False,
                         missing_checkpoints=[(2, [0, 1], 1000, 0)]),
              GroupFacts("g3", race=True, done=True, race_finished=False)]
    got = _levels(Facts("d", journal_torn=True, groups=groups, table_rows=1, log_rows=1))
    texts = [t for _, t in got]
    assert all(lv == "repair" for lv, _ in got) and len(got) == 5
    assert texts[0].startswith("optuna.journal ends in a cut record")
    assert "answer of g1 is stale" in texts[1] and "study of g1" in texts[2]
    assert "Δτ=2 seeds [0, 1]" in texts[3] and "re-trains steps 0..1000" in texts[3]
    assert "g3 is marked finished but its race" in texts[4]
    # a damaged race.json is one line, not one per group
    dam = _levels(Facts("d", answers="damaged", groups=groups[:1], table_rows=1, log_rows=1))
    assert [t for _, t in dam if "race.json" in t] == [
        "race.json is damaged: a resume rebuilds it from the table"]


def test_a_running_sweep_is_a_note_and_an_unreadable_directory_a_problem():
    got = decide(Facts("d", running="pid 1 on host h", table_rows=1, log_rows=1))
    assert [f.level for f in got] == ["note", "ok"] and exit_code(got) == 0
    (f,) = decide(Facts("d", spec_problem="d is not a readable sweep directory"))
    assert f.level == "problem"


def test_compare_rows():
    def row(v):
        return {"return_mean": v, "return_std": 0.0, "return_count": 1}

    table = {("g", "a", 0, 1): row(1.0), ("g", "a", 0, 2): row(2.0), ("g", "a", 0, 3): row(3.0),
             ("g", "a", 0, 4): row(math.nan), ("g", "a", 0, 5): row(5.0)}
    log = {("g", "a", 0, 1): row(1.0), ("g", "a", 0, 2): row(2.5), ("g", "a", 0, 4): row(math.nan),
           ("g", "a", 0, 9): row(9.0)}
    only_log, only_table, stale, differ = compare_rows(table, log, {("g", "a", 0, 5)})
    assert (only_log, only_table, stale) == (1, 1, 1)
    assert differ == [("g", "a", 0, 2)]  # NaN == NaN is agreement


def test_the_spec_is_rebuilt_from_its_identity():
    from adrl.sweep.spec import parse_spec

    for raw in ({"name": "t", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [5],
                 "profile": "smoke"},
                {"name": "m", "algos": ["ad-ql", "a-ql"], "envs": ["toy-tradeoff"],
                 "delays": [3], "profile": "smoke", "env_kwargs": {"q": 0.1}},
                {"name": "s", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [4],
                 "profile": "smoke", "search": {"lr": {"type": "loguniform", "low": 1e-4,
                                                        "high": 1e-1}}, "num_samples": 3}):
        spec = parse_spec(raw)
        again = spec_from_identity(spec.name, spec.identity())
        assert again.identity() == spec.identity()
        assert again.groups == spec.groups and again.race == spec.race


def test_storage_problem_finds_a_full_disk_inside_wrapped_errors():
    full = OSError(errno.ENOSPC, "No space left on device", "/d/log/x.jsonl")
    assert storage_problem(full) == "No space left on device: /d/log/x.jsonl"

    class Wrapped(RuntimeError):  # what Ray's RayTaskError carries: the worker's error
        def __init__(self, cause):
            super().__init__("boom")
            self.cause = cause

    assert storage_problem(Wrapped(full)) == "No space left on device: /d/log/x.jsonl"
    try:
        try:
            raise full
        except OSError as e:
            raise ValueError("while reporting") from e
    except ValueError as chained:
        assert storage_problem(chained) is not None
    assert storage_problem(RuntimeError("OSError: [Errno 28] No space left")) is not None
    assert storage_problem(OSError(errno.ENOENT, "No such file")) is None
    assert storage_problem(ValueError("diverged")) is None


@pytest.mark.parametrize("code", [errno.EDQUOT, errno.EROFS, errno.EFBIG])
def test_quota_and_read_only_filesystems_count_as_storage_problems(code):
    assert storage_problem(OSError(code, "x")) is not None


def test_each_hole_in_the_log_is_named_with_what_a_resume_does():
    holes = [("cut line: g dt2 block 0 seeds [0] step 200 (log/g/dt2-b0s0-0.jsonl:1)",
              "retrain"),
             ("missing step: g dt2 seeds [1] steps 200..400", "table"),
             ("checksum: g dt0 block 0 seeds [0] step 600 (log/g/dt0-b0s0-400.jsonl:1)",
              "covered"),
             ("missing step: g abc_00001 seeds [0] step 200", "lost")]
    got = decide(Facts("d", table_rows=12, log_rows=11, holes=holes))
    assert [(f.level, f.text) for f in got] == [
        ("repair", "hole in log/, cut line: g dt2 block 0 seeds [0] step 200 "
                   "(log/g/dt2-b0s0-0.jsonl:1): a resume re-trains it from the latest "
                   "checkpoint before it (same values)"),
        ("repair", "hole in log/, missing step: g dt2 seeds [1] steps 200..400: a resume "
                   "keeps results.parquet's copy of it and logs it again"),
        ("repair", "hole in log/, checksum: g dt0 block 0 seeds [0] step 600 "
                   "(log/g/dt0-b0s0-400.jsonl:1): a resume sets the line aside (.damaged): "
                   "its rows are elsewhere in log/"),
        ("problem", "hole in log/, missing step: g abc_00001 seeds [0] step 200: an "
                    "Optuna-pruned trial cannot be re-trained to the same values and "
                    "results.parquet has no copy of it; its returns are also in tb/")]
    assert exit_code(got) == 1
