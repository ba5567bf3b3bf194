"""One sweep per directory (adrl.sweep.store.lock): the decisions by hand, then the lock itself."""

from __future__ import annotations

import io
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

from adrl.sweep.store.lock import (
    HOLDER_FILE,
    Holder,
    SweepLock,
    SweepLocked,
    check_free,
    classify,
    parse_holder,
    process_start,
    refusal,
)

REPO = Path(__file__).resolve().parents[3]
ME = Holder(pid=123, host="a", boot_id="b1", proc_start=555, started_utc="2026-01-01T00:00:00")


def test_a_record_round_trips_and_garbage_is_no_record():
    text = json.dumps({"pid": 123, "host": "a", "boot_id": "b1", "proc_start": 555,
                       "started_utc": "2026-01-01T00:00:00", "command": ""})
    assert parse_holder(text) == ME
    assert parse_holder('{"pid": 12') is None  # a torn write
    assert parse_holder('{"host": "a"}') is None  # no pid
    assert parse_holder("[]") is None
    assert parse_holder("") is None


@pytest.mark.parametrize(("holder", "host", "boot", "start_now", "verdict"), [
    (None, "a", "b1", None, "free"),
    (ME, "other", "b1", 555, "elsewhere"),  # another machine: we cannot see its processes
    (ME, "a", "b1", None, "stale"),  # the pid is gone
    (ME, "a", "b1", 999, "stale"),  # the pid was reused by another process
    (ME, "a", "b2", 555, "stale"),  # the machine rebooted since
    (ME, "a", "b1", 555, "live"),
    (Holder(pid=123, host="a"), "a", "b1", 777, "live"),  # no start time recorded: trust pid
])
def test_classify(holder, host, boot, start_now, verdict):
    assert classify(holder, host, boot, start_now) == verdict


def test_the_refusal_names_the_holder_and_what_to_do(tmp_path):
    line = refusal(tmp_path, ME, "live")
    assert "\n" not in line
    assert "pid 123 on host a, started 2026-01-01T00:00:00" in line
    assert "wait for it to finish" in line and f"adrl report {tmp_path}" in line
    other = refusal(tmp_path, ME, "elsewhere")
    assert f"delete {tmp_path / HOLDER_FILE}" in other


def test_process_start_sees_live_processes_only():
    assert process_start(os.getpid()) is not None
    assert process_start(2**22 + 12345) is None


def test_a_second_lock_is_refused_naming_the_first_and_released_at_exit(tmp_path):
    with SweepLock(tmp_path, io.StringIO()):
        record = json.loads((tmp_path / HOLDER_FILE).read_text())
        assert record["pid"] == os.getpid() and record["host"] == platform.node()
        with pytest.raises(SweepLocked, match=f"pid {os.getpid()} on host"):
            SweepLock(tmp_path, io.StringIO()).__enter__()
        with pytest.raises(SweepLocked):
            check_free(tmp_path)
    assert not (tmp_path / HOLDER_FILE).exists()
    check_free(tmp_path)
    with SweepLock(tmp_path, io.StringIO()):  # free again
        pass


def _write_record(d: Path, **fields) -> None:
    base = {"pid": os.getpid(), "host": platform.node(), "boot_id": "",
            "proc_start": process_start(os.getpid()), "started_utc": "t0", "command": "x"}
    (d / HOLDER_FILE).write_text(json.dumps({**base, **fields}))


def test_a_stale_record_is_taken_over_with_one_warning(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True)
    _write_record(tmp_path, pid=int(dead.stdout), proc_start=1)
    log = io.StringIO()
    with SweepLock(tmp_path, log):
        assert json.loads((tmp_path / HOLDER_FILE).read_text())["pid"] == os.getpid()
    lines = log.getvalue().splitlines()
    assert len(lines) == 1 and "taking over the stale lock" in lines[0]
    assert f"pid {int(dead.stdout)}" in lines[0]


def test_a_live_record_is_never_taken_over_even_when_flock_says_free(tmp_path):
    # What a filesystem whose flock does not reach other clients looks like: the flock is
    # free, yet the record names a process that runs (here: this very process).
    _write_record(tmp_path)
    with pytest.raises(SweepLocked, match="in use by another sweep"):
        SweepLock(tmp_path, io.StringIO()).__enter__()
    assert json.loads((tmp_path / HOLDER_FILE).read_text())["command"] == "x"  # untouched


def test_a_record_of_another_host_is_refused_with_how_to_release_it(tmp_path):
    _write_record(tmp_path, host="elsewhere.example", pid=1)
    with pytest.raises(SweepLocked, match=f"delete {tmp_path / HOLDER_FILE}"):
        SweepLock(tmp_path, io.StringIO()).__enter__()
    with pytest.raises(SweepLocked):
        check_free(tmp_path)


def test_run_sweep_is_refused_before_it_writes_anything(tmp_path):
    from adrl.sweep.run.runner import run_sweep
    from adrl.sweep.spec import parse_spec

    spec = parse_spec({"name": "l", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
                       "profile": "smoke"})
    with SweepLock(tmp_path, io.StringIO()), pytest.raises(SweepLocked):
        run_sweep(spec, tmp_path, probe=True, stream=io.StringIO())
    assert not (tmp_path / "sweep.json").exists()  # refused before the spec, probe or Ray


def test_the_cli_refuses_a_second_sweep_in_one_line(tmp_path):
    """Fault matrix: a second concurrent sweep (the two-terminal case)."""
    with SweepLock(tmp_path, io.StringIO()):
        proc = subprocess.run(
            [sys.executable, "-m", "adrl.cli", "sweep", "--spec", "toy", "--profile", "smoke",
             "--out", str(tmp_path), "--no-report"], cwd=REPO, capture_output=True, text=True,
            timeout=120)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("adrl: error: sweep directory"), proc.stderr
    assert f"pid {os.getpid()}" in lines[0]
    assert not (tmp_path / "sweep.json").exists() and not (tmp_path / "ray").exists()
