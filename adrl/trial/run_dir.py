"""``adrl train``'s run directory: ``config.json``, ``evals.csv``, TensorBoard scalars, the
final checkpoint, and the progress line on the terminal.

:func:`train_in_dir` runs a trial (or a block of seeds, one run directory per seed) through
:func:`adrl.trial.run_trial` with a sink that writes these files; the sweep never uses them
(its sink is ``ray.tune.report``, :mod:`adrl.sweep.run.trainable`).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any, TextIO

from adrl.algos import ALGOS
from adrl.config import TrialConfig
from adrl.errors import ConfigError
from adrl.provenance import provenance
from adrl.trial import run_trial
from adrl.trial.loop import EVAL_COLUMNS, EvalRecord, Trial, trial_device
from adrl.work import hms


class CsvEvalSink:
    """Writes ``evals.csv``: EVAL_COLUMNS, then one column per training diagnostic.

    Diagnostics are named as the agent's ``metrics()`` names them, in order of first
    appearance; a value an agent did not report at an evaluation is left empty. An agent may
    start reporting a diagnostic late (a loss once learning starts), so the file is rewritten
    whole at every evaluation (atomically: a temp file renamed over it) with the union of the
    columns; evaluations are few, so this costs nothing next to training.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.rows: list[dict[str, Any]] = []
        self.columns: list[str] = list(EVAL_COLUMNS)
        self._write()

    def __call__(self, record: EvalRecord) -> None:
        row = {**record.row(), **record.metrics}
        for name in row:
            if name not in self.columns:
                self.columns.append(name)
        self.rows.append(row)
        self._write()

    def _write(self) -> None:
        tmp = self.path.with_name(f".{self.path.name}.tmp{os.getpid()}")
        with tmp.open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=self.columns, restval="")
            writer.writeheader()
            writer.writerows(self.rows)
        os.replace(tmp, self.path)

    def close(self) -> None:
        return None


class Progress:
    """A one-line progress display: step, %, steps/s, ETA and the latest evaluation return.

    Redraws in place on a terminal; elsewhere prints a line every ``every_s`` seconds.
    """

    def __init__(self, total: int, stream: TextIO = sys.stderr, every_s: float | None = None):
        self.total = total
        self.stream = stream
        self.tty = stream.isatty()
        self.every_s = every_s if every_s is not None else (0.5 if self.tty else 30.0)
        self.t0 = time.perf_counter()
        self._last = self.t0
        self._step0: int | None = None

    def update(self, step: int, last: EvalRecord | None) -> None:
        now = time.perf_counter()
        if self._step0 is None:
            self._step0 = step - 1
        if now - self._last < self.every_s and step < self.total:
            return
        self._last = now
        rate = (step - self._step0) / max(now - self.t0, 1e-9)
        eta = (self.total - step) / max(rate, 1e-9)
        ret = f" eval {last.return_mean:.1f}" if last is not None else ""
        line = (f"[adrl] {step}/{self.total} ({100 * step / self.total:.0f}%) "
                f"{rate:.0f} steps/s ETA {hms(eta)}{ret}")
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


# What config.json tells a reader of the run about x_t, as the env wrappers build it
# (adrl.envs.delay), so a run directory explains its inputs without the code at hand.
DELAY_SEMANTICS = {
    "observation": "x_t = concat(s_{t-D}, a_{t-D}, ..., a_{t-1}), actions oldest first, "
    "discrete actions one-hot",
    "action_encoding": "onehot",
    "padding": "before D steps have passed the state slot holds s_0 and pre-episode action "
    "slots are zeros",
    "undelayed": "reward, terminated and truncated arrive undelayed",
    "action_noise": "with probability p the executed action is uniform; the intended one is "
    "stored",
}


def delay_semantics(config: TrialConfig) -> dict[str, str]:
    """:data:`DELAY_SEMANTICS` as they hold for ``config`` (its action encoding)."""
    if config.action_encoding == "onehot":
        return dict(DELAY_SEMANTICS)
    return {
        **DELAY_SEMANTICS,
        "observation": "x_t = concat(s_{t-D}, a_{t-D}, ..., a_{t-1}), actions oldest first, "
        "discrete actions as their index (one slot each, float)",
        "action_encoding": config.action_encoding,
        "padding": DELAY_SEMANTICS["padding"] + " (with index encoding a zero pad reads as "
        "action 0)",
    }


