"""The probe cache: the plan's probe costs (:mod:`adrl.sweep.cost.probe`) kept between plans, per
(algo, env, Δ, block size, machine) and a digest of the rest of the probed trial, so that a
second ``--plan-only`` reuses them instead of probing again. The file lives in the user's cache
directory, never in the repository or a sweep directory; it holds measurements only (a result
never reads it)."""

from __future__ import annotations

import contextlib
import functools
import json
import math
import os
import platform
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TextIO

CACHE_ENV = "ADRL_PROBE_CACHE"
"""The cache file's path; "off" (or empty) keeps no cache. Default: ``$XDG_CACHE_HOME/adrl/
probes.json``, else ``~/.cache/adrl/probes.json`` (never the repository or the sweep dir)."""
CACHE_MAX_AGE_S = 30 * 24 * 3600.0
"""An entry older than this is probed again (code and machines change)."""


def cache_path() -> Path | None:
    """The probe cache's file (:data:`CACHE_ENV`), or None for no cache."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return None if env.strip().lower() in ("", "off", "none", "0") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "adrl" / "probes.json"


@functools.lru_cache(maxsize=1)
def machine() -> str:
    """This machine, as the cache keys it: host name, CPU model, CPU count."""
    model = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            model = next((line.split(":", 1)[1].strip() for line in f
                          if line.startswith("model name")), model)
    except OSError:
        pass
    return f"{platform.node()} · {model} · {os.cpu_count()} CPUs"


@functools.lru_cache(maxsize=1)
def versions() -> list[str]:
    from importlib.metadata import version

    return [platform.python_version(), version("torch")]


class ProbeCache:
    """Probe costs kept between plans in one JSON file: ``{"version": 1, "entries": {key:
    {"costs": {kind: seconds}, "at": unix time}}}``. An unreadable file is ignored with one
    line on ``stream`` (and replaced by the next save); a save writes a temporary file beside
    it and renames it over (atomic), merged with what another plan saved meanwhile."""

    def __init__(self, path: Path | None, stream: TextIO | None = None,
                 now: Callable[[], float] = time.time) -> None:
        self.path, self.now = path, now
        self.fresh: dict[str, Any] = {}
        self.entries = self._read(stream or sys.stderr)

    def _read(self, stream: TextIO | None) -> dict[str, Any]:
        if self.path is None or not self.path.exists():
            return {}
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
            if not isinstance(data, dict) or not isinstance(data.get("entries"), dict):
                raise ValueError("not an adrl probe cache")
            return dict(data["entries"])
        except (OSError, ValueError) as err:
            if stream is not None:
                print(f"[sweep] probe cache {self.path} ignored: unreadable "
                      f"({type(err).__name__}: {str(err)[:80]}); it is rewritten", file=stream)
            return {}

    def get(self, key: str) -> tuple[dict[str, float], float] | None:
        """(costs, age in seconds) of ``key``, or None (absent, malformed or too old)."""
        entry = self.entries.get(key)
        try:
            costs = {str(k): float(v) for k, v in entry["costs"].items()}  # type: ignore[index]
            age = self.now() - float(entry["at"])  # type: ignore[index]
        except (TypeError, KeyError, AttributeError, ValueError):
            return None
        ok = costs and all(math.isfinite(c) and c > 0 for c in costs.values())
        return (costs, max(age, 0.0)) if ok and age <= CACHE_MAX_AGE_S else None

    def put(self, key: str, costs: Mapping[str, float]) -> None:
        """Keep ``key``'s costs (a probe that failed, NaN or ≤ 0, is not kept)."""
        if costs and all(math.isfinite(c) and c > 0 for c in costs.values()):
            self.fresh[key] = self.entries[key] = {"costs": dict(costs), "at": self.now()}

    def save(self) -> None:
        """Write the new entries (none: nothing is written); a cache that cannot be written
        is skipped silently (the next plan probes again)."""
        if self.path is None or not self.fresh:
            return
        entries = {**self._read(None), **self.fresh}
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".probes-", suffix=".tmp", dir=self.path.parent)
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                json.dump({"version": 1, "entries": entries}, f, indent=1, sort_keys=True)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except OSError:
            with contextlib.suppress(OSError, UnboundLocalError):
                os.unlink(tmp)
            return
        self.entries, self.fresh = entries, {}
