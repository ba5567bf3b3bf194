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
    rec = _rec(100, {0: float("nan")}, cand="abc_00001")  # a trial's file: its own id
    rec["seeds"][0]["random_return_mean"] = float("nan")
    path = log.trial_log(tmp_path, "g", "abc_00001")
    log.append(path, rec)
    (back,) = log.read_log(tmp_path).records
    assert back["seeds"][0]["return_mean"] != back["seeds"][0]["return_mean"]  # NaN
    assert back["candidate"] == "abc_00001" and back["block"] == 0
    assert log.sum_ok(back)  # NaN keeps its checksum through the round trip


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


# ------------------------------------------------ the log whole: checksums, identity, holes
def test_every_record_carries_a_checksum_of_its_canonical_json(tmp_path):
    rec = _rec(200, {0: 1.25, 1: -0.5})
    sealed = log.sealed(rec)
    assert sealed["sum"] == log.checksum(rec) == log.checksum(sealed)  # "sum" left out
    assert len(sealed["sum"]) == 16 and log.sum_ok(sealed)
    # the same record in another key order, or after a JSON round trip: the same sum
    assert log.checksum(dict(reversed(list(rec.items())))) == sealed["sum"]
    assert log.checksum(json.loads(json.dumps(sealed))) == sealed["sum"]
    assert log.checksum(_rec(200, {0: 1.26, 1: -0.5})) != sealed["sum"]
    assert log.sum_ok(rec)  # a record written before checksums (none): legacy, accepted
    path = log.segment_log(tmp_path, "g", "dt2", 0, 0)
    log.append(path, rec)
    assert json.loads(path.read_text())["sum"] == sealed["sum"]


def test_a_flipped_digit_that_still_parses_is_a_checksum_hole(tmp_path):
    path = log.segment_log(tmp_path, "g", "dt2", 0, 0)
    for step, v in ((200, 1.25), (400, 3.5), (600, 4.75)):
        log.append(path, _rec(step, {0: v, 1: v}))
    lines = path.read_text().splitlines()
    assert '"return_mean": 3.5' in lines[1]
    lines[1] = lines[1].replace('"return_mean": 3.5', '"return_mean": 3.6', 1)
    path.write_text("\n".join(lines) + "\n")
    assert json.loads(lines[1])  # it still parses
    read = log.read_log(tmp_path)
    assert [r["step"] for r in read.records] == [200, 600]
    assert [(p, n, kind) for p, n, kind, _ in read.bad] == [(path, 2, "checksum")]
    assert ("g", "dt2", 0, 400) not in log.compact_log(read).rows  # never the table's value
    (hole, gap0, gap1) = log.holes(read, tmp_path, (200, 400, 600))
    assert hole.describe() == ("checksum: g dt2 block 0 seeds [0, 1] step 400 "
                               "(log/g/dt2-b0-0.jsonl:2)")
    assert {gap0.kind, gap1.kind} == {"missing step"} and gap0.steps == (400,)
    # a legacy line (no sum) with a flipped digit cannot be told: read as before
    legacy = log.segment_log(tmp_path, "g", "dt3", 0, 0)
    legacy.write_text(json.dumps(_rec(200, {0: 9.0}, cand="dt3")) + "\n")
    assert len(log.read_log(tmp_path).records) == 3


