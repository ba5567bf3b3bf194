"""adrl.report.dashboard: the journal path helper and a live optuna-dashboard on localhost."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

from adrl.report.dashboard import JOURNAL_FILE, dashboard_command, journal_path, main
from adrl.report.load import ReportError


def _journal(sweep: Path) -> Path:
    import optuna
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sweep.mkdir(parents=True, exist_ok=True)
    storage = JournalStorage(JournalFileBackend(str(sweep / JOURNAL_FILE)))
    study = optuna.create_study(storage=storage, study_name="toy-d4", direction="maximize")
    study.optimize(lambda t: t.suggest_int("aux_delay", 0, 3), n_trials=2)
    return sweep / JOURNAL_FILE


def test_journal_path_and_clear_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(ReportError, match=r"holds no Optuna journal optuna\.journal"):
        journal_path(tmp_path)
    with pytest.raises(ReportError, match="not a directory"):
        journal_path(tmp_path / "missing")
    path = _journal(tmp_path / "s")
    assert journal_path(tmp_path / "s") == path
    assert main([str(tmp_path / "s")]) == 0 and capsys.readouterr().out.strip() == str(path)
    assert main([str(tmp_path)]) == 2 and "no Optuna journal" in capsys.readouterr().err
    cmd = dashboard_command(tmp_path / "s", port=9999)
    assert cmd[-1] == str(path) and ["--host", "127.0.0.1"] == cmd[1:3]


def test_optuna_dashboard_serves_the_sweeps_studies(tmp_path: Path) -> None:
    pytest.importorskip("optuna_dashboard")
    _journal(tmp_path / "s")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    cmd = dashboard_command(tmp_path / "s", port=port)
    exe = str(Path(sys.executable).with_name("optuna-dashboard"))
    proc = subprocess.Popen([exe, *cmd[1:]], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/studies",
                                            timeout=2) as r:
                    body = json.loads(r.read())
                break
            except OSError:
                if time.monotonic() > deadline or proc.poll() is not None:
                    raise
                time.sleep(0.3)
        assert [s["study_name"] for s in body["study_summaries"]] == ["toy-d4"]
    finally:
        proc.terminate()
        proc.wait(timeout=10)
