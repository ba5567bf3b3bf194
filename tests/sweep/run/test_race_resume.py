"""Reliability of the race: kill -9 of the driver mid-race, re-run, same table value for value.

A race restores every segment from a rung checkpoint, uninterrupted or not, so a killed and
resumed race must give the uninterrupted run's table (every column but ``wall_s`` and
``git_commit``) and the same ``race.json`` answers. One case per agent family (tabular, DQN,
SAC), each with a tiny budget and a race of 2 rungs × up to 2 seed blocks (several rounds).

Slow tier (each case starts Ray three times): ``make test-slow``.
"""

from __future__ import annotations

import copy
import json
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
import torch
import yaml

from adrl.config import TrialConfig
from adrl.results import COLUMNS, race_path, read_table, results_path
from adrl.sweep.run.trainable import segment_checkpoint
from adrl.sweep.spec import parse_spec
from adrl.trial import run_trial
from tests.sweep.run.test_resume import _ray_leftovers

REPO = Path(__file__).resolve().parents[3]
VALUES = [c for c in COLUMNS if c not in ("wall_s", "git_commit")]  # not timing / checkout
KEY = ["env", "delay", "noise", "algo", "aux_delay", "tune_trial_id", "seed", "step"]
# 2 rungs; seed block 0 = seeds 0, 1, block 1 = seeds 2, 3. At 95 % nothing separates at these
# budgets, so every non-leader stays contested and (futility off, so hopeless comparisons are
# raced on) block 1 is trained too, straight to the end: 3 rounds.
RACE = {"type": "race", "rungs": [0.5, 1.0], "confidence": 0.95, "seeds_min": 2,
        "seeds_step": 2, "seeds_max": 4, "futility": False}


def _spec(name: str, algo: str, env: str, delay: int, aux: list[int], total: int,
          interval: int, hparams: dict[str, Any], noise: float = 0.0) -> dict[str, Any]:
    return {"name": name, "algo": algo, "envs": [env], "delays": [delay], "noises": [noise],
            "aux_delays": aux, "profile": "smoke",
            "profiles": {"smoke": {"total_steps": total, "eval_interval": interval,
                                   "eval_episodes": 1, "seeds": 4, "hparams": hparams}},
            "pruner": RACE, "retries": 0}


FAMILIES = {
    "tabular": _spec("race-ql", "ad-ql", "toy-tradeoff", 5, [0, 2, 4], 600, 100, {}),
    # Greedy evaluations of a barely trained DQN on Acrobot mostly time out (-500): the race
    # may then settle after block 0 (2 rounds), and the table's returns say little about the
    # agent, hence test_rung_segments_continue_identically below (weights, not returns).
    "dqn": _spec("race-dqn", "ad-dqn", "Acrobot-v1", 10, [0, 5], 1200, 200,
                 {"learning_starts": 200, "eps_decay_steps": 800, "buffer_size": 1200,
                  "batch_size": 32, "hidden": [32, 32], "train_freq": 4,
                  "target_update_freq": 200}, noise=0.1),
    "sac": _spec("race-sac", "ad-sac", "Pendulum-v1", 5, [0, 4], 400, 100,
                 {"learning_starts": 50, "buffer_size": 400, "batch_size": 32,
                  "hidden": [32, 32]}),
}


def _cli(spec_file: Path, out: Path, log: Path) -> subprocess.Popen:
    """The sweep driver; its output goes to a file (Ray's children may inherit the handle)."""
    cmd = [sys.executable, "-m", "adrl.cli", "sweep", "--spec", str(spec_file), "--out",
           str(out), "--workers", "2", "--no-probe", "--no-report"]
    with log.open("w") as f:
        return subprocess.Popen(cmd, cwd=REPO, stdout=f, stderr=subprocess.STDOUT, text=True)


def _finish(proc: subprocess.Popen, log: Path, timeout: float = 600) -> tuple[int, str]:
    rc = proc.wait(timeout=timeout)
    return rc, log.read_text()


def _sorted(df: pd.DataFrame) -> pd.DataFrame:
    return df.sort_values(KEY, kind="stable", na_position="first")[VALUES].reset_index(drop=True)


def _answers(sweep_dir: Path) -> dict[str, Any]:
    return json.loads(race_path(sweep_dir).read_text())


def _rung_steps(spec: dict[str, Any]) -> tuple[int, int]:
    prof = spec["profiles"]["smoke"]
    total, interval = prof["total_steps"], prof["eval_interval"]
    first = next(s for s in range(interval, total + 1, interval) if s >= 0.5 * total)
    return first, total


