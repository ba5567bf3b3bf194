"""Issue 30's acceptance: a sweep of a user's env from an empty directory holding only its module.

``PYTHONPATH=. adrl sweep --env myrobot:MyChain-v0 --delay 3 --profile smoke`` (the Discrete
task; about 30-50 s here, the default tier's one end-to-end run of a user env) and the same for
the Box task ``myrobot:MyPoint-v0`` (AD-SAC, minutes: slow tier) finish with an answer and a
report; a deliberately unseeded env is refused before anything is written.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

USERENVS = Path(__file__).resolve().parents[2] / "userenvs"


def _sweep(cwd: Path, *args: str, timeout: int = 900) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    env.update(PYTHONPATH=".", OMP_NUM_THREADS="1")
    adrl = str(Path(sys.executable).with_name("adrl"))  # the console script, as a user runs it
    return subprocess.run([adrl, "sweep", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)


def _empty_dir_with(tmp_path: Path, *modules: str) -> Path:
    for name in modules:
        shutil.copy(USERENVS / name, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(modules)
    return tmp_path


def _check_answer_and_report(cwd: Path, out: Path, env: str, result: subprocess.
                             CompletedProcess[str]) -> None:
    assert result.returncode == 0, result.stderr[-3000:]
    key = {"myrobot:MyChain-v0": "myrobot_MyChain-v0_d3_p0.1_ad-dqn",
           "myrobot:MyPoint-v0": "myrobot_MyPoint-v0_d3_p0.1_ad-sac"}[env]
    answers = json.loads((out / "race.json").read_text())
    assert list(answers) == [key]  # the group key is a safe directory name
    assert answers[key]["best"] in (0, 1, 2)
    assert f"{env} Δ=3 p=0.1" in answers[key]["line"]  # the full name in the answer
    table = pd.read_parquet(out / "results.parquet")
    assert set(table["env"]) == {env} and len(table) > 0
    assert (out / "tune" / key).is_dir() or any(out.rglob(key))
    assert (out / "report" / "index.html").is_file()
    assert env in (out / "report" / "index.html").read_text()
    # ε: no reference for a user env, so the plan says ε = 0 and why, never acrobot's 5.
    assert "ε = 0: no comparison can end 'equivalent'" in result.stderr


@pytest.mark.smoke
def test_a_discrete_user_env_sweeps_from_an_empty_directory(tmp_path: Path) -> None:
    cwd = _empty_dir_with(tmp_path, "myrobot.py")
    out = cwd / "runs" / "chain"
    result = _sweep(cwd, "--env", "myrobot:MyChain-v0", "--delay", "3", "--profile", "smoke",
                    "--workers", "2", "--no-probe", "--out", str(out))
    _check_answer_and_report(cwd, out, "myrobot:MyChain-v0", result)


@pytest.mark.slow  # AD-SAC's 12k smoke env steps: minutes on 2 cores
def test_a_box_user_env_sweeps_from_an_empty_directory(tmp_path: Path) -> None:
    cwd = _empty_dir_with(tmp_path, "myrobot.py")
    out = cwd / "runs" / "point"
    result = _sweep(cwd, "--env", "myrobot:MyPoint-v0", "--delay", "3", "--profile", "smoke",
                    "--workers", "2", "--no-probe", "--out", str(out))
    _check_answer_and_report(cwd, out, "myrobot:MyPoint-v0", result)


@pytest.mark.parametrize(("env", "needle"), [
    ("badenvs:Unseeded-v0", "is not reproducible"),
    ("badenvs:Endless-v0", "has no max_episode_steps"),
    ("badenvs:DictObservation-v0", "FlattenObservation"),
])
def test_a_bad_user_env_is_refused_in_one_line_before_anything_is_written(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        env: str, needle: str) -> None:
    # In process (the console script's main), so it takes a second: the run above shows the
    # subprocess path; tests/envs/test_user_envs.py the bare-id hint.
    from adrl.cli import main

    cwd = _empty_dir_with(tmp_path, "myrobot.py", "badenvs.py")
    monkeypatch.chdir(cwd)
    monkeypatch.syspath_prepend(str(cwd))
    code = main(["sweep", "--env", env, "--delay", "3", "--profile", "smoke", "--out",
                 "runs/x"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines
    assert not (cwd / "runs").exists()  # nothing written, nothing recorded as failed
