"""Batched trials: a block of K seeds trained as one seed-stacked agent, against single seeds.

Measured in one run on one core (CPU time of the measuring process; wall time beside), steady
state (after ``learning_starts``, evaluation excluded). "Aggregate" is env steps summed over
the block's seeds per CPU second; the ratio is a block's aggregate over a single seed's rate,
i.e. how much cheaper a seed gets by running in the block.

Targets:
  * DQN family (AD-DQN, Acrobot-v1, Δ=10, Δτ=0): 3-seed block ≥ 2×, 10-seed block ≥ 3×.
  * SAC family (AD-SAC, HalfCheetah-v4, Δ=25, Δτ=0): 3-seed block ≥ 1.1×.
  * A single AD-SAC seed (HalfCheetah-v4, Δ=25) ≥ 1.25× the code at ``BASELINE`` (main
    before batching), which is checked out into a temporary git worktree and run in a
    subprocess alternately with this code (same script, same subprocess set-up).
  * Peak RSS of a 10-seed AD-SAC Ant-v4 Δ=50 block with full 1M-row replays < 5 GB (a
    subprocess commits every replay page, then trains).
Also printed: the per-step cost breakdown of a single AD-SAC seed (env, act, sample, critic,
actor), so the next bottleneck is visible.

Run: ``python benchmarks/run.py batched`` (``BENCH_QUICK=1``: fewer steps, same targets).
On a GPU box: ``python benchmarks/bench_batched.py --device cuda [--seeds 10]`` (issue 23
item 6: a 10-seed AD-SAC Ant-v4 Δ=50 block's env steps/s per seed against one CPU core, and
the peak GPU memory).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from adrl.config import TrialConfig
from adrl.trial import Trial

QUICK = bool(os.environ.get("BENCH_QUICK"))
REPS = 2 if QUICK else 3
BASELINE = "f2551bb"  # main before batched trials (issue 11's reference)
ROOT = Path(__file__).resolve().parents[1]


class Timer:
    """A ``progress`` hook for ``Trial.run``: CPU and wall time of steps (start, stop]."""

    def __init__(self, start: int, stop: int):
        self.start, self.stop = start, stop
        self.cpu0 = self.cpu1 = self.wall0 = self.wall1 = 0.0

    def update(self, step: int, last: object) -> None:
        if step == self.start:
            self.cpu0, self.wall0 = time.process_time(), time.perf_counter()
        elif step == self.stop:
            self.cpu1, self.wall1 = time.process_time(), time.perf_counter()

    def close(self) -> None:
        pass


def block_rate(algo: str, env: str, delay: int, seeds: tuple[int, ...], warm: int,
               steps: int, hparams: dict[str, object], device: str = "cpu"
               ) -> tuple[float, float]:
    """(aggregate env steps per CPU second, per wall second) of a block in steady state."""
    from adrl.algos import ALGOS

    total = warm + steps + 1
    aux = 0 if ALGOS[algo].uses_aux_delay else None
    cfg = TrialConfig(algo=algo, env=env, delay=delay, aux_delay=aux, seed=seeds[0],
                      total_steps=total, eval_interval=total, eval_episodes=1,
                      behavior="paper",  # the rule the recorded figures ran (issue 24)
                      hparams={"learning_starts": warm, **hparams})
    trial = Trial(cfg, seeds, device)
    timer = Timer(warm, warm + steps)
    try:
        trial.run(progress=timer)  # type: ignore[arg-type]
    finally:
        trial.close()
    k = len(seeds)
    return k * steps / (timer.cpu1 - timer.cpu0), k * steps / (timer.wall1 - timer.wall0)


def compare_blocks(name: str, algo: str, env: str, delay: int, sizes: tuple[int, ...],
                   warm: int, steps: int, hparams: dict[str, object]) -> dict[int, float]:
    """Median aggregate rate per block size (sizes interleaved per repetition); prints."""
    cpu: dict[int, list[float]] = {k: [] for k in sizes}
    wall: dict[int, list[float]] = {k: [] for k in sizes}
    for rep in range(REPS):
        for k in sizes:
            c, w = block_rate(algo, env, delay, tuple(range(rep * 10, rep * 10 + k)), warm,
                              steps, hparams)
            cpu[k].append(c)
            wall[k].append(w)
    med = {k: statistics.median(v) for k, v in cpu.items()}
    print(f"-- {name}: aggregate env steps/s (median of {REPS}, CPU time; wall beside)")
    for k in sizes:
        print(f"   K={k:<3} {med[k]:8.0f} /CPU s  {statistics.median(wall[k]):8.0f} /wall s"
              f"   {med[k] / med[sizes[0]]:5.2f}× a single seed   reps "
              + ", ".join(f"{v:.0f}" for v in cpu[k]))
    return med


# ----------------------------------------------------------------------------- vs the baseline
_SCRIPT = """
import json, sys, time
import torch
torch.set_num_threads(1)
from adrl.config import TrialConfig
from adrl.trial import Trial
warm, steps = {warm}, {steps}
total = warm + steps + 1
cfg = TrialConfig(algo="ad-sac",
                  behavior="paper", env="HalfCheetah-v4", delay=25, aux_delay=0, seed=0,
                  total_steps=total, eval_interval=total, eval_episodes=1,
                  hparams={{"learning_starts": warm}})
