"""SIGTERM is a stop (adrl.sweep.run.stop): the driver handles it as Ctrl-C, then exits 143.

The handler's logic is the default tier (in-process, milliseconds). The end-to-end check is
the smoke tier: ``adrl sweep --spec toy --profile smoke`` in a subprocess, SIGTERM once
training has begun, one line and exit 143 with no native dump and no Ray process left, then
the same command resumes to the lone run's table and answers.
"""

from __future__ import annotations

import io
import json
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pandas as pd
import pytest

from adrl.sweep.run import stop

REPO = Path(__file__).resolve().parents[3]


@pytest.fixture
def handlers():
    """SIGINT and SIGTERM as they were, put back after the test whatever it did."""
    saved = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    yield
    signal.signal(signal.SIGINT, saved[0])
    signal.signal(signal.SIGTERM, saved[1])


def _tune_like_sigint() -> threading.Event:
    """A SIGINT handler like Tune's during an experiment: sets an event, raises nothing."""
    stopped = threading.Event()
    signal.signal(signal.SIGINT, lambda signum, frame: stopped.set())
    return stopped


# ------------------------------------------------------------------------- the handler (unit)


def test_sigterm_in_the_block_is_ctrl_c_and_the_old_handler_comes_back(handlers):
    def before(signum: int, frame: Any) -> None:
        raise AssertionError("the handler from before the block ran")

    signal.signal(signal.SIGTERM, before)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with pytest.raises(KeyboardInterrupt), stop.sigterm_as_stop():
        assert signal.getsignal(signal.SIGTERM) is not before
        signal.raise_signal(signal.SIGTERM)
        time.sleep(1)  # not reached: the handler raises at the next bytecode
        raise AssertionError("SIGTERM did not interrupt the block")
    assert stop.received() == signal.SIGTERM  # still known after the block
    assert signal.getsignal(signal.SIGTERM) is before


def test_under_tunes_sigint_handler_sigterm_takes_tunes_stop(handlers):
    stopped = _tune_like_sigint()
    try:
        with stop.sigterm_as_stop():
            signal.raise_signal(signal.SIGTERM)  # no exception: Tune ends its experiment
    except KeyboardInterrupt:
        pytest.fail("SIGTERM raised KeyboardInterrupt instead of taking Tune's stop")
    assert stopped.is_set() and stop.received() == signal.SIGTERM


def test_sigint_ignored_still_stops(handlers):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # e.g. a background job of a script
    with pytest.raises(KeyboardInterrupt), stop.sigterm_as_stop():
        signal.raise_signal(signal.SIGTERM)


def test_reinstall_puts_the_handler_back_after_ray_replaced_it(handlers):
    def rays(signum: int, frame: Any) -> None:  # what ray.init installs
        sys.exit(signum)

    signal.signal(signal.SIGINT, signal.default_int_handler)
    with pytest.raises(KeyboardInterrupt), stop.sigterm_as_stop():
        signal.signal(signal.SIGTERM, rays)
        stop.reinstall()
        signal.raise_signal(signal.SIGTERM)  # KeyboardInterrupt, not SystemExit(15)
    signal.signal(signal.SIGTERM, rays)
    stop.reinstall()  # no block open: left alone
    assert signal.getsignal(signal.SIGTERM) is rays


def test_a_block_without_a_signal_received_nothing(handlers):
    signal.signal(signal.SIGINT, signal.default_int_handler)
    with pytest.raises(KeyboardInterrupt), stop.sigterm_as_stop():
        signal.raise_signal(signal.SIGTERM)
    with stop.sigterm_as_stop():  # a new block forgets the last one's signal
        pass
    assert stop.received() is None


def _sweep_args(out: Path) -> Any:
    from adrl.cli import build_parser

    return build_parser().parse_args(["sweep", "--spec", "toy", "--profile", "smoke", "--out",
                                      str(out), "--no-probe", "--no-report"])


@pytest.mark.parametrize("where", ["outside Tune", "in a Tune experiment", "ctrl-c"])
def test_the_sweep_command_maps_sigterm_to_143_in_one_line(where, tmp_path, monkeypatch,
                                                           capsys, handlers):
    from adrl.sweep import command
    from adrl.sweep.run import runner
    from adrl.sweep.run.rounds import SweepInterrupted, interrupted_line

    signal.signal(signal.SIGINT, signal.default_int_handler)
    outer = signal.getsignal(signal.SIGTERM)

    def fake_sweep(spec: Any, sweep_dir: Path, **kwargs: Any) -> None:
        if where == "ctrl-c":
            signal.raise_signal(signal.SIGINT)
        elif where == "outside Tune":
            signal.raise_signal(signal.SIGTERM)
        else:
            stopped = _tune_like_sigint()
            try:
                signal.raise_signal(signal.SIGTERM)
            except KeyboardInterrupt:
                raise AssertionError("SIGTERM did not take Tune's stop") from None
            assert stopped.is_set()
            raise SweepInterrupted(interrupted_line(Path(sweep_dir)))
        time.sleep(1)
        raise AssertionError("the signal did not stop the sweep")

    monkeypatch.setattr(runner, "run_sweep", fake_sweep)
    code, sweep_dir = command.run(_sweep_args(tmp_path / "s"))
    err = capsys.readouterr().err.splitlines()
    assert sweep_dir is None and len(err) == 1, err
    assert "re-run the same command to resume" in err[0]
    if where == "ctrl-c":
        assert code == 130 and "SIGTERM" not in err[0]
    else:
        assert code == 143 and err[0].startswith("[sweep] stopped by SIGTERM; state saved in")
    assert signal.getsignal(signal.SIGTERM) is outer


