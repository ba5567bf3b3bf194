"""AD-DQN loop speed on Acrobot Δ=10 (Δτ=0) against its floor, measured in the same run.

Floor: the isolated costs of what a training step cannot avoid — one env step, one action
(the paper's behaviour rule: two Q forward passes) and 1/train_freq of an update (sample a
batch, TD target, Adam step) — timed one by one on the agent and replay the loop just left.
Loop: env steps/s of ``Trial.run`` in steady state (after learning starts, ε at its floor,
evaluation time excluded). Targets: loop ≥ 80% of the floor, and a 500k-step trial (paper
default) projected under 5 minutes on one core. The machine's load (``os.getloadavg``) is
printed beside the figures: other processes on the CPU slow both sides alike, the ratio less.

Run: ``python benchmarks/run.py dqn``.
"""

from __future__ import annotations

import os
import statistics
import time

import numpy as np
import torch

from adrl.config import TrialConfig
from adrl.envs import make_env
from adrl.trial import Trial

WARM = 2_000  # learning_starts and ε decay: the measured interval is steady state
STEPS = 6_000  # measured loop steps per repetition
REPS = 3
PAPER_STEPS = 500_000


class Clock:
    """Wall and CPU (this process) seconds; CPU time is what counts on a shared machine."""

    def __init__(self, cpu: bool):
        self.now = time.process_time if cpu else time.perf_counter


def _per_call(fn: object, n: int, clock: Clock) -> float:
    """Seconds per call of ``fn()`` (n calls, after a short warm-up)."""
    assert callable(fn)
    for _ in range(min(50, n)):
        fn()
    t0 = clock.now()
    for _ in range(n):
        fn()
    return (clock.now() - t0) / n


def _env_step_cost(n: int, clock: Clock) -> float:
    env = make_env("Acrobot-v1", delay=10)
    rng = np.random.default_rng(0)
    env.reset(seed=0)
    t0 = clock.now()
    for i in range(n):
        _, _, term, trunc, _ = env.step(int(rng.integers(3)))
        if term or trunc:
            env.reset(seed=i)
    return (clock.now() - t0) / n


class LoopTimer:
    """A ``progress`` hook for ``Trial.run``: times steps WARM+1 .. WARM+STEPS-1 (called after
    each step's evaluation, so neither the evaluation at WARM nor the final one is inside)."""

    def __init__(self, clock: Clock):
        self.clock = clock
        self.t0 = self.t1 = 0.0

    def update(self, step: int, last: object) -> None:
        if step == WARM:
            self.t0 = self.clock.now()
        elif step == WARM + STEPS - 1:
            self.t1 = self.clock.now()

    def close(self) -> None:
        pass

    @property
    def rate(self) -> float:
        return (STEPS - 1) / (self.t1 - self.t0)


def one_rep(seed: int, clock: Clock) -> dict[str, float]:
    cfg = TrialConfig(algo="ad-dqn", env="Acrobot-v1", delay=10, aux_delay=0, seed=seed,
                      total_steps=WARM + STEPS, eval_interval=WARM, eval_episodes=1,
                      hparams={"learning_starts": WARM, "eps_decay_steps": WARM})
    trial = Trial(cfg)
    timer = LoopTimer(clock)
    trial.run(progress=timer)  # type: ignore[arg-type]
    loop_rate = timer.rate
    agent, replay, env = trial.agent, trial.replay, trial.envs[0]
    hp = cfg.hparams
    x, _ = env.reset(seed=1)
    x, x_aux = x[None], env.view(0)[None]  # a block of one seed
    t_act = _per_call(lambda: agent.act(x, x_aux, explore=True), 3000, clock)
    step = WARM + STEPS  # a train step (multiple of train_freq); not a target-copy step
    step += hp.train_freq if step % hp.target_update_freq == 0 else 0
    t_update = _per_call(lambda: agent.update(replay, step), 400, clock)
    t_env = _env_step_cost(3000, clock)
    trial.close()
    floor = 1.0 / (t_env + t_act + t_update / hp.train_freq)
    return {"loop": loop_rate, "floor": floor, "env_us": t_env * 1e6, "act_us": t_act * 1e6,
            "update_us": t_update * 1e6, "train_freq": hp.train_freq}


def report(reps: list[dict[str, float]], what: str) -> tuple[float, float]:
    """Print one table; returns (median loop/floor, projected 500k-step seconds)."""
    med = {k: statistics.median(r[k] for r in reps) for k in reps[0]}
    ratio = statistics.median(r["loop"] / r["floor"] for r in reps)
    projected = PAPER_STEPS / med["loop"]
    print(f"-- {what}: isolated costs (median of {len(reps)}): env step {med['env_us']:.0f} µs, "
          f"action {med['act_us']:.0f} µs, update {med['update_us']:.0f} µs "
          f"(every {med['train_freq']:.0f} steps)")
    print(f"{'':24}{'floor':>10}{'loop':>10}{'loop/floor':>12}")
    for i, r in enumerate(reps):
        print(f"{f'rep {i} (steps/s)':24}{r['floor']:10.0f}{r['loop']:10.0f}"
              f"{r['loop'] / r['floor']:12.1%}")
    print(f"{'median':24}{med['floor']:10.0f}{med['loop']:10.0f}{ratio:12.1%}   target ≥ 80%")
    print(f"projected 500k-step trial: {projected:.0f} s (target < 300 s)")
    return ratio, projected


def main() -> bool:
    """Targets are judged on CPU time (one core's worth of work), wall time shown beside."""
    torch.set_num_threads(1)
    load_before = os.getloadavg()[0]
    cpu = [one_rep(seed, Clock(cpu=True)) for seed in range(REPS)]
    wall = [one_rep(seed, Clock(cpu=False)) for seed in range(REPS)]
    load_after = os.getloadavg()[0]
    print(f"load average (1 min) before/after: {load_before:.2f} / {load_after:.2f} "
          f"on {os.cpu_count()} cores")
    ratio, projected = report(cpu, "CPU time of this process")
    report(wall, "wall clock")
    return ratio >= 0.8 and projected < 300.0


if __name__ == "__main__":
    main()
