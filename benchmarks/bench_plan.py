"""The plan in under a minute (issue 33, item 9): ``adrl sweep --plan-only`` of every shipped
spec at its largest profile, cold probe cache and warm, wall time of the whole command.

Each spec runs in a fresh process, as a user types it (``--workers 64``), with its own empty
probe cache (``ADRL_PROBE_CACHE`` in a temporary directory: the user's cache is left alone),
then once more on the cache the first run filled. Target: every cold run prints its plan
within :data:`TARGET_S` seconds. The 1-minute load average is printed beside each figure: on
a shared machine the wall time measures the other tenants too.

Pass spec names to run a subset: ``python benchmarks/bench_plan.py toy acrobot``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGET_S = 60.0


def largest_profile(path: Path) -> str:
    """The profile of the most seed-steps (total_steps × seeds) of a spec file."""
    import yaml

    profiles = yaml.safe_load(path.read_text())["profiles"]
    return max(profiles, key=lambda p: profiles[p]["total_steps"] * profiles[p]["seeds"])


def shipped() -> list[Path]:
    return sorted((REPO / "sweeps").glob("*.yaml"))


def plan_seconds(spec: str, profile: str, cache: Path) -> tuple[float, int, str]:
    """Wall seconds, exit code and the last line of one ``--plan-only``."""
    env = {**os.environ, "ADRL_PROBE_CACHE": str(cache), "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "adrl.cli", "sweep", "--spec", spec,
                           "--profile", profile, "--plan-only", "--workers", "64"],
                          capture_output=True, text=True, env=env, cwd=tempfile.gettempdir())
    lines = [ln for ln in done.stdout.splitlines() if "unit costs per" in ln] or \
        (done.stdout + done.stderr).strip().splitlines()[-1:]
    return time.perf_counter() - t0, done.returncode, lines[0].strip() if lines else ""


def main(names: list[str] | None = None) -> bool:
    ok = True
    for path in shipped():
        if names and path.stem not in names:
            continue
        profile = largest_profile(path)
        with tempfile.TemporaryDirectory() as tmp:
            cache = Path(tmp) / "probes.json"
            cold, rc, line = plan_seconds(path.stem, profile, cache)
            load = os.getloadavg()[0]
            warm, rc2, _ = plan_seconds(path.stem, profile, cache)
        met = rc == rc2 == 0 and cold <= TARGET_S
        ok &= met
        print(f"{path.stem} --profile {profile}: cold {cold:.1f} s, warm {warm:.1f} s "
              f"[1-min load {load:.1f} on {os.cpu_count()} cores] "
              f"{'ok' if met else 'MISSED'}\n  {line}", flush=True)
    print(f"--plan-only of every shipped spec within {TARGET_S:.0f} s (cold cache): "
          f"{'yes' if ok else 'no'}")
    return ok


if __name__ == "__main__":
    sys.exit(0 if main(sys.argv[1:]) else 1)