trial = Trial(cfg)
marks = {{}}
class T:
    def update(self, step, last):
        if step in (warm, warm + steps):
            marks[step] = (time.process_time(), time.perf_counter())
    def close(self):
        pass
trial.run(progress=T())
(c0, w0), (c1, w1) = marks[warm], marks[warm + steps]
print(json.dumps({{"cpu": steps / (c1 - c0), "wall": steps / (w1 - w0)}}))
"""


def _run_script(pythonpath: Path, warm: int, steps: int) -> dict[str, float]:
    env = {**os.environ, "PYTHONPATH": str(pythonpath), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _SCRIPT.format(warm=warm, steps=steps)],
                         env=env, capture_output=True, text=True, check=True, cwd=pythonpath)
    return json.loads(out.stdout.strip().splitlines()[-1])


def versus_baseline(warm: int, steps: int) -> float | None:
    """This code's single-seed AD-SAC rate over BASELINE's (median of alternating runs)."""
    with tempfile.TemporaryDirectory(prefix="adrl-baseline-") as tmp:
        tree = Path(tmp) / "tree"
        made = subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach",
                               str(tree), BASELINE], capture_output=True, text=True)
        if made.returncode != 0:
            print(f"-- baseline {BASELINE} unavailable ({made.stderr.strip()}); skipped")
            return None
        try:
            ours, theirs = [], []
            for _ in range(REPS):
                theirs.append(_run_script(tree, warm, steps)["cpu"])
                ours.append(_run_script(ROOT, warm, steps)["cpu"])
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)],
                           capture_output=True)
    ratio = statistics.median(ours) / statistics.median(theirs)
    print(f"-- single AD-SAC seed, HalfCheetah-v4 Δ=25, learning phase (CPU time, alternating "
          f"subprocesses): {BASELINE} " + ", ".join(f"{v:.1f}" for v in theirs)
          + " steps/s; now " + ", ".join(f"{v:.1f}" for v in ours)
          + f" steps/s → {ratio:.2f}× (target ≥ 1.25×)")
    return ratio


# ----------------------------------------------------------------------------- breakdown
def sac_breakdown(warm: int, steps: int) -> dict[str, float]:
    """CPU µs per env step of a single AD-SAC seed (HalfCheetah-v4, Δ=25) by part: env step,
    act, replay sample, critic (target, loss, backward, Adam), actor (policy and temperature
    steps, Polyak update). Timed by wrapping the trial's env, agent and replay methods and the
    agent module's ``adam_step`` (which marks the end of the critic step)."""
    from collections import Counter

    from adrl.agents import ad_sac

    total = warm + steps + 1
    cfg = TrialConfig(algo="ad-sac",
                      behavior="paper", env="HalfCheetah-v4", delay=25, aux_delay=0, seed=0,
                      total_steps=total, eval_interval=total, eval_episodes=1,
                      hparams={"learning_starts": warm})
    trial = Trial(cfg)
    trial.run(stop_at=warm)
    clock, acc = time.process_time, Counter[str]()
    agent, replay, env = trial.agent, trial.replay, trial.envs[0]
    marks: dict[str, float] = {}

    def timed(obj: object, name: str, key: str) -> None:
        inner = getattr(obj, name)

        def call(*args: object, **kwargs: object) -> object:
            t0 = clock()
            out = inner(*args, **kwargs)
            acc[key] += clock() - t0
            return out

        setattr(obj, name, call)

    timed(env, "step", "env")
    timed(agent, "act", "act")
    timed(replay, "sample", "sample")
    real_adam, real_update = ad_sac.adam_step, agent.update

    def adam(optimizer: object, loss: object) -> None:
        real_adam(optimizer, loss)  # type: ignore[arg-type]
        if optimizer is getattr(agent, "critic_opt", None):
            marks["critic_done"] = clock()

    def update(replay_: object, step: int) -> None:
        sample0, t0 = acc["sample"], clock()
        marks.pop("critic_done", None)
        real_update(replay_, step)  # type: ignore[arg-type]
        t1 = clock()
        done = marks.get("critic_done", t1)
        acc["critic"] += done - t0 - (acc["sample"] - sample0)
        acc["actor"] += t1 - done

    ad_sac.adam_step = adam  # type: ignore[assignment]
    agent.update = update  # type: ignore[method-assign]
    try:
        t0 = clock()
        trial.run(stop_at=warm + steps)
        whole = clock() - t0
    finally:
        ad_sac.adam_step = real_adam
        trial.close()
    parts = {k: acc[k] / steps * 1e6 for k in ("env", "act", "sample", "critic", "actor")}
    parts["loop"] = whole / steps * 1e6 - sum(parts.values())
    print("-- single AD-SAC seed, HalfCheetah-v4 Δ=25: CPU µs per env step — "
          + ", ".join(f"{k} {v:.0f}" for k, v in parts.items())
          + f" (total {whole / steps * 1e6:.0f})")
    return parts


