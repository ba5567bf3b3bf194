"""Replay memory and sampling cost (issue: trajectory replay).

Targets:
  * bytes per stored transition for Ant-v4 at Δ = 0, 25, 50 are the same and within 1.2× of the
    raw size (obs + action + reward + terminated + truncated, float32 / bool);
  * sampling a 256-batch of (x, x^τ, x', x^τ', 3-step return) at Δ = 50 costs under 10% of one
    SAC update. The update is timed here as a SAC-sized gradient step on this machine: twin
    [256, 256] critics on (x, a) with target networks, plus a [256, 256] Gaussian actor, batch
    256, one torch thread (adrl.agents.ad_sac's own update is benchmarked in bench_sac).
"""

from __future__ import annotations

import time

import numpy as np
import torch

from adrl.envs import env_spaces
from adrl.replay import TrajectoryReplay

ENV = "Ant-v4"
CAPACITY = 100_000


def fill(replay: TrajectoryReplay, steps: int, rng: np.random.Generator) -> None:
    sp = replay.spaces
    state = rng.normal(size=sp.state_dim).astype(np.float32)
    for t in range(steps):
        nxt = rng.normal(size=sp.state_dim).astype(np.float32)
        action = rng.uniform(-1, 1, sp.action_dim).astype(np.float32)
        end = t % 1000 == 999
        replay.add(state[None], action[None], np.array([rng.normal()]), np.array([False]),
                   np.array([end]), nxt[None])
        state = nxt


def sac_sized_update_seconds(obs_dim: int, act_dim: int, repeats: int = 30) -> float:
    torch.manual_seed(0)

    def net(i: int, o: int) -> torch.nn.Module:
        return torch.nn.Sequential(torch.nn.Linear(i, 256), torch.nn.ReLU(),
                                   torch.nn.Linear(256, 256), torch.nn.ReLU(),
                                   torch.nn.Linear(256, o))

    q1, q2, t1, t2 = (net(obs_dim + act_dim, 1) for _ in range(4))
    actor = net(obs_dim, 2 * act_dim)
    opt_q = torch.optim.Adam([*q1.parameters(), *q2.parameters()], lr=1e-3)
    opt_pi = torch.optim.Adam(actor.parameters(), lr=3e-4)
    x = torch.randn(256, obs_dim)
    a = torch.randn(256, act_dim)

    def step() -> None:
        with torch.no_grad():
            mu, _ = actor(x).chunk(2, -1)
            xa2 = torch.cat([x, torch.tanh(mu)], -1)
            y = torch.min(t1(xa2), t2(xa2))
        xa = torch.cat([x, a], -1)
        loss = ((q1(xa) - y) ** 2).mean() + ((q2(xa) - y) ** 2).mean()
        opt_q.zero_grad()
        loss.backward()
        opt_q.step()
        mu, log_std = actor(x).chunk(2, -1)
        pi = torch.tanh(mu + log_std.exp() * torch.randn_like(mu))
        xp = torch.cat([x, pi], -1)
        pl = -torch.min(q1(xp), q2(xp)).mean()
        opt_pi.zero_grad()
        pl.backward()
        opt_pi.step()

    for _ in range(5):
        step()
    t0 = time.perf_counter()
    for _ in range(repeats):
        step()
    return (time.perf_counter() - t0) / repeats


def main() -> bool:
    torch.set_num_threads(1)
    sp = env_spaces(ENV)
    raw = sp.state_dim * 4 + sp.action_dim * 4 + 4 + 1 + 1
    per_row = {}
    for delay in (0, 25, 50):
        per_row[delay] = TrajectoryReplay(CAPACITY, sp, max_delay=delay).nbytes() / CAPACITY
    same = len(set(per_row.values())) == 1
    ratio = per_row[50] / raw
    print(f"{ENV}: raw transition {raw} B; stored per row "
          + ", ".join(f"Δ={d}: {b:.0f} B" for d, b in per_row.items())
          + f" → {ratio:.3f}× raw (target ≤ 1.2×, same for all Δ: {same})")
    explicit = 4 * (2 * sp.obs_dim(25) + 2 * sp.obs_dim(0)) + sp.action_dim * 4 + 8
    print(f"  for comparison, explicit (x, x^τ, x', x^τ') storage at Δ=25, Δτ=0: {explicit} B/row "
          f"= {explicit * 1e6 / 2**30:.2f} GiB per 1M transitions vs "
          f"{per_row[25] * 1e6 / 2**30:.2f} GiB here")

    rng = np.random.default_rng(0)
    replay = TrajectoryReplay(CAPACITY, sp, max_delay=50)
    fill(replay, 20_000, rng)
    for _ in range(10):
        replay.sample(256, delay=50, aux_delay=5, n_step=3, gamma=0.99, rngs=[rng])
    reps = 200
    t0 = time.perf_counter()
    for _ in range(reps):
        replay.sample(256, delay=50, aux_delay=5, n_step=3, gamma=0.99, rngs=[rng])
    sample_s = (time.perf_counter() - t0) / reps
    update_s = sac_sized_update_seconds(sp.obs_dim(50), sp.action_dim)
    share = sample_s / update_s
    print(f"Δ=50, Δτ=5, n=3, batch 256: sample {sample_s * 1e3:.2f} ms | SAC-sized update "
          f"{update_s * 1e3:.2f} ms | sample/update = {100 * share:.1f}% (target < 10%)")
    return same and ratio <= 1.2 and share < 0.10


if __name__ == "__main__":
    raise SystemExit(0 if main() else 1)