def test_a_record_naming_another_trial_than_its_file_is_an_identity_hole(tmp_path):
    path = log.segment_log(tmp_path, "g", "dt2", 1, 0)
    log.append(path, _rec(200, {2: 1.0}, block=1))
    log.append(path, _rec(400, {2: 1.0}, block=0))  # another block's record
    log.append(path, _rec(600, {2: 1.0}, cand="dt3", block=1))  # another candidate's
    other = log.segment_log(tmp_path, "h", "dt2", 1, 0)
    log.append(other, _rec(200, {2: 1.0}, block=1))  # group g's record in h's folder
    one = log.segment_log(tmp_path, "g", "dt2", 0, 0, seed=1)
    log.append(one, _rec(200, {0: 1.0}))  # seed 0's record in seed 1's file
    read = log.read_log(tmp_path)
    assert sorted((p, n, kind) for p, n, kind, _ in read.bad) == sorted([
        (one, 1, "identity"), (path, 2, "identity"), (path, 3, "identity"),
        (other, 1, "identity")])
    assert [(r["group"], r["step"]) for r in read.records] == [("g", 200)]
    # a table row logged again before fills (no block, no sum): legacy, read as before
    with path.open("a") as f:
        f.write(json.dumps(_rec(800, {2: 1.0}, block=None)) + "\n")
    assert [r["step"] for r in log.read_log(tmp_path).records] == [200, 800]


def test_block_names_sort_as_numbers(tmp_path):
    names = [log.segment_log(tmp_path, "g", "dt2", b, 0).name for b in (10, 2, 9, 1)]
    paths = [log.log_root(tmp_path) / "g" / n for n in names]
    assert [p.name for p in sorted(paths, key=log._file_order)] == [
        "dt2-b1-0.jsonl", "dt2-b2-0.jsonl", "dt2-b9-0.jsonl", "dt2-b10-0.jsonl"]
    per_seed = [log.segment_log(tmp_path, "g", "dt2", 0, 0, seed=s) for s in (10, 3)]
    assert [p.name for p in sorted(per_seed, key=log._file_order)] == [
        "dt2-b0s3-0.jsonl", "dt2-b0s10-0.jsonl"]
    assert log.file_identity(per_seed[0]) == ("g", "dt2", 0, 10, 0)


def test_a_row_logged_again_from_the_table_never_replaces_later_steps():
    records = [_rec(200, {0: 1.0}), _rec(400, {0: 2.0}), _rec(600, {0: 3.0})]
    fill = {**_rec(200, {0: 1.0}), "fill": True}  # re-logged after the series' last record
    got = log.compact_log(log.LogRead(records=[records[1], records[2], fill]))
    assert set(got.rows) == {("g", "dt2", 0, s) for s in (200, 400, 600)}
    assert got.superseded == set()
    restart = log.compact_log(log.LogRead(records=[*records, _rec(200, {0: 1.0})]))
    assert set(restart.rows) == {("g", "dt2", 0, 200)}  # a real restart still replaces


def test_missing_steps_between_recorded_ones_are_holes():
    keys = [("g", "dt2", 0, 200), ("g", "dt2", 0, 800), ("g", "dt2", 1, 200),
            ("g", "dt2", 1, 400)]
    assert log.missing_steps(keys, (200, 400, 600, 800, 1000)) == {("g", "dt2", 0): [400, 600]}


def test_a_cut_line_mid_file_is_named_and_set_aside(tmp_path):
    path = log.segment_log(tmp_path, "g", "dt2", 0, 0)
    for step in (200, 400, 600):
        log.append(path, _rec(step, {0: float(step), 1: 1.0}))
    lines = path.read_text().splitlines()
    path.write_text("\n".join([lines[0], lines[1][:40], lines[2]]) + "\n")
    read = log.read_log(tmp_path)
    cut = [h for h in log.holes(read, tmp_path, (200, 400, 600)) if h.kind == "cut line"]
    assert [h.describe() for h in cut] == [
        "cut line: g dt2 block 0 seeds [0, 1] step 400 (log/g/dt2-b0-0.jsonl:2)"]
    assert cut[0].keys() == [("g", "dt2", 0, 400), ("g", "dt2", 1, 400)]
    assert log.drop_damaged_lines(read) == [path]
    assert path.read_text().splitlines() == [lines[0], lines[2]]
    assert path.with_name(path.name + ".damaged").read_text().splitlines()[1] == lines[1][:40]
    again = log.read_log(tmp_path)
    assert again.torn == [] and again.bad == [] and len(again.records) == 2