@pytest.mark.slow
@pytest.mark.parametrize("family", list(FAMILIES))
def test_killed_race_resumes_to_the_uninterrupted_table(tmp_path, family):
    spec = FAMILIES[family]
    spec_file = tmp_path / "spec.yaml"
    spec_file.write_text(yaml.safe_dump(spec))
    ref_dir, out = tmp_path / "ref", tmp_path / "sweep"
    rung, total = _rung_steps(spec)
    try:
        # 1. the uninterrupted race
        t0 = time.monotonic()
        rc, ref_log = _finish(_cli(spec_file, ref_dir, tmp_path / "ref.log"),
                              tmp_path / "ref.log")
        ref_s = time.monotonic() - t0
        assert rc == 0 and race_path(ref_dir).exists(), ref_log
        ref = read_table(ref_dir)
        ref_answers = _answers(ref_dir)
        # the group's rounds, as the driver logs them ("<group>: round 2 — 4 segment(s)")
        rounds = [int(n) for n in re.findall(r": round (\d+) — ", ref_log)]
        assert rounds and rounds == list(range(1, len(rounds) + 1)), ref_log
        assert len(rounds) >= 2, (rounds, ref_answers)
        if family != "dqn":  # block 1 was raced too: 3 rounds
            assert len(rounds) == 3 and set(ref["seed"]) == {0, 1, 2, 3}, ref_answers

        # 2. the same race, killed once a segment of the second round has reported a step
        # between the rungs (mid-race, mid-segment: its rung checkpoint is not written yet)
        log = tmp_path / "killed.log"
        proc = _cli(spec_file, out, log)
        deadline, hit = time.monotonic() + 600, False
        while time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
            try:
                steps = pd.read_parquet(results_path(out), columns=["step"])["step"]
            except (FileNotFoundError, OSError, ValueError):
                continue
            if ((steps > rung) & (steps < total)).any():
                hit = True
                break
        proc.send_signal(signal.SIGKILL)
        rc, killed_log = _finish(proc, log, timeout=60)
        assert hit and rc == -signal.SIGKILL, killed_log
        partial = read_table(out)
        assert not race_path(out).exists()
        assert len(partial) < len(ref) and set(partial["step"]) - {rung, total}, partial
        assert partial["trial_state"].eq("RUNNING").any()

        # 3. the same command again: it resumes and finishes the race
        t0 = time.monotonic()
        rc, log2 = _finish(_cli(spec_file, out, tmp_path / "rerun.log"),
                           tmp_path / "rerun.log")
        rerun_s = time.monotonic() - t0
        assert rc == 0 and race_path(out).exists(), log2
        table = read_table(out)
        pd.testing.assert_frame_equal(_sorted(table), _sorted(ref))
        assert _answers(out) == ref_answers
        time.sleep(2)
        assert _ray_leftovers(out) == []
        print(f"\n[{family}] reference {ref_s:.1f} s, rerun after kill {rerun_s:.1f} s, "
              f"{len(ref)} rows, {len(rounds)} rounds, partial {len(partial)} rows")
    finally:
        for d in (ref_dir, out):
            temp = d / "ray"
            if temp.is_symlink():
                shutil.rmtree(temp.resolve(), ignore_errors=True)


# ---------------------------------------------------------------------------- in process
class _Killed(Exception):
    pass


def _segment(cfg: TrialConfig, seeds: tuple[int, ...], root: Path, start: int, stop: int,
             kill_at: int | None = None) -> tuple[list[list[float]], Any]:
    """What train_segment does for one seed block: restore at ``start``, train, save at
    ``stop``."""
    resume = segment_checkpoint(root, cfg.aux_delay, seeds, start) if start else None
    final = stop >= cfg.total_steps
    out: dict[str, Any] = {}

    def on_eval(records: list[Any], trial: Any) -> None:
        step = records[0].step
        if step == kill_at:
            raise _Killed
        if step == stop and not final:
            trial.save(segment_checkpoint(root, cfg.aux_delay, seeds, stop))
        if step == stop:
            out["agent"] = copy.deepcopy(trial.agent.state_dict())
            out["replay"] = copy.deepcopy(trial.replay.state_dict())

    records = run_trial(cfg, on_eval, resume_from=resume, stop_at=stop, seeds=seeds)
    return [[r.return_mean for r in mine if r.step > start] for mine in records], out


def _same(a: Any, b: Any, where: str = "") -> list[str]:
    """Paths at which two (nested) states differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        if set(a) != set(b):
            return [f"{where}: keys {sorted(map(str, set(a) ^ set(b)))}"]
        return [d for k in a for d in _same(a[k], b[k], f"{where}.{k}")]
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        if len(a) != len(b):
            return [f"{where}: length {len(a)} != {len(b)}"]
        return [d for i, (x, y) in enumerate(zip(a, b, strict=True))
                for d in _same(x, y, f"{where}[{i}]")]
    if isinstance(a, torch.Tensor):
        return [] if torch.equal(a, b) else [where]
    if isinstance(a, np.ndarray):
        return [] if np.array_equal(a, b, equal_nan=a.dtype.kind == "f") else [where]
    return [] if a == b or (a != a and b != b) else [where]


@pytest.mark.slow
@pytest.mark.parametrize("family", list(FAMILIES))
def test_rung_segments_continue_identically(tmp_path, family):
    """A segment killed mid-way and retrained, then continued from its rung, ends like the
    uninterrupted segment chain: same returns, bit-identical agent weights/optimiser/RNG and
    replay (what a resumed race relies on; the table's returns alone may hide a difference)."""
    spec = parse_spec(FAMILIES[family])
    group = spec.groups[0]
    seeds = tuple(spec.seeds[:2])  # a seed block, restored as a whole
    cfg = spec.trial_config(group, group.aux_delays[-1], seeds[0])
    rung, total = _rung_steps(FAMILIES[family])
    interval = spec.budget.eval_interval
    a0, _ = _segment(cfg, seeds, tmp_path / "a", 0, rung)
    a1, end_a = _segment(cfg, seeds, tmp_path / "a", rung, total)
    with pytest.raises(_Killed):  # killed after its first evaluation, before the rung
        _segment(cfg, seeds, tmp_path / "b", 0, rung,
                 kill_at=interval + interval * (rung > interval))
    b0, _ = _segment(cfg, seeds, tmp_path / "b", 0, rung)
    b1, end_b = _segment(cfg, seeds, tmp_path / "b", rung, total)
    assert (b0, b1) == (a0, a1)
    assert _same(end_a["agent"], end_b["agent"], "agent") == []
    assert _same(end_a["replay"], end_b["replay"], "replay") == []
