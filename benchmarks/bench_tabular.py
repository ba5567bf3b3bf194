"""Tabular ground truth: solver speed and the tabular learners' env steps/s in the trial loop.

Figures (printed side by side):
- solver: seconds to compute Q*_Δ and both AD fixed points with their values for every Δτ on
  toy-tradeoff Δ=5 (the issue's table). Target: < 5 s, so tests and reports can call it freely.
- learners: env steps/s of AD-QL and A-QL trials on toy-tradeoff Δ=5 beside the floor of the
  same loop with the random agent (env stack + replay + trial bookkeeping, measured in the
  same run). Target: ≥ 50% of the floor (a sweep over the toys should take seconds).
- one seed against 6ba2fe8 (issue 23): ``adrl train`` of one tabular AD-QL seed (toy-tradeoff
  Δ=5, Δτ=3, 100k steps, eval every 10k × 10), this checkout and commit 6ba2fe8 (extracted
  with ``git archive`` into a temp dir, run with the same interpreter) alternating, 3 runs
  each; CPU seconds (user + sys of the child: robust to a busy machine) and wall seconds,
  medians. Target: this checkout's CPU time ≤ 1.10 × 6ba2fe8's. Skipped (not failed) where
  the commit is not in the clone.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from adrl.config import TrialConfig
from adrl.tabular import solver as so
from adrl.tabular.toys import TradeoffToy
from adrl.trial import run_trial

STEPS = 20_000


def _solver_seconds() -> tuple[float, list[float]]:
    t0 = time.perf_counter()
    mdp, delay = TradeoffToy().tabular(), 5
    best = so.uniform_value([q.max(-1) for q in so.optimal_q(mdp, delay)])
    ratios = []
    for aux in range(delay):
        for kind in so.AD_KINDS:
            v = so.policy_value(mdp, delay, so.ad_policy(mdp, delay, aux, kind=kind))
            if kind == "paper":
                ratios.append(round(so.uniform_value(v) / best, 3))
    return time.perf_counter() - t0, ratios


def _steps_per_s(algo: str, aux: int | None) -> float:
    cfg = TrialConfig(algo=algo, env="toy-tradeoff", delay=5, aux_delay=aux, seed=0,
                      total_steps=STEPS, eval_interval=STEPS, eval_episodes=1)
    t0 = time.perf_counter()
    run_trial(cfg)
    return STEPS / (time.perf_counter() - t0)


REF_COMMIT = "6ba2fe8"
REPO = Path(__file__).resolve().parents[1]
ONE_SEED = ["-m", "adrl.cli", "train", "--algo", "ad-ql", "--env", "toy-tradeoff", "--delay",
            "5", "--aux-delay", "3", "--steps", "100000", "--eval-interval", "10000",
            "--eval-episodes", "10", "--seed", "0", "--quiet"]


def _one_seed(tree: Path, out: Path) -> tuple[float, float]:
    """(CPU s, wall s) of one ``adrl train`` seed run from ``tree``'s sources."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    subprocess.run([sys.executable, *ONE_SEED, "--out", str(out)], cwd=tree, env=env,
                   check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall


def against_ref(runs: int = 3) -> bool | None:
    """One tabular seed here vs at REF_COMMIT, alternating; None if the commit is absent."""
    with tempfile.TemporaryDirectory(prefix="adrl-ref-") as tmp:
        ref = Path(tmp) / "ref"
        ref.mkdir()
        archive = subprocess.run(["git", "-C", str(REPO), "archive", REF_COMMIT, "adrl"],
                                 capture_output=True)
        if archive.returncode != 0:
            print(f"one seed vs {REF_COMMIT}: skipped (commit not in this clone)")
            return None
        subprocess.run(["tar", "-x", "-C", str(ref)], input=archive.stdout, check=True)
        here: list[tuple[float, float]] = []
        then: list[tuple[float, float]] = []
        for i in range(runs):
            then.append(_one_seed(ref, Path(tmp) / f"ref{i}"))
            here.append(_one_seed(REPO, Path(tmp) / f"here{i}"))
    cpu_h, cpu_r = (statistics.median(c for c, _ in x) for x in (here, then))
    wall_h, wall_r = (statistics.median(w for _, w in x) for x in (here, then))
    ratio = cpu_h / cpu_r
    print(f"one AD-QL seed (100k steps) here vs {REF_COMMIT}, {runs} alternating runs each: "
          f"CPU {cpu_h:.1f} s vs {cpu_r:.1f} s ({ratio:.2f}x; target ≤ 1.10x), wall "
          f"{wall_h:.1f} s vs {wall_r:.1f} s ({wall_h / wall_r:.2f}x)")
    return ratio <= 1.10


def main() -> bool:
    seconds, ratios = _solver_seconds()
    floor = _steps_per_s("random", None)
    ad = _steps_per_s("ad-ql", 3)
    a = _steps_per_s("a-ql", None)
    print(f"solver  toy-tradeoff Δ=5, all Δτ: {seconds:.2f} s (target < 5 s); "
          f"paper-fixed-point ratios {ratios} (issue: [0.878, 0.878, 0.928, 1.0, 1.0])")
    print(f"learner env steps/s on toy-tradeoff Δ=5: random floor {floor:.0f} | "
          f"ad-ql(3) {ad:.0f} ({ad / floor:.0%}) | a-ql {a:.0f} ({a / floor:.0%}) "
          "(target ≥ 50% of the floor)")
    ref_ok = against_ref()
    return (seconds < 5.0 and ratios == [0.878, 0.878, 0.928, 1.0, 1.0]
            and min(ad, a) >= 0.5 * floor and ref_ok is not False)


if __name__ == "__main__":
    main()
