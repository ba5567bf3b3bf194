"""The fault matrix (docs/resume.md "Faults, tested"): each fault injected at a deterministic point,
then the same command again; the result equals an uninterrupted run value for value, or the
fault is refused in one line with nothing lost.

One uninterrupted reference race (in-process, the session's 2-CPU Ray) is shared by the
module, and one *stopped* directory: the same race stopped by a full disk at a fixed point
(ad-ql trains each seed as its own segment: seed 0's segment of Δτ=2 in round 1 logs to
``/dev/full``), from which the mid-sweep faults start.
The damage to a finished sweep's files is the default tier (seconds each after the
reference); the mid-sweep faults and those that need a real process to die (kill -9 of a
worker, SIGINT twice, two terminals; the CLI in subprocesses) are the slow tier. The full
disk's default-tier check is tests/sweep/run/test_trainable.py (a segment whose log is
/dev/full raises before it reports). kill -9 of the driver is
tests/sweep/run/test_race_resume.py (race) and tests/sweep/run/test_resume.py (Optuna pruners).
"""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest
import yaml

from adrl.errors import ConfigError
from adrl.results import COLUMNS, race_path, read_table, results_path
from adrl.sweep.check import run_check
from adrl.sweep.run.runner import SweepStorageError, run_sweep
from adrl.sweep.run.trainable import segment_checkpoint, segment_seed
from adrl.sweep.spec import parse_spec
from adrl.sweep.store import log
from adrl.sweep.store.layout import candidate_id, race_root
from adrl.sweep.store.lock import HOLDER_FILE, SweepLocked
from tests.sweep.conftest import check_race_storage_agrees_with_table

REPO = Path(__file__).resolve().parents[3]
RAW = {"name": "faults", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
       "aux_delays": [0, 2], "profile": "smoke",
       "profiles": {"smoke": {"total_steps": 600, "eval_interval": 200, "eval_episodes": 1,
                              "seeds": 2}},
       # rungs at 400 (0.5, rounded up to an evaluation) and 600: round 0 trains 0..400,
       # round 1 400..600; nothing separates at 95 % on 2 seeds, so both rounds run.
       "pruner": {"type": "race", "rungs": [0.5, 1.0], "confidence": 0.95, "seeds_min": 2,
                  "seeds_step": 2, "seeds_max": 2},
       "retries": 1}
SPEC = parse_spec(RAW)
GROUP = SPEC.groups[0].key
VALUES = [c for c in COLUMNS if c not in ("wall_s", "git_commit")]  # not timing / checkout
KEY = ["env", "delay", "noise", "algo", "aux_delay", "tune_trial_id", "seed", "step"]
# Where the stopped directory's disk "fills up": Δτ=2, block 0, seed 0's segment 400..600 (a
# per-seed learner: its block mate, seed 1, is a segment of its own that reaches 600).
FULL_AUX, FULL_BLOCK, FULL_START = 2, 0, 400
FULL_SEED = segment_seed(SPEC.groups[0].algo, (0,))  # 0: ad-ql trains each seed on its own


def _full_log(sweep_dir: Path) -> Path:
    """The log file the stopped directory's full disk is put at (the trainable's own name)."""
    return log.segment_log(sweep_dir, GROUP, candidate_id(FULL_AUX), FULL_BLOCK, FULL_START,
                           FULL_SEED)


def _full_checkpoint(sweep_dir: Path) -> Path:
    """The rung checkpoint the full-disk segment restores (step 400 of Δτ=2's seed 0)."""
    return segment_checkpoint(race_root(sweep_dir) / GROUP, FULL_AUX, (FULL_SEED,), FULL_START)


def _values(sweep_dir: Path) -> tuple[pd.DataFrame, dict[str, Any]]:
    table = read_table(sweep_dir).sort_values(KEY, kind="stable", na_position="first")
    return (table[VALUES].reset_index(drop=True),
            json.loads(race_path(sweep_dir).read_text()))


def _same_as(reference: tuple[pd.DataFrame, dict[str, Any]], sweep_dir: Path) -> None:
    table, answers = _values(sweep_dir)
    pd.testing.assert_frame_equal(table, reference[0])
    assert answers == reference[1]


def _sweep(sweep_dir: Path) -> str:
    stream = io.StringIO()
    run_sweep(SPEC, sweep_dir, workers=2, probe=False, stream=stream)
    return stream.getvalue()


def _copy(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst, symlinks=True)
    return dst