def check_run_dir(out: str | Path, config: TrialConfig) -> None:
    """Refuse a run directory that holds a run of another config; the same config may rerun.

    Raises:
        ConfigError: ``out/config.json`` records a different config (names the fields).
    """
    out = Path(out)
    config_path = out / "config.json"
    if not config_path.exists():
        return
    resolved = _resolved(config)
    existing = json.loads(config_path.read_text()).get("config")
    if existing != resolved:
        old = existing or {}
        changed = sorted(k for k in resolved if old.get(k) != resolved[k])
        raise ConfigError(
            f"--out {out} holds a run with a different config (differs in {changed}); "
            "choose another directory"
        )


def run_metadata(config: TrialConfig) -> dict[str, Any]:
    """A run's ``config.json``: resolved config, the Δ it runs with, delay semantics, provenance."""
    return {
        "config": _resolved(config),
        "effective_delay": config.effective_delay,
        "behavior": config.behavior,
        "delay_semantics": delay_semantics(config),
        "provenance": provenance(),
    }


def train_in_dir(config: TrialConfig, out: str | Path, *,
                 progress: Progress | None = None, seeds: Sequence[int] | None = None,
                 device: Any = None) -> list[list[EvalRecord]]:
    """Run one trial, or one block of seeds, into the run directory ``out`` (``adrl train``).

    Without ``seeds``: ``out`` is the run directory of ``config``. With ``seeds``: the block
    trains as one batched agent and ``out/seed<s>/`` is seed s's run directory. A run
    directory is checked (:func:`check_run_dir`), gets ``config.json``
    (:func:`run_metadata`), streams ``evals.csv`` (returns and every training diagnostic) and
    TensorBoard scalars (``tb/``, :mod:`adrl.tb`). The checkpoint after the final evaluation
    is the block's (``out/checkpoint/``: a block restores as a whole).

    Returns:
        Per seed, the evaluation records.
    """
    out = Path(out)
    block = tuple(seeds) if seeds is not None else (config.seed,)
    dirs = [out] if seeds is None else [out / f"seed{s}" for s in block]
    configs = [replace(config, seed=s) for s in block]
    # One checkpoint per directory: a single run and a block must not share one.
    if seeds is None and any(out.glob("seed*/config.json")):
        raise ConfigError(f"--out {out} holds a block of seeds (seed*/); choose another "
                          "directory or pass --seeds")
    if seeds is not None and (out / "config.json").exists():
        raise ConfigError(f"--out {out} holds a single-seed run; choose another directory "
                          "for a block of seeds")
    for d, cfg in zip(dirs, configs, strict=True):
        check_run_dir(d, cfg)
    from adrl.tb import TB_DIR, ScalarWriter

    sinks, boards = [], []
    for d, cfg in zip(dirs, configs, strict=True):
        d.mkdir(parents=True, exist_ok=True)
        where = str(trial_device(device, ALGOS[cfg.algo].tabular))
        meta = {**run_metadata(cfg), "block": list(block), "device": where}
        (d / "config.json").write_text(json.dumps(meta, indent=2) + "\n")
        sinks.append(CsvEvalSink(d / "evals.csv"))
        shutil.rmtree(d / TB_DIR, ignore_errors=True)  # a re-run writes the whole curve again
        boards.append(ScalarWriter(d / TB_DIR))
    checkpoint = out / "checkpoint"

    def on_eval(records: list[EvalRecord], trial: Trial) -> None:
        for sink, board, record in zip(sinks, boards, records, strict=True):
            sink(record)
            board.write(record.step, record.return_mean, record.return_std, record.metrics)
        if records[0].step == config.total_steps:
            trial.save(checkpoint)

    try:
        return run_trial(config, on_eval, progress=progress, seeds=block, device=device)
    finally:
        for sink, board in zip(sinks, boards, strict=True):
            sink.close()
            board.close()


def _resolved(config: TrialConfig) -> dict[str, Any]:
    """The config as ``config.json`` stores it (JSON round trip: tuples become lists)."""
    out: dict[str, Any] = json.loads(json.dumps(config.to_dict()))
    return out
