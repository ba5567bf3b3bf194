"""The write-ahead log (adrl.sweep.store.log): appends, torn lines, compaction order, a full
disk."""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest

from adrl.sweep.store import log


def _rec(step, values, cand="dt2", group="g", block=0):
    return log.make_record(group=group, candidate=cand, aux_delay=2, extra={}, block=block,
                           step=step, seeds=[{"seed": s, "return_mean": v, "return_std": 0.0,
                                              "return_count": 1, "wall_s": 0.0, "metrics": {}}
                                             for s, v in values.items()])


def test_compaction_keeps_the_last_word_and_drops_what_a_restart_replaced():
    records = [_rec(100, {0: 1.0, 1: 2.0}), _rec(200, {0: 3.0, 1: 4.0}),
               _rec(300, {0: 5.0, 1: 6.0}),
               # a restart from the checkpoint at 100 re-reports 200, for seed 0 only
               _rec(200, {0: 30.0})]
    rows = log.compact(records)
    assert {k: v["return_mean"] for k, v in rows.items()} == {
        ("g", "dt2", 0, 100): 1.0, ("g", "dt2", 0, 200): 30.0,  # 300 of seed 0 replaced
        ("g", "dt2", 1, 100): 2.0, ("g", "dt2", 1, 200): 4.0, ("g", "dt2", 1, 300): 6.0}
    got = log.compact_log(log.LogRead(records=records))
    assert got.superseded == {("g", "dt2", 0, 300)}
    # another candidate or group is untouched by a restart
    other = log.compact([_rec(300, {0: 1.0}, cand="dt3"), _rec(300, {0: 1.0}, group="h"),
                         _rec(100, {0: 9.0})])
    assert set(other) == {("g", "dt3", 0, 300), ("h", "dt2", 0, 300), ("g", "dt2", 0, 100)}


def test_stale_keys_is_the_same_rule():
    keys = [("g", "dt2", 0, 100), ("g", "dt2", 0, 300), ("g", "dt2", 1, 300),
            ("g", "dt3", 0, 300), ("h", "dt2", 0, 300)]
    assert log.stale_keys(keys, "g", "dt2", {0}, 200) == [("g", "dt2", 0, 300)]


def test_segment_files_are_read_in_order_of_their_start_step(tmp_path):
    # A block's rounds go to dt2-b0-0, dt2-b0-400, …; "-1000" must come after "-400" (not
    # by name), and re-logged table rows first.
    late = log.segment_log(tmp_path, "g", "dt2", 0, 1000)
    mid = log.segment_log(tmp_path, "g", "dt2", 0, 400)
    first = log.segment_log(tmp_path, "g", "dt2", 0, 0)
    table = log.log_root(tmp_path) / "g" / f"{log.TABLE_PREFIX}dt2.jsonl"
    for path, step in ((late, 1200), (mid, 600), (first, 200), (table, 100)):
        log.append(path, _rec(step, {0: float(step)}))
    read = log.read_log(tmp_path)
    assert [p.name for p in read.files] == [table.name, first.name, mid.name, late.name]
    assert [r["step"] for r in read.records] == [100, 200, 600, 1200]
    assert set(log.compact(read.records)) == {("g", "dt2", 0, s) for s in (100, 200, 600, 1200)}


def test_a_torn_line_is_skipped_and_never_swallows_the_next_record(tmp_path):
    path = log.segment_log(tmp_path, "g", "dt2", 0, 0)
    log.append(path, _rec(100, {0: 1.0}))
    with path.open("a") as f:  # a write cut by a crash: no newline
        f.write('{"v": 1, "group": "g", "candid')
    log.append(path, _rec(200, {0: 2.0}))
    read = log.read_log(tmp_path)
    assert [r["step"] for r in read.records] == [100, 200]
    assert read.torn == [(path, 2)]
    assert path.read_text().count("\n") == 3  # the next record started on its own line


def test_records_round_trip_nan_and_extra_fields(tmp_path):
    rec = _rec(100, {0: float("nan")})
    rec["seeds"][0]["random_return_mean"] = float("nan")
    path = log.trial_log(tmp_path, "g", "abc_00001")
    log.append(path, rec)
    (back,) = log.read_log(tmp_path).records
    assert back["seeds"][0]["return_mean"] != back["seeds"][0]["return_mean"]  # NaN
    assert back["candidate"] == "dt2" and back["block"] == 0


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_a_full_disk_raises_enospc(tmp_path):
    """The fault matrix's full disk: a log file that is /dev/full fails like a full disk."""
    path = log.segment_log(tmp_path, "g", "dt2", 0, 0)
    path.parent.mkdir(parents=True)
    os.symlink("/dev/full", path)
    with pytest.raises(OSError) as err:
        log.append(path, _rec(100, {0: 1.0}))
    assert err.value.errno == errno.ENOSPC
    # and reading the log never reads the device (it would never end)
    read = log.read_log(tmp_path)
    assert read.records == [] and read.torn == [(path, 0)]


def test_lines_are_json_objects_one_per_record(tmp_path):
    path = log.segment_log(tmp_path, "g", "dt2", 0, 0)
    log.append(path, _rec(100, {0: 1.0, 1: 2.0}))
    (line,) = path.read_text().splitlines()
    assert json.loads(line)["seeds"][1]["return_mean"] == 2.0