@pytest.fixture(scope="module")
def reference(ray_local, tmp_path_factory):
    out = tmp_path_factory.mktemp("faults") / "reference"
    _sweep(out)
    values = _values(out)
    assert set(values[0]["step"]) == {200, 400, 600} and len(values[0]) == 12
    return out, values


@pytest.fixture(scope="module")
def stopped(ray_local, tmp_path_factory):
    """The race stopped by a full disk when Δτ=2 seed 0's round-1 segment reports (600)."""
    assert FULL_SEED == 0, "these tests are written for a per-seed learner's segments"
    out = tmp_path_factory.mktemp("faults") / "stopped"
    full = _full_log(out)
    full.parent.mkdir(parents=True)
    os.symlink("/dev/full", full)
    stream = io.StringIO()
    with pytest.raises(SweepStorageError) as err:
        run_sweep(SPEC, out, workers=2, probe=False, stream=stream)
    return out, str(err.value), stream.getvalue()


def _unfill(sweep_dir: Path) -> None:
    _full_log(sweep_dir).unlink()


pytestmark = pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")


# ------------------------------------------------ mid-sweep faults, from the stopped race (slow)


@pytest.mark.slow
def test_a_full_disk_stops_the_sweep_in_one_line_and_it_resumes(reference, stopped, tmp_path):
    src, message, _ = stopped
    assert "\n" not in message and "No space left on device" in message
    assert "re-run the same command to resume" in message
    table = read_table(src)  # everything before the full disk is kept
    assert not race_path(src).exists()
    steps = {(aux, seed): set(rows["step"])
             for (aux, seed), rows in table.groupby(["aux_delay", "seed"])}
    # only the full segment's row (Δτ=2 seed 0 at 600) is missing; its block mate's is kept
    assert steps == {(0, 0): {200, 400, 600}, (0, 1): {200, 400, 600},
                     (FULL_AUX, FULL_SEED): {200, 400}, (FULL_AUX, 1): {200, 400, 600}}
    assert len(table) == len(reference[1][0]) - 1
    assert not (src / "race" / GROUP / "failed.json").exists() or \
        json.loads((src / "race" / GROUP / "failed.json").read_text()) == []  # not "failed"
    out = _copy(src, tmp_path / "sweep")
    _unfill(out)  # space freed
    _sweep(out)
    _same_as(reference[1], out)


@pytest.mark.slow
def test_a_deleted_rung_checkpoint_is_rebuilt_by_retraining(reference, stopped, tmp_path):
    out = _copy(stopped[0], tmp_path / "sweep")
    _unfill(out)
    ckpt = _full_checkpoint(out)  # the one the unfinished segment restores
    assert (ckpt / "trial.pt").exists()
    shutil.rmtree(ckpt)
    code, lines = run_check(out)
    assert code == 1 and any(f"Δτ={FULL_AUX} seeds [{FULL_SEED}] resume from the checkpoint "
                             "at step 400, which is missing" in ln for ln in lines), lines
    printed = _sweep(out)
    assert (f"Δτ={FULL_AUX} seeds [{FULL_SEED}]: the checkpoint at step 400 is missing; "
            "re-training steps 0..400") in printed, printed
    _same_as(reference[1], out)


@pytest.mark.slow
def test_a_truncated_table_mid_sweep_is_rebuilt_from_the_log(reference, stopped, tmp_path):
    out = _copy(stopped[0], tmp_path / "sweep")
    _unfill(out)
    os.truncate(results_path(out), 1000)
    code, lines = run_check(out)
    assert code == 1 and "results.parquet is damaged" in lines[0]
    printed = _sweep(out)
    notices = [ln for ln in printed.splitlines() if "results.parquet was damaged" in ln]
    rows = len(reference[1][0]) - 1  # every row but the full segment's (Δτ=2 seed 0 at 600)
    assert len(notices) == 1 and f"rebuilt {rows} row(s) from log/" in notices[0], printed
    _same_as(reference[1], out)


@pytest.mark.slow
def test_a_copied_directory_resumes_on_another_machine(reference, stopped, tmp_path):
    # Another machine: another path, and the sweep that ran there left its lock record.
    out = _copy(stopped[0], tmp_path / "elsewhere" / "copy")
    _unfill(out)
    (out / HOLDER_FILE).write_text(json.dumps({"pid": 1, "host": "the-other-machine",
                                               "started_utc": "2026-01-01T00:00:00"}))
    with pytest.raises(SweepLocked, match="the-other-machine") as err:
        _sweep(out)
    assert "\n" not in str(err.value) and f"delete {out / HOLDER_FILE}" in str(err.value)
    (out / HOLDER_FILE).unlink()  # as the refusal says
    _sweep(out)
    _same_as(reference[1], out)


