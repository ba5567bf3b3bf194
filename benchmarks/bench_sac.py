"""AD-SAC throughput and memory: the training loop vs its compute floor; peak RSS at 1M capacity.

(a) floor: one isolated AD-SAC ``update`` (replay sampling + critic step + the actor steps it
    owes, averaged over an even number of env steps) + one ``env.step`` + one ``act``, each
    timed on its own loop on the trial's agent and replay after the warm-up;
(b) loop: env steps per second of the real training loop (``adrl.trial.Trial.run``), timed
    from step to step (no evaluation inside).
The two are measured in alternating 50-step chunks, so load changes on a shared machine hit
both alike, and in process CPU time (judged) as well as wall time (printed): on an
oversubscribed machine wall time mostly measures the other tenants.
Target: loop ≥ 85% of the floor's throughput. Tasks: Hopper-v4 Δ=25 and Ant-v4 Δ=50, Δτ=0,
default hyper-parameters (5k uniform warm-up steps, then ``N_UPDATES`` measured steps).

Peak RSS: a subprocess builds an Ant-v4 Δ=50 AD-SAC trial with a 1M-step replay, fills the
replay to capacity, trains a few hundred steps and reports ``ru_maxrss``. Target < 1 GB.

The machine is shared: the load average is printed next to every timing.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import Any

import numpy as np

N_WARM = 50  # update steps before timing (allocator, Adam state)
N_UPDATES = 300  # timed update steps
CHUNK = 50  # steps per alternation of loop and floor timing
TARGET_RATIO = 0.85
RSS_LIMIT_MB = 1024.0
TASKS = (("Hopper-v4", 25), ("Ant-v4", 50))


class _Stop(Exception):
    pass


class _StepClock:
    """A ``progress`` stand-in: timestamps each step, stops the run after ``stop_at``."""

    def __init__(self, start: int, stop_at: int):
        self.start, self.stop_at = start, stop_at
        self.times: dict[int, tuple[float, float]] = {}  # step → (CPU s, wall s)

    def update(self, step: int, last: Any) -> None:
        if step >= self.start:
            self.times[step] = _now()
        if step >= self.stop_at:
            raise _Stop

    def close(self) -> None:
        pass


def _now() -> tuple[float, float]:
    """(process CPU seconds, wall seconds). CPU time is what the target is judged on: on a
    shared, oversubscribed machine wall time mostly measures the other tenants."""
    return time.process_time(), time.perf_counter()


def _trial(env_id: str, delay: int, **hp: Any) -> Any:
    from adrl.config import TrialConfig
    from adrl.trial import Trial

    config = TrialConfig(algo="ad-sac",
                         behavior="paper", env=env_id, delay=delay, aux_delay=0, seed=0,
                         total_steps=1_000_000, eval_interval=1_000_000, hparams=hp)
    return Trial(config)


class _Floor:
    """Times the floor's parts in isolation on the trial's own agent and replay."""

    def __init__(self, trial: Any):
        from adrl.envs import make_env

        self.trial = trial
        self.env = make_env(trial.config.env, delay=trial.delay, seed=1)
        self.rng = np.random.default_rng(0)
        self.totals = {f"{k}_{c}": 0.0 for k in ("update", "sample", "act", "env")
                       for c in ("cpu", "wall")}
        self.count = 0
        self.next_step = 10**8  # update() step numbers of its own (even start: actor schedule)

    def run(self, n: int) -> None:
        trial, env = self.trial, self.env
        agent, replay, aux, hp = trial.agent, trial.replay, trial.aux_delay, trial.agent.hp
        t0 = _now()
        for _ in range(n):
            self.next_step += 1
            agent.update(replay, self.next_step)
        t1 = _now()
        for _ in range(n):
            replay.sample(hp.batch_size, delay=agent.delay, aux_delay=aux, n_step=hp.n_step,
                          gamma=hp.gamma, rngs=agent.rngs)
        t2 = _now()
        x, xa = env.view(trial.delay)[None], env.view(aux)[None]  # a block of one seed
        for _ in range(n):
            agent.act(x, xa, explore=True)
        t3 = _now()
        spaces = trial.spaces
        actions = self.rng.uniform(spaces.action_low, spaces.action_high,
                                   (n, spaces.action_dim)).astype(np.float32)
        t4 = _now()
        for i in range(n):
            _, _, term, trunc, _ = env.step(actions[i])
            if term or trunc:
                env.reset()
        t5 = _now()
        for key, (a, b) in (("update", (t0, t1)), ("sample", (t1, t2)), ("act", (t2, t3)),
                            ("env", (t4, t5))):
            self.totals[f"{key}_cpu"] += b[0] - a[0]
            self.totals[f"{key}_wall"] += b[1] - a[1]
        self.count += n

    def ms(self, clock: str) -> dict[str, float]:
        """Per-call milliseconds of each part by ``clock`` ("cpu" or "wall")."""
        return {k.split("_")[0]: 1e3 * v / self.count for k, v in self.totals.items()
                if k.endswith(clock)}


def _throughput(env_id: str, delay: int) -> bool:
    """Alternate loop and floor chunks so that the shared machine's load drift hits both."""
    trial = _trial(env_id, delay)
    starts = trial.config.hparams.learning_starts
    warm = _StepClock(0, starts + N_WARM)
    try:
        trial.run(progress=warm)  # type: ignore[arg-type]
    except _Stop:
        pass
    floor = _Floor(trial)
    floor.run(N_WARM // 5 * 2)
    loop = {"cpu": 0.0, "wall": 0.0}
    loop_steps, loads = 0, []
    for _ in range(N_UPDATES // CHUNK):
        first = trial.step + 1  # the chunk's first step (after run()'s reset) starts the clock
        clock = _StepClock(first, first + CHUNK)
        trial.replay.cut_episode()  # run() starts a fresh episode; the old one stays cut
        try:
            trial.run(progress=clock)  # type: ignore[arg-type]
        except _Stop:
            pass
        (c0, w0), (c1, w1) = clock.times[first], clock.times[first + CHUNK]
        loop["cpu"] += c1 - c0
        loop["wall"] += w1 - w0
        loop_steps += CHUNK
        floor.run(CHUNK)
        loads.append(os.getloadavg()[0])
    load = f"1-min load avg {min(loads):.1f}–{max(loads):.1f} on {os.cpu_count()} cores"
    print(f"{env_id} Δ={delay} (x: {trial.spaces.obs_dim(delay)} dims), {loop_steps} update "
          f"steps in {CHUNK}-step chunks, alternating loop/floor  [{load}]:")
    ok = True
    for kind in ("cpu", "wall"):
        parts = floor.ms(kind)
        floor_ms = parts["update"] + parts["env"] + parts["act"]
        loop_ms = 1e3 * loop[kind] / loop_steps
        ratio = floor_ms / loop_ms
        judged = kind == "cpu"
        if judged:
            ok = ratio >= TARGET_RATIO
        print(f"  [{kind} time] floor {1e3 / floor_ms:6.1f} steps/s = update "
              f"{parts['update']:.2f} ms (replay.sample {parts['sample']:.2f} of it) + env.step "
              f"{parts['env']:.3f} ms + act {parts['act']:.3f} ms;  loop {1e3 / loop_ms:6.1f} "
              f"steps/s = {loop_ms:.2f} ms/step (glue {loop_ms - floor_ms:+.2f} ms)")
        verdict = ("OK" if ok else "MISSED") if judged else "(not judged: shared machine)"
        print(f"      loop/floor throughput {100 * ratio:.1f}% (target ≥ "
              f"{100 * TARGET_RATIO:.0f}%) {verdict}")
    floor.env.close()
    trial.close()
    return ok


_RSS_SCRIPT = """
import resource, sys, numpy as np, torch
torch.set_num_threads(1)
sys.path.insert(0, {bench_dir!r})
import bench_sac as b
trial = b._trial("Ant-v4", 50, learning_starts=100)
replay = trial.replay
assert replay.capacity == 1_000_000, replay.capacity
rng = np.random.default_rng(0)
states = rng.standard_normal((1000, replay.spaces.state_dim)).astype(np.float32)
acts = rng.uniform(-1, 1, (1000, replay.spaces.action_dim)).astype(np.float32)
# Fill the ring to capacity with 1000-step episodes (time-limit truncated), like Ant's.
while replay.total[0] < replay.capacity:
    t = int(replay.total[0]) % 1000
    replay.add(states[t][None], acts[t][None], np.ones(1), np.zeros(1, bool),
               np.array([t == 998]), states[(t + 1) % 1000][None])
replay.cut_episode()
clock = b._StepClock(10**9, 400)
try:
    trial.run(progress=clock)
except b._Stop:
    pass
print("replay_mb", replay.nbytes() / 2**20)
print("maxrss_mb", resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)
"""


def _peak_rss() -> bool:
    here = os.path.dirname(os.path.abspath(__file__))
    code = _RSS_SCRIPT.format(bench_dir=here)
    env = dict(os.environ, OMP_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         env=env, check=False)
    if out.returncode != 0:
        print(out.stderr[-2000:])
        return False
    figures = dict(line.split() for line in out.stdout.splitlines() if line.count(" ") == 1)
    rss, replay_mb = float(figures["maxrss_mb"]), float(figures["replay_mb"])
    ok = rss < RSS_LIMIT_MB
    verdict = "OK" if ok else "MISSED"
    print(f"Ant-v4 Δ=50, 1M-row replay filled ({replay_mb:.0f} MB of arrays), 400 steps "
          f"trained: peak RSS {rss:.0f} MB (target < {RSS_LIMIT_MB:.0f}) {verdict}")
    return ok


def main() -> bool:
    import torch

    torch.set_num_threads(1)
    results = [_throughput(env_id, delay) for env_id, delay in TASKS]
    results.append(_peak_rss())
    return all(results)


if __name__ == "__main__":
    sys.exit(0 if main() else 1)