def test_adrl_train_exits_143_in_one_line_on_sigterm(tmp_path, monkeypatch, capsys, handlers):
    import adrl.trial.run_dir  # the CLI imports train_in_dir from there
    from adrl.cli import main

    def fake_train(*args: Any, **kwargs: Any) -> None:
        signal.raise_signal(signal.SIGTERM)
        time.sleep(1)
        raise AssertionError("SIGTERM did not stop the training")

    signal.signal(signal.SIGINT, signal.default_int_handler)
    monkeypatch.setattr(adrl.trial.run_dir, "train_in_dir", fake_train)
    code = main(["train", "--algo", "ad-ql", "--env", "toy-tradeoff", "--delay", "2",
                 "--steps", "100", "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.splitlines()
    assert code == 143 and len(err) == 1, err
    assert err[0].startswith("adrl train: stopped by SIGTERM; the run in")


# ------------------------------------------------------------- a real smoke sweep (smoke tier)

CMD = ["sweep", "--spec", "toy", "--profile", "smoke", "--workers", "2", "--no-probe",
       "--no-report"]
KEY = ["env", "delay", "noise", "algo", "aux_delay", "tune_trial_id", "seed", "step"]


def _values(sweep_dir: Path) -> tuple[pd.DataFrame, Any]:
    from adrl.results import COLUMNS, race_path, read_table

    values = [c for c in COLUMNS if c not in ("wall_s", "git_commit")]  # timing / checkout
    table = read_table(sweep_dir).sort_values(KEY, kind="stable", na_position="first")
    return table[values].reset_index(drop=True), json.loads(race_path(sweep_dir).read_text())


def _ray_processes(sweep_dir: Path) -> list[str]:
    """Live processes of the sweep's local Ray: its temp dir on their command line (GCS,
    raylet, dashboard, monitors) or its nodes' id in their environment (workers, agents)."""
    temp = (sweep_dir / "ray").resolve()
    nodes = {f.name.rsplit("_", 1)[-1] for f in temp.glob("session_*/gcs_server_port_*")}
    assert nodes, f"no Ray session under {temp}"
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        try:
            args = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            env = (proc / "environ").read_bytes().decode(errors="replace").split("\0")
            state = (proc / "stat").read_text().rsplit(")", 1)[-1].split()[0]
        except OSError:
            continue
        if state != "Z" and (str(temp) in args or any(f"RAY_NODE_ID={n}" == kv
                                                      for kv in env for n in nodes)):
            found.append(f"{proc.name} {args[:120]}")
    return found


@pytest.fixture(scope="module")
def lone(ray_local, tmp_path_factory):
    """The uninterrupted sweep (in-process, the session's 2-CPU Ray; the table is a pure
    function of (spec, seeds), whatever the workers)."""
    from adrl.sweep.command import resolve
    from adrl.sweep.run.runner import run_sweep

    out = tmp_path_factory.mktemp("lone") / "sweep"
    spec, _ = resolve(_sweep_args(out))
    run_sweep(spec, out, workers=2, probe=False, stream=io.StringIO())
    return _values(out)


@pytest.mark.slow  # ~40 s idle, ~2 min under load: the issue puts tests past seconds here
def test_sigterm_stops_a_smoke_sweep_in_one_line_and_the_same_command_resumes(lone, tmp_path):
    from adrl.results import race_path, results_path

    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "adrl.cli", *CMD, "--out", str(out)]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stderr is not None
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(proc.stderr.readline, "")))
    reader.start()
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:  # until training has begun
        time.sleep(0.2)
        if results_path(out).exists() and len(pd.read_parquet(results_path(out))) > 0:
            break
    assert proc.poll() is None, "".join(lines)
    seen = len(lines)
    proc.send_signal(signal.SIGTERM)
    code = proc.wait(timeout=120)
    reader.join(timeout=10)
    log = "".join(lines)
    after = lines[seen:]
    assert code == 143, log
    assert "SIGTERM received" not in log and "PC: @" not in log, log
    assert len(after) <= 2, after
    assert after[-1].startswith(f"[sweep] stopped by SIGTERM; state saved in {out}")
    assert "re-run the same command to resume" in after[-1]
    assert not race_path(out).exists()  # stopped before the race was decided
    assert _ray_processes(out) == []  # ray.shutdown and the reaper ran before the exit

    again = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    table, answers = _values(out)
    pd.testing.assert_frame_equal(table, lone[0])
    assert answers == lone[1]