# ----------------------------------------------------------------------------- memory
_RSS_SCRIPT = """
import resource, torch
torch.set_num_threads(1)
from adrl.config import TrialConfig
from adrl.trial import Trial
cfg = TrialConfig(algo="ad-sac", behavior="paper", env="Ant-v4", delay=50, aux_delay=0, seed=0,
                  total_steps=1_000_000, eval_interval=1_000_000, eval_episodes=1,
                  hparams={"learning_starts": 300})
trial = Trial(cfg, tuple(range(10)))
replay = trial.replay
for name in ("states", "actions", "rewards", "terminated", "truncated", "is_end", "ep_step"):
    getattr(replay, name)[...] = 1  # commit every page of the 10 full 1M-row rings
replay.is_end[...] = False
trial.run(stop_at=400)  # learning steps: batches, gradients, optimiser state
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6, replay.nbytes() / 1e9)
"""


def peak_rss() -> float:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OMP_NUM_THREADS": "1"}
    out = subprocess.run([sys.executable, "-c", _RSS_SCRIPT], env=env, capture_output=True,
                         text=True, check=True)
    rss, replay = (float(v) for v in out.stdout.split())
    print(f"-- 10-seed AD-SAC Ant-v4 Δ=50 block, full 1M-row replays: peak RSS {rss:.2f} GB "
          f"(replay arrays {replay:.2f} GB; target < 5 GB)")
    return rss


def main() -> bool:
    torch.set_num_threads(1)
    print(f"load average (1 min): {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    ok = True
    dqn = compare_blocks("AD-DQN Acrobot-v1 Δ=10", "ad-dqn", "Acrobot-v1", 10, (1, 3, 10),
                         warm=1000, steps=1500 if QUICK else 4000, hparams={})
    ok &= dqn[3] / dqn[1] >= 2.0 and dqn[10] / dqn[1] >= 3.0
    print(f"   targets: 3 seeds ≥ 2× ({dqn[3] / dqn[1]:.2f}×), 10 seeds ≥ 3× "
          f"({dqn[10] / dqn[1]:.2f}×)")
    sac = compare_blocks("AD-SAC HalfCheetah-v4 Δ=25", "ad-sac", "HalfCheetah-v4", 25, (1, 3),
                         warm=300, steps=150 if QUICK else 400, hparams={})
    ok &= sac[3] / sac[1] >= 1.1
    print(f"   target: 3 seeds ≥ 1.1× ({sac[3] / sac[1]:.2f}×)")
    sac_breakdown(warm=300, steps=150 if QUICK else 300)
    ratio = versus_baseline(warm=300, steps=150 if QUICK else 400)
    ok &= ratio is None or ratio >= 1.25
    ok &= peak_rss() < 5.0
    print("-- GPU: not measured here; on a GPU box run `python benchmarks/bench_batched.py "
          "--device cuda`.")
    return bool(ok)


def on_device(device: str, seeds: int = 10, warm: int = 300, steps: int = 300) -> bool:
    """Issue 23 item 6: a ``seeds``-seed AD-SAC Ant-v4 Δ=50 block on ``device`` against one
    seed on one CPU core, in env steps per wall second per seed, and the device's peak memory.
    Refuses (False, one line) where the device is not there."""
    if device.startswith("cuda") and not torch.cuda.is_available():
        print(f"-- {device}: no CUDA device here (torch {torch.__version__}); nothing measured")
        return False
    torch.set_num_threads(1)
    args = ("ad-sac", "Ant-v4", 50)
    _, cpu_wall = block_rate(*args, (0,), warm, steps, {})
    if device.startswith("cuda"):
        torch.cuda.reset_peak_memory_stats()
    _, dev_wall = block_rate(*args, tuple(range(seeds)), warm, steps, {}, device)
    peak = (torch.cuda.max_memory_allocated() / 2**30 if device.startswith("cuda")
            else float("nan"))
    print(f"-- AD-SAC Ant-v4 Δ=50, {steps} steps after a {warm}-step warm-up: one seed on one "
          f"CPU core {cpu_wall:.1f} env steps/s; a {seeds}-seed block on {device} "
          f"{dev_wall / seeds:.1f} per seed ({dev_wall / seeds / cpu_wall:.2f}× the core), "
          f"{dev_wall:.1f} in all; peak device memory {peak:.2f} GiB")
    return True


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default=None,
                        help="measure a 10-seed AD-SAC Ant-v4 Δ=50 block on this device "
                        "(e.g. cuda) against one CPU core, instead of the CPU targets")
    parser.add_argument("--seeds", type=int, default=10)
    cli = parser.parse_args()
    if cli.device is not None:
        sys.exit(0 if on_device(cli.device, cli.seeds) else 1)
    sys.exit(0 if main() else 1)
