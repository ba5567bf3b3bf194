"""One trial: env loop, agent updates, evaluation, records streamed to a sink.

The CLI (``adrl train``: :func:`adrl.trial.run_dir.train_in_dir`, through
:func:`adrl.trial.run_trial`) and the sweep's Ray Tune trainable (:mod:`adrl.sweep.run.trainable`)
both run a :class:`Trial`; only the sink differs (``evals.csv`` vs ``ray.tune.report``).
Checkpoint files and the agent's random streams are :mod:`adrl.trial.checkpoint`'s.

Per step:  x_t (and x^τ_t) → agent.act → env.step → replay.add(raw s_t, a_t, r_t, flags)
           → agent.update(replay, step) → every ``eval_interval`` steps: evaluate → sink.

Seeding (reproducible and resumable): training episode i resets with a seed derived from
(seed, i); evaluation episode j always resets with a seed derived from (seed, "eval", j), so
every evaluation of a trial faces the same start states and noise (less noisy comparisons
between checkpoints). The agent draws from its own generator seeded by the trial seed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np

from adrl.agents import Agent
from adrl.agents.per_seed import PerSeed
from adrl.algos import ALGOS
from adrl.config import TrialConfig
from adrl.envs import EPISODE_CAP, ObservationDelay, env_spaces, make_env
from adrl.errors import ConfigError, DivergenceError
from adrl.replay import TrajectoryReplay
from adrl.spaces import EnvSpaces
from adrl.trial.checkpoint import load_blob, save_blob, streams_put_back, write_atomically
from adrl.work import is_eval_step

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


EvalSink = Callable[[list[EvalRecord], "Trial"], None]
"""Called after every evaluation with the block's K records (seed order) and the trial."""


class ProgressDisplay(Protocol):
    """What :meth:`Trial.run` asks of a progress display (``adrl train``'s is
    :class:`adrl.trial.run_dir.Progress`; the loop knows no terminal)."""

    def update(self, step: int, last: EvalRecord | None) -> None:
        """After every env step: the steps done and seed 0's latest evaluation, if any."""

    def close(self) -> None:
        """Once, when :meth:`Trial.run` returns."""


def derived_seed(*parts: int) -> int:
    """A 32-bit seed derived from integers (independent streams for each tuple)."""
    return int(np.random.SeedSequence(list(parts)).generate_state(1)[0])


def build_agent(config: TrialConfig, spaces: EnvSpaces, seeds: Sequence[int],
                device: Any = None) -> Agent:
    """The block agent of an algorithm for ``seeds``.

    A batched algorithm (``AlgoSpec.batched``: the torch agents and the random agent) builds
    one agent for the whole block; the others (the tabular learners) get one agent per seed,
    side by side (:class:`~adrl.agents.per_seed.PerSeed`).
    """
    spec = ALGOS[config.algo]
    module = spec.load()
    if spec.batched:
        return cast(Agent, module.build(config, spaces, seeds, device))
    return PerSeed([module.build(replace(config, seed=s), spaces) for s in seeds])


