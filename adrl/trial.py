"""One trial: env loop, agent updates, evaluation, records streamed to a sink.

The CLI (``adrl train``) and the sweep's Ray Tune trainable both call :func:`run_trial`; only
the sink differs (``evals.csv`` vs ``ray.tune.report``).

Per step:  x_t (and x^τ_t) → agent.act → env.step → replay.add(raw s_t, a_t, r_t, flags)
           → agent.update(replay, step) → every ``eval_interval`` steps: evaluate → sink.

Seeding (reproducible and resumable): training episode i resets with a seed derived from
(seed, i); evaluation episode j always resets with a seed derived from (seed, "eval", j), so
every evaluation of a trial faces the same start states and noise (less noisy comparisons
between checkpoints). The agent draws from its own generator seeded by the trial seed.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from adrl.agents import Agent
from adrl.algos import ALGOS
from adrl.config import TrialConfig
from adrl.envs import ObservationDelay, env_spaces, make_env
from adrl.errors import ConfigError, DivergenceError
from adrl.provenance import provenance
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces

EVAL_COLUMNS = (
    "step", "return_mean", "return_std", "return_count", "wall_s", "env_steps_per_s",
)
_EVAL_SEED_TAG = 0xE7A1


@dataclass(frozen=True)
class EvalRecord:
    """One evaluation of a trial.

    Attributes:
        step: env steps of training done.
        return_mean: mean undiscounted return over the evaluation episodes.
        return_std: their standard deviation (population, ddof=0).
        return_count: number of evaluation episodes.
        wall_s: seconds since the trial started (including earlier runs when resumed).
        env_steps_per_s: training env steps per second since the previous evaluation.
        metrics: the agent's latest training metrics (losses, α, ε, ...).
        random_return_mean, random_return_std: the same evaluation under random delays
            (``eval_delay="random"``; NaN otherwise).
    """

    step: int
    return_mean: float
    return_std: float
    return_count: int
    wall_s: float
    env_steps_per_s: float
    metrics: dict[str, float] = field(default_factory=dict)
    random_return_mean: float = math.nan
    random_return_std: float = math.nan

    def row(self) -> dict[str, Any]:
        """The CSV row: EVAL_COLUMNS, plus the random-delay returns when evaluated."""
        d = asdict(self)
        out = {k: d[k] for k in EVAL_COLUMNS}
        if math.isfinite(self.random_return_mean):
            out.update(random_return_mean=self.random_return_mean,
                       random_return_std=self.random_return_std)
        return out


EvalSink = Callable[[EvalRecord, "Trial"], None]


def derived_seed(*parts: int) -> int:
    """A 32-bit seed derived from integers (independent streams for each tuple)."""
    return int(np.random.SeedSequence(list(parts)).generate_state(1)[0])


class Trial:
    """A trial in progress: env, evaluation env, agent, replay and counters.

    Args:
        config: the validated config.
    """

    def __init__(self, config: TrialConfig):
        self.config = config
        _set_torch_threads(config.torch_threads)
        spec = ALGOS[config.algo]
        self.spaces: EnvSpaces = env_spaces(config.env)
        self.delay = config.effective_delay
        self.aux_delay = config.aux_delay
        self.env: ObservationDelay = make_env(
            config.env, delay=self.delay, noise_p=config.noise,
            random_delay=config.train_delay == "random", **config.env_kwargs)
        self.eval_env: ObservationDelay = make_env(
            config.env, delay=self.delay, noise_p=config.noise, **config.env_kwargs
        )
        # Evaluation under random delays too (same start states and noise draws per episode).
        self.random_eval_env: ObservationDelay | None = make_env(
            config.env, delay=self.delay, noise_p=config.noise, random_delay=True,
            **config.env_kwargs) if config.eval_delay == "random" else None
        self.agent: Agent = spec.load().build(config, self.spaces)
        capacity = getattr(config.hparams, "buffer_size", 1024)
        # A buffer larger than the run (+ one end row per episode) would only reserve memory.
        capacity = max(2, min(capacity, 2 * config.total_steps + 2))
        self.replay = TrajectoryReplay(capacity, self.spaces, max_delay=self.delay)
        self.step = 0
        self.episode = 0
        self.records: list[EvalRecord] = []
        self._wall_before = 0.0  # wall seconds of earlier runs (resume)

    # ------------------------------------------------------------------ loop
    def run(self, on_eval: EvalSink | None = None, progress: Progress | None = None,
            stop_at: int | None = None) -> list[EvalRecord]:
        """Train until ``total_steps``; evaluate every ``eval_interval`` steps and at the end.

        Args:
            on_eval: sink of every evaluation.
            progress: optional progress display.
            stop_at: stop after this many env steps instead (a race segment ends at a rung;
                the trial is then saved and later restored, always at the same steps).

        Returns:
            All evaluation records of the trial (including those before a resume).
        """
        cfg = self.config
        env, agent, replay, aux = self.env, self.agent, self.replay, self.aux_delay
        t0 = time.perf_counter()
        last_eval_time, last_eval_step = t0, self.step
        replay.cut_episode()  # a fresh episode starts; no view may bridge into it
        x, info = env.reset(seed=derived_seed(cfg.seed, self.episode))
        state = info["state"]
        end = cfg.total_steps if stop_at is None else min(stop_at, cfg.total_steps)
        while self.step < end:
            x_aux = env.view(aux) if aux is not None else None
            action = agent.act(x, x_aux, explore=True)
            x, reward, terminated, truncated, info = env.step(action)
            next_state = info["state"]
            replay.add(state, action, float(reward), terminated, truncated, next_state)
            state = next_state
            self.step += 1
            agent.update(replay, self.step)
            if terminated or truncated:
                self.episode += 1
                x, info = env.reset(seed=derived_seed(cfg.seed, self.episode))
                state = info["state"]
            if self.step % cfg.eval_interval == 0 or self.step == cfg.total_steps:
                now = time.perf_counter()
                rate = (self.step - last_eval_step) / max(now - last_eval_time, 1e-9)
                record = self._evaluate(self._wall_before + now - t0, rate)
                self.records.append(record)
                if on_eval is not None:
                    on_eval(record, self)
                last_eval_time, last_eval_step = time.perf_counter(), self.step
            if progress is not None:
                progress.update(self.step, self.records[-1] if self.records else None)
        self._wall_before += time.perf_counter() - t0
        if progress is not None:
            progress.close()
        return self.records

    def _episodes(self, env: ObservationDelay) -> np.ndarray:
        """(eval_episodes,) undiscounted returns of π on ``env``, episode j seeded by (seed, j)."""
        cfg = self.config
        returns = np.empty(cfg.eval_episodes)
        for j in range(cfg.eval_episodes):
            x, _ = env.reset(seed=derived_seed(cfg.seed, _EVAL_SEED_TAG, j))
            total, done = 0.0, False
            while not done:
                action = self.agent.act(x, None, explore=False)
                x, reward, terminated, truncated, _ = env.step(action)
                total += float(reward)
                done = terminated or truncated
            returns[j] = total
        return returns

    def _side_episodes(self, env: ObservationDelay) -> np.ndarray:
        """:meth:`_episodes` that leaves the agent's random streams as they were.

        An agent may draw at evaluation (AD-QL breaks ties with its own generator; SAC with
        ``eval_sample``), so a second evaluation would shift the draws of everything after it.
        The random-delay evaluation is a side measurement: adding it must not change a single
        constant-delay or training value, so every numpy / torch generator the agent holds is
        put back afterwards.
        """
        import torch

        gens = {k: g for k, g in vars(self.agent).items()
                if isinstance(g, (np.random.Generator, torch.Generator))}
        saved: dict[str, Any] = {
            k: (g.bit_generator.state if isinstance(g, np.random.Generator) else g.get_state())
            for k, g in gens.items()}
        try:
            return self._episodes(env)
        finally:
            for k, g in gens.items():
                if isinstance(g, np.random.Generator):
                    g.bit_generator.state = saved[k]
                else:
                    g.set_state(saved[k])

    def _evaluate(self, wall_s: float, rate: float) -> EvalRecord:
        cfg = self.config
        returns = self._episodes(self.eval_env)
        rand = (self._side_episodes(self.random_eval_env) if self.random_eval_env is not None
                else np.zeros(0))
        metrics = {k: float(v) for k, v in self.agent.metrics().items()}
        bad = [k for k, v in metrics.items() if not math.isfinite(v)]
        if bad or not np.isfinite(returns).all() or not np.isfinite(rand).all():
            raise DivergenceError(
                f"{cfg.algo} diverged at step {self.step}: non-finite {bad or ['eval return']}"
            )
        return EvalRecord(
            step=self.step,
            return_mean=float(returns.mean()),
            return_std=float(returns.std()),
            return_count=cfg.eval_episodes,
            wall_s=wall_s,
            env_steps_per_s=rate,
            metrics=metrics,
            random_return_mean=float(rand.mean()) if rand.size else math.nan,
            random_return_std=float(rand.std()) if rand.size else math.nan,
        )

    # ------------------------------------------------------------------ checkpoints
    def save(self, directory: str | Path) -> Path:
        """Write a checkpoint atomically (a temp dir renamed into place).

        Holds the agent's and replay's state, counters and records. Resuming continues
        from the next episode: the episode in progress is cut (its rows stay in the replay).
        """
        import torch

        directory = Path(directory)
        tmp = directory.with_name(directory.name + f".tmp{os.getpid()}")
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir(parents=True)
        np.savez(tmp / "replay.npz", **self.replay.state_dict())
        torch.save(
            {
                "config": self.config.to_dict(),
                "agent": self.agent.state_dict(),
                "step": self.step,
                "episode": self.episode,
                "records": [asdict(r) for r in self.records],
                "wall_s": self._wall_before,
            },
            tmp / "trial.pt",
        )
        old = directory.with_name(directory.name + ".old")
        shutil.rmtree(old, ignore_errors=True)
        if directory.exists():
            directory.rename(old)
        tmp.rename(directory)
        shutil.rmtree(old, ignore_errors=True)
        return directory

    @classmethod
    def restore(cls, config: TrialConfig, directory: str | Path) -> Trial:
        """Rebuild a trial from :meth:`save`; refuses a checkpoint of another config."""
        import torch

        directory = Path(directory)
        blob = torch.load(directory / "trial.pt", weights_only=False)
        if blob["config"] != config.to_dict():
            raise ValueError(f"checkpoint {directory} belongs to a different config")
        trial = cls(config)
        with np.load(directory / "replay.npz") as arrays:
            trial.replay.load_state_dict(dict(arrays))
        trial.agent.load_state_dict(blob["agent"])
        trial.step = int(blob["step"])
        trial.episode = int(blob["episode"]) + 1  # the cut episode is not continued
        trial.records = [EvalRecord(**r) for r in blob["records"]]
        trial._wall_before = float(blob["wall_s"])
        return trial

    def close(self) -> None:
        self.env.close()
        self.eval_env.close()
        if self.random_eval_env is not None:
            self.random_eval_env.close()


def run_trial(config: TrialConfig, on_eval: EvalSink | None = None, *,
              resume_from: str | Path | None = None, progress: Progress | None = None,
              stop_at: int | None = None) -> list[EvalRecord]:
    """Run one trial to completion, streaming each evaluation to ``on_eval(record, trial)``.

    Args:
        config: validated config.
        on_eval: sink called after every evaluation (it may call ``trial.save(dir)``).
        resume_from: a checkpoint directory written by :meth:`Trial.save`, or None.
        progress: optional progress display.
        stop_at: train only up to this env step (see :meth:`Trial.run`).

    Returns:
        The trial's evaluation records.
    """
    if resume_from is not None and (Path(resume_from) / "trial.pt").exists():
        trial = Trial.restore(config, resume_from)
    else:
        trial = Trial(config)
    try:
        return trial.run(on_eval, progress, stop_at=stop_at)
    finally:
        trial.close()


def _set_torch_threads(n: int) -> None:
    """One intra-op thread per trial by default (see TrialConfig.torch_threads)."""
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)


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

    def __call__(self, record: EvalRecord, trial: Trial) -> None:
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
                f"{rate:.0f} steps/s ETA {_hms(eta)}{ret}")
        self.stream.write(("\r" + line) if self.tty else (line + "\n"))
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _hms(seconds: float) -> str:
    s = int(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


# -------------------------------------------------------------- run directory (``adrl train``)
DELAY_SEMANTICS = {
    "observation": "x_t = concat(s_{t-D}, a_{t-D}, ..., a_{t-1}), actions oldest first, "
    "discrete actions one-hot",
    "padding": "before D steps have passed the state slot holds s_0 and pre-episode action "
    "slots are zeros",
    "undelayed": "reward, terminated and truncated arrive undelayed",
    "action_noise": "with probability p the executed action is uniform; the intended one is "
    "stored",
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
        "delay_semantics": DELAY_SEMANTICS,
        "provenance": provenance(),
    }


def train_in_dir(config: TrialConfig, out: str | Path, *,
                 progress: Progress | None = None) -> list[EvalRecord]:
    """Run one trial into the run directory ``out`` (what ``adrl train`` writes).

    Checks ``out`` (:func:`check_run_dir`), writes ``config.json`` (:func:`run_metadata`),
    streams ``evals.csv`` (returns and every training diagnostic) and TensorBoard scalars
    (``tb/``, :mod:`adrl.tb`), and saves ``checkpoint/`` after the final evaluation.

    Returns:
        The trial's evaluation records.
    """
    out = Path(out)
    check_run_dir(out, config)
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps(run_metadata(config), indent=2) + "\n")
    sink = CsvEvalSink(out / "evals.csv")
    from adrl.tb import TB_DIR, ScalarWriter

    shutil.rmtree(out / TB_DIR, ignore_errors=True)  # a re-run writes the whole curve again
    board = ScalarWriter(out / TB_DIR)
    checkpoint = out / "checkpoint"

    def on_eval(record: EvalRecord, trial: Trial) -> None:
        sink(record, trial)
        board.write(record.step, record.return_mean, record.return_std, record.metrics)
        if record.step == config.total_steps:
            trial.save(checkpoint)

    try:
        return run_trial(config, on_eval, progress=progress)
    finally:
        sink.close()
        board.close()


def _resolved(config: TrialConfig) -> dict[str, Any]:
    """The config as ``config.json`` stores it (JSON round trip: tuples become lists)."""
    out: dict[str, Any] = json.loads(json.dumps(config.to_dict()))
    return out
