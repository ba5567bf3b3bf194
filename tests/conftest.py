"""Shared test fixtures (tiny deterministic envs whose state is a step counter) and test tiers.

Tiers (markers declared in pyproject.toml): ``slow`` is marked by hand on each test; every other
test is ``smoke`` if its module is in :data:`SMOKE_MODULES` (it starts Ray, a browser, a server
or a CLI subprocess running real envs, or renders a whole report) or it is marked
``@pytest.mark.smoke`` by hand (it trains or solves end to end, ≳ 0.5 s), else ``unit``.
``pytest -m unit`` (``make test-fast``, under a minute) is then the quick inner loop, ``pytest
-m smoke`` the end-to-end checks; the default run (``make test``) is both. Under ``-m unit``
the smoke modules are not even imported (their imports, Ray's among them, cost seconds).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

TESTS = Path(__file__).resolve().parent
# The plan's probe cache (adrl.sweep.cost.probe_cache) stays off in tests: a cost cached by an
# earlier run would change what a test's plan measures; tests that need it set their own file.
os.environ["ADRL_PROBE_CACHE"] = "off"
SMOKE_MODULES = frozenset({
    "test_cli.py",  # `adrl train` in a subprocess
    "test_sweep_to_report.py",  # a 2-worker Ray sweep, then its report
    "sweep/run/test_runner.py",  # 2-worker Ray sweeps
    "sweep/run/test_faults.py",  # 2-worker Ray sweeps, damaged and resumed
    "report/test_browser.py",  # headless chromium renders index.html
    "report/test_dashboard.py",  # an optuna-dashboard server
    "report/test_build.py",  # whole reports: every table, figure and page
    "report/test_plots.py",  # every figure rendered by matplotlib
})


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """Under ``-m unit`` skip importing the smoke modules: none of their tests would run."""
    if config.getoption("markexpr", "") != "unit":
        return None
    try:
        module = collection_path.relative_to(TESTS).as_posix()
    except ValueError:
        return None
    return True if module in SMOKE_MODULES else None


@pytest.hookimpl(tryfirst=True)  # before `-m` deselects, so `-m unit` / `-m smoke` see the marks
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Mark every test that has no tier yet: ``smoke`` in SMOKE_MODULES, else ``unit``."""
    missing = sorted(m for m in SMOKE_MODULES if not (TESTS / m).is_file())
    if missing:  # a moved or renamed module would silently drop to `unit`
        raise pytest.UsageError(f"tests/conftest.py SMOKE_MODULES names missing files {missing}")
    for item in items:
        if any(item.get_closest_marker(m) for m in ("slow", "smoke", "unit")):
            continue
        module = item.path.relative_to(TESTS).as_posix()
        item.add_marker(pytest.mark.smoke if module in SMOKE_MODULES else pytest.mark.unit)


class CounterEnv(gym.Env[np.ndarray, Any]):
    """State = (episode id, step counter); ends after ``length`` steps (terminated or truncated).

    The episode id comes from the reset seed, so every x_t is unique across episodes and a
    window that leaked across a boundary would show the wrong id.
    """

    def __init__(self, length: int = 7, discrete: bool = True, truncate: bool = False):
        self.length = length
        self.truncate = truncate
        self.observation_space = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.action_space = spaces.Discrete(3) if discrete else spaces.Box(-1, 1, (2,), np.float32)
        self._t = 0
        self._ep = 0.0

    def _obs(self) -> np.ndarray:
        return np.array([self._ep, self._t], np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        self._t = 0
        self._ep = float(seed if seed is not None else 0)
        if options and "length" in options:
            self.length = int(options["length"])
        return self._obs(), {}

    def step(self, action: Any):
        self._t += 1
        done = self._t >= self.length
        return self._obs(), float(self._t), done and not self.truncate, done and self.truncate, {}


@pytest.fixture
def counter_env():
    return CounterEnv