class Trial:
    """A block of K seeds of one config in progress: K envs stepped in lockstep, K
    evaluation envs, one block agent (seed-stacked networks), one replay with a seed axis.

    Each seed is exactly the trial of ``replace(config, seed=s)`` as far as its envs go:
    seed s's training episode i resets with (s, i) and its evaluation episode j with
    (s, "eval", j), whatever block it runs in. A seed's initial weights and random streams are
    its own too; what the block shares is documented per agent (AD agents' coin).

    Args:
        config: the validated config (its ``seed`` is ignored when ``seeds`` is given).
        seeds: the block's seeds (default: ``config.seed`` alone).
        device: where the agent's networks live (a torch device or its name; default CPU).
    """

    def __init__(self, config: TrialConfig, seeds: Sequence[int] | None = None,
                 device: Any = None):
        self.seeds: tuple[int, ...] = tuple(seeds) if seeds is not None else (config.seed,)
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"seeds={list(self.seeds)} must be distinct and non-empty")
        self.configs = [replace(config, seed=s) for s in self.seeds]
        self.config = self.configs[0]
        if not ALGOS[config.algo].tabular:  # the tabular learners never touch torch: its
            _set_torch_threads(config.torch_threads)  # import alone is ~1/4 of a toy seed
        self.spaces: EnvSpaces = env_spaces(config.env, config.action_encoding,
                                              config.env_kwargs)
        self.delay = config.effective_delay
        self.aux_delay = config.aux_delay
        k = len(self.seeds)

        def envs(**kw: Any) -> list[ObservationDelay]:
            return [make_env(config.env, delay=self.delay, noise_p=config.noise, **kw,
                             action_encoding=config.action_encoding, **config.env_kwargs)
                    for _ in range(k)]

        self.envs = envs(random_delay=config.train_delay == "random")
        self.eval_envs = envs()
        # Evaluation under random delays too (same start states and noise draws per episode).
        self.random_eval_envs = envs(random_delay=True) if config.eval_delay == "random" else None
        self.device = trial_device(device, ALGOS[config.algo].tabular)
        self.agent: Agent = build_agent(config, self.spaces, self.seeds, self.device)
        capacity = getattr(config.hparams, "buffer_size", 1024)
        # A buffer larger than the run (+ one end row per episode) would only reserve memory;
        # it still holds Δ+1 rows, what a delayed step reads back (a 1-step run at Δ = 8).
        capacity = max(2, self.delay + 1, min(capacity, 2 * config.total_steps + 2))
        self.replay = TrajectoryReplay(capacity, self.spaces, max_delay=self.delay,
                                       n_seeds=k)
        self.step = 0
        self.episodes = [0] * k
        self.eval_acts = 0  # the last evaluation's act calls (the plan's probe reads it)
        self.records: list[list[EvalRecord]] = [[] for _ in range(k)]
        self._wall_before = 0.0  # wall seconds of earlier runs (resume)

    # ------------------------------------------------------------------ loop
    def run(self, on_eval: EvalSink | None = None, progress: ProgressDisplay | None = None,
            stop_at: int | None = None) -> list[list[EvalRecord]]:
        """Train until ``total_steps``; evaluate every ``eval_interval`` steps and at the end.

        Args:
            on_eval: sink of every evaluation (the K records).
            progress: optional progress display.
            stop_at: stop after this many env steps instead (a race segment ends at a rung;
                the trial is then saved and later restored, always at the same steps).

        Returns:
            Per seed, all its evaluation records (including those before a resume).
        """
        cfg = self.config
        t0 = time.perf_counter()
        last_eval_time, last_eval_step = t0, self.step
        self.replay.cut_episode()  # fresh episodes start; no view may bridge into them
        train_step = self._stepper()
        end = cfg.total_steps if stop_at is None else min(stop_at, cfg.total_steps)
        while self.step < end:
            train_step(self.step + 1)
            self.step += 1
            if is_eval_step(self.step, cfg.eval_interval, cfg.total_steps):
                now = time.perf_counter()
                rate = (self.step - last_eval_step) / max(now - last_eval_time, 1e-9)
                block = self._evaluate(self._wall_before + now - t0, rate)
                for mine, record in zip(self.records, block, strict=True):
                    mine.append(record)
                if self.step < cfg.total_steps:
                    # The cut grid (the trial layer's): every evaluation step ends each seed's
                    # episode, run on or stopped there, so a run cut and restored at any
                    # evaluation step (a race's rung) continues exactly as an uncut one.
                    self._cut_episodes()
                    if self.step < end:
                        train_step = self._stepper()
                if on_eval is not None:
                    on_eval(block, self)
                last_eval_time, last_eval_step = time.perf_counter(), self.step
            if progress is not None:
                progress.update(self.step, self.records[0][-1] if self.records[0] else None)
        self._wall_before += time.perf_counter() - t0
        if progress is not None:
            progress.close()
        return self.records

    def _stepper(self) -> Callable[[int], None]:
        """The step function of the next episodes (each seed's reset with its next seed).
        Per-seed learners (the tabular ones) step each seed on its own: stacking buys them
        nothing and its array plumbing cost a lone toy seed 1.7x its time (issue 23)."""
        return (self._per_seed_stepper() if isinstance(self.agent, PerSeed)
                else self._stacked_stepper())

    def _cut_episodes(self) -> None:
        """End every seed's episode in progress (its rows stay in the replay; no view bridges
        past them); each seed's next episode resets with its next episode seed. A seed whose
        episode ended at this very step has none in progress: it goes on with the episode it
        had just reset to (an evaluation grid on the episodes' ends changes nothing)."""
        started = self.replay.in_episode
        self.episodes = [e + int(s) for e, s in zip(self.episodes, started, strict=True)]
        self.replay.cut_episode()
        if isinstance(self.agent, PerSeed):  # online learners hold the step in progress
            self.agent.cut_episodes()

    def _stacked_stepper(self) -> Callable[[int], None]:
        """One env step of every seed in lockstep, as (K, ·) arrays (the batched agents).

        Returns:
            ``step(n)``: acts, steps the K envs, stores the K rows, updates the agent as of
            env step ``n``, and starts the next episode of every seed whose episode ended.
        """
        envs, agent, replay, aux = self.envs, self.agent, self.replay, self.aux_delay
        k = len(self.seeds)
        # The block's current x_t, s_t and s_{t+1}, one row per seed, written in place.
        xs = np.empty((k, self.spaces.obs_dim(self.delay)), np.float32)
        states = np.empty((k, self.spaces.state_dim), np.float32)
        next_states = np.empty_like(states)
        for i, env in enumerate(envs):
            xs[i], info = env.reset(seed=derived_seed(self.seeds[i], self.episodes[i]))
            states[i] = info["state"]
        aux_width = None if aux is None else envs[0].view_space(aux).shape[0]
        true_state = ALGOS[self.config.algo].true_state
        rewards = np.zeros(k, np.float32)
        terms, truncs = np.zeros(k, bool), np.zeros(k, bool)
        rows = [states, next_states]  # swapped each step: s_{t+1} becomes the next s_t

        def step(n: int) -> None:
            states, next_states = rows
            x_aux: np.ndarray | None = None
            if true_state:  # an imitation method's expert acts on s_t (AlgoSpec.true_state)
                x_aux = states
            elif aux is not None and aux_width is not None:
                x_aux = _aux_views(envs, aux, aux_width)
            actions = agent.act(xs, x_aux, explore=True)
            for i, env in enumerate(envs):
                xs[i], rewards[i], terms[i], truncs[i], info = env.step(actions[i])
                next_states[i] = info["state"]
            replay.add(states, actions, rewards, terms, truncs, next_states)
            rows.reverse()
            agent.update(replay, n)
            ended = terms | truncs
            for i in (np.flatnonzero(ended).tolist() if ended.any() else ()):
                self.episodes[i] += 1
                xs[i], info = envs[i].reset(seed=derived_seed(self.seeds[i], self.episodes[i]))
                next_states[i] = info["state"]  # the next step's s_t (rows were swapped)

        return step

    def _per_seed_stepper(self) -> Callable[[int], None]:
        """One env step of every seed, seed after seed, with unbatched values (per-seed
        learners: :class:`~adrl.agents.per_seed.PerSeed`). Each seed's learner, env and ring
        are its own, so this stores and draws exactly what :meth:`_stacked_stepper` does.

        Returns:
            ``step(n)`` (as :meth:`_stacked_stepper`'s).
        """
        envs, aux = self.envs, self.aux_delay
        learners = cast(PerSeed, self.agent).agents
        rings = [self.replay.seed(i) for i in range(len(self.seeds))]
        true_state = ALGOS[self.config.algo].true_state
        xs, states = [], []
        for i, env in enumerate(envs):
            x, info = env.reset(seed=derived_seed(self.seeds[i], self.episodes[i]))
            xs.append(np.asarray(x, np.float32))
            states.append(np.asarray(info["state"], np.float32))

        def step(n: int) -> None:
            for i, env in enumerate(envs):
                x_aux = (states[i] if true_state
                         else env.view(aux) if aux is not None else None)
                action = learners[i].act(xs[i], x_aux, explore=True)
                x, reward, terminated, truncated, info = env.step(action)
                next_state = np.asarray(info["state"], np.float32)
                rings[i].add_one(states[i], action, float(reward), terminated, truncated,
                                 next_state)
                learners[i].update(rings[i], n)
                if terminated or truncated:
                    self.episodes[i] += 1
                    x, info = env.reset(seed=derived_seed(self.seeds[i], self.episodes[i]))
                    next_state = np.asarray(info["state"], np.float32)
                xs[i], states[i] = np.asarray(x, np.float32), next_state

        return step

    def _episodes(self, envs: list[ObservationDelay], episodes: int | None = None
                  ) -> np.ndarray:
        """(K, eval_episodes) undiscounted returns of π (``episodes`` of them when given; the
        block's ``act`` calls are counted in ``eval_acts``); seed s's episode j is seeded by
        (s, "eval", j). The seeds' episodes run side by side; a seed whose episode ended
        waits, marked inactive in ``act``'s ``active`` mask (its last observation is still
        passed, its action unused). An agent may draw at evaluation (the random agent, AD-QL's
        ties, SAC's ``eval_sample``); an inactive seed draws nothing (the agent protocol,
        :mod:`adrl.agents`), so every seed draws exactly what it would draw alone. An episode
        ends at :data:`adrl.envs.EPISODE_CAP` steps at the latest (an env with no time limit
        whose random episodes end is let through by the checks, a learnt policy may not end)."""
        k = len(self.seeds)
        n = self.config.eval_episodes if episodes is None else episodes
        returns = np.zeros((k, n))
        self.eval_acts = 0
        for j in range(n):
            xs = [env.reset(seed=derived_seed(s, _EVAL_SEED_TAG, j))[0]
                  for s, env in zip(self.seeds, envs, strict=True)]
            running = np.ones(k, bool)
            for t in range(EPISODE_CAP):  # an episode of an env that never ends is cut there
                actions = self.agent.act(np.stack(xs), None, explore=False,
                                         active=running.copy())
                self.eval_acts += 1
                for i in np.flatnonzero(running):
                    xs[i], reward, terminated, truncated, _ = envs[i].step(actions[i])
                    returns[i, j] += float(reward)
                    running[i] = not (terminated or truncated or t + 1 == EPISODE_CAP)
                if not running.any():
                    break
        return returns

    def time_evaluation(self, episodes: int) -> tuple[float, int]:
        """Process CPU seconds and ``act`` calls of ``episodes`` evaluation episodes of the
        block as it is now, its random streams put back (the plan's probe,
        :mod:`adrl.sweep.cost.probe`, which counts CPU time: see there)."""
        t0 = time.process_time()
        self._side_episodes(self.eval_envs, episodes)
        return time.process_time() - t0, self.eval_acts

    def _side_episodes(self, envs: list[ObservationDelay], episodes: int | None = None
                       ) -> np.ndarray:
        """:meth:`_episodes` that leaves the agent's random streams as they were.

        An agent may draw at evaluation (AD-QL breaks ties with its own generator; SAC with
        ``eval_sample``), so a second evaluation would shift the draws of everything after it.
        The random-delay evaluation is a side measurement: adding it must not change a single
        constant-delay or training value, so every numpy / torch generator the agent holds is
        put back afterwards.
        """
        with streams_put_back(self.agent):
            return self._episodes(envs, episodes)

    def _evaluate(self, wall_s: float, rate: float) -> list[EvalRecord]:
        cfg = self.config
        returns = self._episodes(self.eval_envs)
        rand = (self._side_episodes(self.random_eval_envs) if self.random_eval_envs is not None
                else None)
        metrics = self.agent.metrics()
        out = []
        for i, seed in enumerate(self.seeds):
            m = {name: float(v) for name, v in metrics[i].items()}
            bad = [name for name, v in m.items() if not math.isfinite(v)]
            r = rand[i] if rand is not None else np.zeros(0)
            if bad or not np.isfinite(returns[i]).all() or not np.isfinite(r).all():
                raise DivergenceError(
                    f"{cfg.algo} seed {seed} diverged at step {self.step}: non-finite "
                    f"{bad or ['eval return']}"
                )
            out.append(EvalRecord(
                step=self.step,
                return_mean=float(returns[i].mean()),
                return_std=float(returns[i].std()),
                return_count=cfg.eval_episodes,
                wall_s=wall_s,
                env_steps_per_s=rate,
                metrics=m,
                random_return_mean=float(r.mean()) if r.size else math.nan,
                random_return_std=float(r.std()) if r.size else math.nan,
            ))
        return out

    # ------------------------------------------------------------------ checkpoints
    def save(self, directory: str | Path) -> Path:
        """Write a checkpoint of the whole block atomically (a temp dir renamed into place).

        Holds the agent's and replay's state, counters and records. The resume contract,
        the same for every agent (checked for each by ``tests/resume_contract.py``):
        :meth:`restore` gives this state back exactly, the episodes in progress are cut
        (their rows stay in the replay; each seed continues from its next episode's seeded
        reset), so every restore of one checkpoint continues to the same records. At an
        evaluation step the episodes were already cut (the cut grid, :meth:`run`), so a run
        saved and restored there is the uninterrupted run, value for value: a trial's values
        do not depend on where it was cut. Elsewhere (an ``adrl train`` stopped mid-interval)
        the cut is the restore's, and the run after it is not the uninterrupted one.
        """
        def write(tmp: Path) -> None:
            np.savez(tmp / "replay.npz", **self.replay.state_dict())
            save_blob(tmp / "trial.pt", {
                "configs": [c.to_dict() for c in self.configs],
                "agent": self.agent.state_dict(),
                "step": self.step,
                "episodes": list(self.episodes),
                "at_cut": self._at_cut(),
                "records": [[asdict(r) for r in mine] for mine in self.records],
                "wall_s": self._wall_before,
            }, ALGOS[self.config.algo].tabular)

        return write_atomically(Path(directory), write)

    @classmethod
    def restore(cls, config: TrialConfig, directory: str | Path,
                seeds: Sequence[int] | None = None, device: Any = None) -> Trial:
        """Rebuild a block from :meth:`save`; refuses a checkpoint of another config or
        another block of seeds (a block restores as a whole)."""
        directory = Path(directory)
        trial = cls(config, seeds, device)
        blob = load_blob(directory / "trial.pt", trial.device, ALGOS[config.algo].tabular)
        if blob.get("configs") != [c.to_dict() for c in trial.configs]:
            raise ValueError(f"checkpoint {directory} belongs to a different config or block")
        with np.load(directory / "replay.npz") as arrays:
            trial.replay.load_state_dict(dict(arrays))
        trial.agent.load_state_dict(blob["agent"])
        trial.step = int(blob["step"])
        # Episodes in progress at the save are cut (not continued); at a grid cut they were.
        cut = 0 if blob.get("at_cut") else 1
        trial.episodes = [int(e) + cut for e in blob["episodes"]]
        trial.records = [[EvalRecord(**r) for r in mine] for mine in blob["records"]]
        trial._wall_before = float(blob["wall_s"])
        return trial

    def _at_cut(self) -> bool:
        """Whether the episodes were just cut by the grid (an evaluation step before the end)."""
        cfg = self.config
        return 0 < self.step < cfg.total_steps and is_eval_step(self.step, cfg.eval_interval,
                                                               cfg.total_steps)

    def close(self) -> None:
        for env in [*self.envs, *self.eval_envs, *(self.random_eval_envs or [])]:
            env.close()


def _aux_views(envs: list[ObservationDelay], aux: int, width: int) -> np.ndarray:
    """(K, S + Δτ·A) x^τ_t of every seed; a row is NaN where s_{t−Δτ} has not arrived yet
    (random delays), which the AD agents read as "act on x_t alone" for that seed."""
    out = np.empty((len(envs), width), np.float32)
    for i, env in enumerate(envs):
        view = env.view(aux)
        out[i] = np.nan if view is None else view
    return out


def trial_device(device: Any, tabular: bool = False) -> Any:
    """The torch device a trial's agent runs on; a tabular learner (numpy only) runs on
    "cpu" without torch being imported at all."""
    if tabular:
        return "cpu"
    import torch

    from adrl.agents.nets import resolve_device

    if device is None:
        return torch.device("cpu")
    return device if isinstance(device, torch.device) else resolve_device(str(device))


def _set_torch_threads(n: int) -> None:
    """One intra-op thread per trial by default (see TrialConfig.torch_threads)."""
    import torch

    if torch.get_num_threads() != n:
        torch.set_num_threads(n)