# ------------------------------------------------ a finished sweep damaged (default tier)
def test_a_truncated_table_of_a_finished_sweep_is_rebuilt(reference, tmp_path):
    """The issue's acceptance: truncated to 1000 bytes, the same command, the same table."""
    out = _copy(reference[0], tmp_path / "sweep")
    os.truncate(results_path(out), 1000)
    printed = _sweep(out)
    assert "results.parquet was damaged (unreadable): rebuilt 12 row(s)" in printed
    _same_as(reference[1], out)
    assert run_check(out)[0] == 0
    results_path(out).unlink()  # lost altogether
    assert "results.parquet was missing: rebuilt 12 row(s)" in _sweep(out)
    _same_as(reference[1], out)


def test_a_full_disk_on_the_drivers_table_write_stops_in_one_line(reference, tmp_path,
                                                                   monkeypatch):
    import errno

    import adrl.results

    out = _copy(reference[0], tmp_path / "sweep")
    os.truncate(results_path(out), 1000)
    real = adrl.results.write_table

    def full(df, path):  # the table's temp file cannot be written
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr("adrl.sweep.run.monitor.write_table", full)
    with pytest.raises(SweepStorageError) as err:
        _sweep(out)
    assert "\n" not in str(err.value) and "No space left on device" in str(err.value)
    assert results_path(out).stat().st_size == 1000  # untouched; the log still has it all
    assert not (out / "sweep.lock.json").exists()  # the lock was released
    monkeypatch.setattr("adrl.sweep.run.monitor.write_table", real)
    _sweep(out)
    _same_as(reference[1], out)


def test_a_truncated_race_json_and_journal_are_rebuilt(reference, tmp_path):
    out = _copy(reference[0], tmp_path / "sweep")
    os.truncate(race_path(out), race_path(out).stat().st_size // 2)
    journal = out / "optuna.journal"
    os.truncate(journal, journal.stat().st_size - 100)  # cuts its last record(s)
    code, lines = run_check(out)
    assert code == 1
    assert any("race.json is damaged" in ln for ln in lines)
    assert any("optuna.journal ends in a cut record" in ln for ln in lines)
    assert any(f"the study of {GROUP} does not mirror the table" in ln for ln in lines)
    printed = _sweep(out)
    assert "race.json was damaged: rebuilt from the table" in printed
    assert "optuna.journal ended in a cut record" in printed
    assert f"rewrote the study of {GROUP}" in printed
    _same_as(reference[1], out)
    check_race_storage_agrees_with_table(out, read_table(out), GROUP, SPEC)
    assert run_check(out)[0] == 0


@pytest.mark.parametrize("edit, key", [
    ({"profiles": {"smoke": {"total_steps": 600, "eval_interval": 200, "eval_episodes": 2,
                             "seeds": 2}}}, "budget"),
    ({"envs": ["toy-stochastic"]}, "groups"),
    ({"env_kwargs": {"q": 0.3}}, "env_kwargs")])
def test_a_trial_layer_edited_between_runs_is_refused_and_nothing_changes(reference, tmp_path,
                                                                         edit, key):
    """What a trial computes (its budget, env, env arguments) is the directory's: another is
    refused in one line naming the key, before anything is written. (A race's decisions —
    Δτ candidates, seeds, confidence — may change: tests/sweep/run/test_extend.py.)"""
    out = _copy(reference[0], tmp_path / "sweep")
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    edited = parse_spec({**RAW, **edit})
    with pytest.raises(ConfigError, match=rf"different design \(differs in \['{key}'") as err:
        run_sweep(edited, out, workers=2, probe=False, stream=io.StringIO())
    assert "\n" not in str(err.value)
    after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    assert after == before


def test_the_log_is_the_table(reference):
    """Every row of the reference table is in the log with the same values, and --check
    agrees."""
    table = read_table(reference[0])
    rows = log.compact(log.read_log(reference[0]).records)
    assert len(rows) == len(table)
    for r in table.itertuples(index=False):
        entry = rows[(GROUP, r.tune_trial_id, r.seed, r.step)]
        assert entry["return_mean"] == r.return_mean and entry["aux_delay"] == r.aux_delay
    code, lines = run_check(reference[0])
    assert code == 0 and lines[0].startswith("[check] ok: table (12 rows)")


# ------------------------------------------------ holes in the log of a finished sweep (default)
def _log_file(sweep_dir: Path, cand: str, start: int) -> Path:
    """Seed 0's log file of a segment (a tabular learner trains each seed on its own)."""
    return log.segment_log(sweep_dir, GROUP, cand, 0, start, seed=0)


def _hole_lines(lines: list[str]) -> list[str]:
    return [ln for ln in lines if "hole in log/" in ln]


def test_a_cut_line_mid_file_with_the_table_deleted_is_retrained(reference, tmp_path):
    """The issue's silent hole: once, 11 of 12 rows and exit 0. Now re-trained."""
    out = _copy(reference[0], tmp_path / "sweep")
    path = _log_file(out, "dt2", 0)  # steps 200, 400: the first line is mid-file
    lines = path.read_text().splitlines()
    assert len(lines) == 2
    path.write_text(lines[0][: len(lines[0]) // 2] + "\n" + lines[1] + "\n")
    results_path(out).unlink()
    code, found = run_check(out)
    rel = path.relative_to(out).as_posix()
    assert code == 1 and _hole_lines(found) == [
        f"[check] repair: hole in log/, cut line: {GROUP} dt2 block 0 seeds [0] step 200 "
        f"({rel}:1): a resume re-trains it from the latest checkpoint before it (same values)",
        f"[check] repair: hole in log/, missing step: {GROUP} dt2 seeds [0] step 200: a resume "
        "re-trains it from the latest checkpoint before it (same values)"]
    printed = _sweep(out)
    assert f"{GROUP}: marked finished but its race is not: racing on" in printed
    _same_as(reference[1], out)
    assert run_check(out)[0] == 0  # whole again; the cut line is kept aside (.damaged)
    assert path.with_name(path.name + ".damaged").exists()


def test_a_missing_step_with_the_table_deleted_is_retrained(reference, tmp_path):
    out = _copy(reference[0], tmp_path / "sweep")
    path = _log_file(out, "dt0", 0)
    path.write_text(path.read_text().splitlines()[1] + "\n")  # step 200's line removed
    results_path(out).unlink()
    code, found = run_check(out)
    assert code == 1 and [ln.split(": a resume")[0] for ln in _hole_lines(found)] == [
        f"[check] repair: hole in log/, missing step: {GROUP} dt0 seeds [0] step 200"]
    _sweep(out)
    _same_as(reference[1], out)
    assert run_check(out)[0] == 0


def test_a_lost_log_file_with_the_table_intact_keeps_every_row(reference, tmp_path):
    """Re-logged rows never replace later steps: the second resume keeps them all too."""
    out = _copy(reference[0], tmp_path / "sweep")
    _log_file(out, "dt2", 0).unlink()  # seed 0's steps 200, 400; 600 is in dt2-b0s0-400
    code, found = run_check(out)
    assert code == 1 and _hole_lines(found) == [
        f"[check] repair: hole in log/, missing step: {GROUP} dt2 seeds [0] steps 200..400: "
        "a resume keeps results.parquet's copy of it and logs it again"]
    assert "the log lacked 2 row(s) of results.parquet" in _sweep(out)
    _same_as(reference[1], out)
    assert run_check(out)[0] == 0
    _sweep(out)  # once, the re-logged rows superseded step 600 here
    _same_as(reference[1], out)
    assert run_check(out)[0] == 0


def _flip_a_digit(path: Path, line: int) -> None:
    """Change one digit of the first seed's return_mean on a line; the line still parses."""
    lines = path.read_text().splitlines()
    head, sep, tail = lines[line].partition('"return_mean": ')
    i = next(k for k, ch in enumerate(tail) if ch.isdigit())
    lines[line] = head + sep + tail[:i] + str((int(tail[i]) + 1) % 10) + tail[i + 1:]
    assert json.loads(lines[line])["seeds"][0]["return_mean"] != \
        json.loads(path.read_text().splitlines()[line])["seeds"][0]["return_mean"]
    path.write_text("\n".join(lines) + "\n")


def test_a_flipped_digit_that_still_parses_is_detected_and_never_taken(reference, tmp_path):
    for table in ("intact", "deleted"):
        out = _copy(reference[0], tmp_path / table)
        path = _log_file(out, "dt2", 400)  # step 600
        _flip_a_digit(path, 0)
        if table == "deleted":
            results_path(out).unlink()
        code, found = run_check(out)
        rel = path.relative_to(out).as_posix()
        action = ("keeps results.parquet's copy of it and logs it again" if table == "intact"
                  else "re-trains it from the latest checkpoint before it (same values)")
        assert code == 1 and _hole_lines(found) == [
            f"[check] repair: hole in log/, checksum: {GROUP} dt2 block 0 seeds [0] step "
            f"600 ({rel}:1): a resume {action}"]
        _sweep(out)
        _same_as(reference[1], out)
        assert run_check(out)[0] == 0


# ---------------------------------------------------------------- processes that die (slow)
def _cli(spec_file: Path, out: Path, log_file: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "adrl.cli", "sweep", "--spec", str(spec_file), "--out",
           str(out), "--workers", "2", "--no-probe", "--no-report"]
    with log_file.open("w") as f:
        return subprocess.Popen(cmd, cwd=REPO, stdout=f, stderr=subprocess.STDOUT, text=True)


def _wait_for_rows(out: Path, proc: subprocess.Popen, pred, timeout: float = 600) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
        try:
            steps = pd.read_parquet(results_path(out), columns=["step"])["step"]
        except (OSError, ValueError):
            continue
        if pred(steps):
            return True
    return False


def _spec_file(tmp_path: Path) -> Path:
    path = tmp_path / "faults.yaml"
    path.write_text(yaml.safe_dump(RAW))
    return path


def _sweep_workers(out: Path) -> list[int]:
    """Live Tune trainable processes of this sweep's Ray session (their cwd is in its temp
    dir), not those of any other Ray on the machine."""
    temp = str((out / "ray").resolve())
    pids = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            cmd = (proc / "cmdline").read_bytes().decode(errors="replace")
            cwd = os.readlink(proc / "cwd")
        except OSError:
            continue
        if cmd.startswith("ray::ImplicitFunc") and cwd.startswith(temp + "/"):
            pids.append(int(proc.name))
    return pids


@pytest.mark.slow
def test_two_terminals_the_second_is_refused_and_the_first_finishes_alone(reference,
                                                                          tmp_path):
    spec_file, out = _spec_file(tmp_path), tmp_path / "sweep"
    first = _cli(spec_file, out, tmp_path / "first.log")
    try:
        assert _wait_for_rows(out, first, lambda s: len(s) > 0), \
            (tmp_path / "first.log").read_text()
        second = subprocess.run(
            [sys.executable, "-m", "adrl.cli", "sweep", "--spec", str(spec_file), "--out",
             str(out), "--workers", "2", "--no-probe", "--no-report"], cwd=REPO,
            capture_output=True, text=True, timeout=300)
        assert second.returncode != 0
        lines = (second.stdout + second.stderr).strip().splitlines()
        assert len(lines) == 1 and "in use by another sweep" in lines[0], lines
        assert f"pid {first.pid}" in lines[0]
        assert first.wait(timeout=600) == 0, (tmp_path / "first.log").read_text()
    finally:
        if first.poll() is None:
            first.kill()
    _same_as(reference[1], out)


@pytest.mark.slow
def test_kill_9_of_a_worker_mid_segment_retries_it_to_the_same_table(reference, tmp_path):
    spec_file, out = _spec_file(tmp_path), tmp_path / "sweep"
    proc = _cli(spec_file, out, tmp_path / "run.log")
    try:
        # The first trainable process of round 0 that shows up (a toy segment trains for
        # milliseconds, so "mid-segment" is as close as a process kill can aim).
        deadline, victims = time.monotonic() + 600, []
        while not victims and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
            victims = _sweep_workers(out) if (out / "ray").exists() else []
        assert victims, (tmp_path / "run.log").read_text()
        os.kill(victims[0], signal.SIGKILL)
        assert proc.wait(timeout=600) == 0, (tmp_path / "run.log").read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
    _same_as(reference[1], out)


@pytest.mark.slow
def test_sigint_twice_then_the_same_command_gives_the_same_table(reference, tmp_path):
    spec_file, out = _spec_file(tmp_path), tmp_path / "sweep"
    proc = _cli(spec_file, out, tmp_path / "run.log")
    try:
        assert _wait_for_rows(out, proc, lambda s: (s == 200).any())
        proc.send_signal(signal.SIGINT)
        time.sleep(0.5)
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(timeout=300)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert rc != 0, (tmp_path / "run.log").read_text()
    again = _cli(spec_file, out, tmp_path / "rerun.log")
    assert again.wait(timeout=600) == 0, (tmp_path / "rerun.log").read_text()
    _same_as(reference[1], out)
