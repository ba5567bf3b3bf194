"""One reader per spec key: its type, range and form, each problem one
:class:`~adrl.errors.ConfigError` naming the key (``spec key 'profiles.smoke.seeds'=0 …``).

The readers look at one key (or the few keys that make one value, as ``profile`` and
``profiles`` make the budget); what needs several keys at once is checked where they meet, in
:func:`adrl.sweep.spec.parse.parse_spec`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from adrl.errors import ConfigError, int_at_least
from adrl.sweep.spec.design import Budget, SearchParam

PROFILES = ("smoke", "quick", "paper")
SAMPLERS = ("auto", "grid", "tpe", "random")
# Pruner names come from the registry (adrl.sweep.decide.pruners): adding one touches that
# module only.
SEARCH_TYPES = ("uniform", "loguniform", "int", "choice")

# Budget defaults per profile; a spec's `profiles:` section overrides any of these keys.
DEFAULT_PROFILES: dict[str, dict[str, int]] = {
    "smoke": {"total_steps": 2000, "eval_interval": 500, "eval_episodes": 2, "seeds": 2},
    "quick": {"total_steps": 50_000, "eval_interval": 5000, "eval_episodes": 5, "seeds": 3},
    "paper": {"total_steps": 1_000_000, "eval_interval": 5000, "eval_episodes": 10, "seeds": 10},
}
PROFILE_KEYS = ("total_steps", "eval_interval", "eval_episodes", "seeds")
TOP_KEYS = {
    "name", "algo", "envs", "delays", "noises", "aux_delays", "seeds", "profile", "profiles",
    "hparams", "search", "num_samples", "sampler", "pruner", "retries", "behavior",
    "checkpoint_every", "description", "score", "env_kwargs", "train_delay", "eval_delay",
    "device", "resources", "action_encoding", "algos", "algo_hparams", "confirm_seeds",
    "py_modules", "references", "library",
}
REQUIRED = ("envs", "delays")


def algos(data: Mapping[str, Any]) -> tuple[str, ...]:
    """``algo: X`` or ``algos: [X, Y, ...]`` (exactly one of the two), each a registry name."""
    from adrl.algos import ALGOS

    if ("algo" in data) == ("algos" in data):
        raise ConfigError("spec key 'algo' is missing (or 'algos', a list of algorithms)"
                          if "algo" not in data else
                          "spec keys 'algo' and 'algos' are both set; keep one")
    key = "algo" if "algo" in data else "algos"
    names = [data["algo"]] if key == "algo" else str_list("algos", data["algos"])
    for name in names:
        if name not in ALGOS:
            raise ConfigError(f"spec key {key!r}: {name!r} is unknown; choose one of "
                              f"{sorted(ALGOS)}")
    if len(set(names)) != len(names):
        raise ConfigError(f"spec key 'algos' lists an algorithm twice: {names}")
    return tuple(names)


def algo_hparams(value: Any, names: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``algo_hparams: {algo: {key: value}}`` for the spec's algorithms ``names`` (values are
    checked by each trial config, :func:`adrl.sweep.spec.parse.check_trials`)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError("spec key 'algo_hparams' must map algorithm names to mappings")
    out: dict[str, dict[str, Any]] = {}
    for algo, section in value.items():
        if algo not in names:
            raise ConfigError(f"spec key 'algo_hparams.{algo}': not one of the spec's algos "
                              f"{list(names)}")
        if not isinstance(section, Mapping):
            raise ConfigError(f"spec key 'algo_hparams.{algo}' must be a mapping of "
                              "hyper-parameter: value")
        out[str(algo)] = dict(section)
    return out


def aux_delays(value: Any, delay: int, uses_aux: bool) -> tuple[int | None, ...]:
    """``aux_delays`` for a group of delay Δ: its Δτ candidates, ascending (``(None,)`` for an
    algorithm without Δτ)."""
    if not uses_aux:  # aux_delays is the AD algorithms' grid (checked by parse_spec)
        return (None,)
    if delay < 1:
        raise ConfigError(f"spec key 'delays': an AD algorithm needs Δ >= 1, got {delay}")
    if value in ("auto", None):
        cands = list(range(min(5, delay - 1) + 1))
    elif isinstance(value, str):
        m = re.fullmatch(r"\s*(\d+)\s*\.\.\s*(\d+)\s*", value)
        if not m:
            raise ConfigError(f"spec key 'aux_delays': {value!r} must be auto, a list or 'A..B'")
        lo, hi = int(m.group(1)), int(m.group(2))
        if hi >= delay:
            raise ConfigError(f"spec key 'aux_delays': Δτ={hi} must be < delay={delay}")
        cands = list(range(lo, hi + 1))
    elif isinstance(value, Mapping):
        start, stop = as_int("aux_delays.start", value.get("start", 0), 0), value.get("stop")
        if stop is None:
            raise ConfigError("spec key 'aux_delays.stop' is missing")
        step = as_int("aux_delays.step", value.get("step", 1), 1)
        cands = list(range(start, as_int("aux_delays.stop", stop, 0), step))
        if cands and cands[-1] >= delay:
            raise ConfigError(f"spec key 'aux_delays': Δτ={cands[-1]} must be < delay={delay}")
    else:
        cands = int_list("aux_delays", value, low=0)
        bad = [k for k in cands if k >= delay]
        if bad:
            raise ConfigError(f"spec key 'aux_delays': Δτ={bad[0]} must be < delay={delay}")
    cands = sorted(set(cands))
    if not cands:
        raise ConfigError(f"spec key 'aux_delays' leaves no Δτ candidate for delay={delay}")
    return tuple(cands)


def budget(data: Mapping[str, Any]) -> tuple[Budget, Any]:
    """``profile`` and ``profiles``: the budget (a default profile with the spec's changes) and
    the profile's ``seeds`` (a count or a list; :func:`seeds` reads it)."""
    profile = data.get("profile", "quick")
    if profile not in PROFILES:
        raise ConfigError(f"spec key 'profile': {profile!r} is unknown; choose {PROFILES}")
    table = data.get("profiles") or {}
    if not isinstance(table, Mapping):
        raise ConfigError("spec key 'profiles' must map profile names to budgets")
    for name, section in table.items():
        if name not in PROFILES:
            raise ConfigError(f"spec key 'profiles.{name}' is unknown; choose {PROFILES}")
        if not isinstance(section, Mapping):
            raise ConfigError(f"spec key 'profiles.{name}' must be a mapping")
        bad = sorted(set(section) - {*PROFILE_KEYS, "hparams"})
        if bad:
            raise ConfigError(f"spec key 'profiles.{name}.{bad[0]}' is unknown; "
                              f"allowed {list(PROFILE_KEYS)}")
    merged = {**DEFAULT_PROFILES[profile], **(table.get(profile) or {})}
    vals = {k: as_int(f"profiles.{profile}.{k}", merged[k], 1) for k in PROFILE_KEYS
            if k != "seeds"}
    hparams = merged.get("hparams") or {}
    if not isinstance(hparams, Mapping):
        raise ConfigError(f"spec key 'profiles.{profile}.hparams' must be a mapping")
    out = Budget(profile, vals["total_steps"], vals["eval_interval"], vals["eval_episodes"],
                 dict(hparams))
    if out.eval_interval > out.total_steps:
        raise ConfigError(f"spec key 'profiles.{profile}.eval_interval'={out.eval_interval} "
                          f"must be <= total_steps={out.total_steps}")
    return out, merged["seeds"]


def seeds(value: Any) -> tuple[int, ...]:
    """``seeds``: a count n (seeds 0 … n-1) or a list of distinct seeds."""
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise ConfigError(f"spec key 'seeds'={value} must be >= 1 (or a list of seeds)")
        return tuple(range(value))
    from adrl.sweep.spec.design import CONFIRM_SEED_BASE

    out = int_list("seeds", value, low=0)
    if len(set(out)) != len(out):
        raise ConfigError("spec key 'seeds' lists a seed twice")
    if any(s >= CONFIRM_SEED_BASE for s in out):
        raise ConfigError(f"spec key 'seeds' must list seeds below {CONFIRM_SEED_BASE:,} "
                          "(the confirmation seeds' range)")
    return tuple(out)


def search(raw: Any) -> tuple[SearchParam, ...]:
    """``search``: hyper-parameter name → distribution (one of :data:`SEARCH_TYPES`)."""
    if not isinstance(raw, Mapping):
        raise ConfigError("spec key 'search' must map hyper-parameter names to distributions")
    out = []
    for key, dist in raw.items():
        where = f"search.{key}"
        if not isinstance(dist, Mapping) or "type" not in dist:
            raise ConfigError(f"spec key '{where}' must be a mapping with 'type'")
        kind = dist["type"]
        if kind not in SEARCH_TYPES:
            raise ConfigError(
                f"spec key '{where}.type': {kind!r} is unknown; choose {SEARCH_TYPES}")
        if kind == "choice":
            values = dist.get("values")
            if not isinstance(values, list) or not values:
                raise ConfigError(f"spec key '{where}.values' must be a non-empty list")
            out.append(SearchParam(str(key), kind, values=tuple(values)))
            continue
        for k in ("low", "high"):
            if not isinstance(dist.get(k), (int, float)) or isinstance(dist.get(k), bool):
                raise ConfigError(f"spec key '{where}.{k}' must be a number")
        low, high = float(dist["low"]), float(dist["high"])
        if not low < high:
            raise ConfigError(f"spec key '{where}': low={low} must be < high={high}")
        if kind == "loguniform" and low <= 0:
            raise ConfigError(f"spec key '{where}.low'={low} must be > 0 for loguniform")
        out.append(SearchParam(str(key), kind, low=low, high=high))
    return tuple(out)


def env_kwargs(value: Any) -> dict[str, Any]:
    """``env_kwargs``: the env constructor's arguments, sorted by name (their values are
    checked by each trial config)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError("spec key 'env_kwargs' must map env constructor arguments to values")
    return {str(k): value[k] for k in sorted(value)}


def name(value: Any) -> str:
    """``name``: letters, digits and ``_.+-`` (it names the default sweep directory)."""
    out = str(value)
    if not re.fullmatch(r"[A-Za-z0-9_.+-]+", out):
        raise ConfigError(f"spec key 'name'={out!r} may only hold letters, digits and _.+-")
    return out


def behavior(value: Any) -> str | None:
    """The spec's ``behavior``: absent (None) leaves each algorithm's default."""
    if value is None:
        return None
    from adrl.algos import BEHAVIORS

    if value not in BEHAVIORS:
        raise ConfigError(f"behavior={value!r} must be one of {list(BEHAVIORS)} (or absent: "
                          "each algorithm's default)")
    return str(value)


def as_int(key: str, value: Any, low: int) -> int:
    """An integer >= ``low`` (a float holding one counts: YAML's ``1.0e4``)."""
    return int_at_least(f"spec key '{key}'", value, low, integral_float=True)


def as_list(key: str, value: Any) -> list[Any]:
    """A non-empty list (a scalar is a list of one)."""
    if isinstance(value, (str, int, float)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ConfigError(f"spec key {key!r} must be a list")
    if not value:
        raise ConfigError(f"spec key {key!r} is empty (the grid would have no trials)")
    return list(value)


def str_list(key: str, value: Any) -> list[str]:
    """A non-empty list of strings (a string may list them, comma-separated)."""
    items = as_list(key, value)
    if isinstance(value, str):
        items = [v.strip() for v in value.split(",") if v.strip()]
    return [str(v) for v in items]


def int_list(key: str, value: Any, low: int) -> list[int]:
    """A non-empty list of integers >= ``low`` (a string may list them, comma-separated)."""
    if isinstance(value, str):
        value = [v for v in value.split(",") if v.strip()]
    items = as_list(key, value)
    out = []
    for v in items:
        try:
            iv = int(v)
        except (TypeError, ValueError) as err:
            raise ConfigError(f"spec key {key!r}: {v!r} is not an integer") from err
        if iv < low or (isinstance(v, float) and not v.is_integer()):
            raise ConfigError(f"spec key {key!r}: {v!r} must be an integer >= {low}")
        out.append(iv)
    return out


def float_list(key: str, value: Any) -> list[float]:
    """A non-empty list of numbers (a string may list them, comma-separated)."""
    if isinstance(value, str):
        value = [v for v in value.split(",") if v.strip()]
    try:
        return [float(v) for v in as_list(key, value)]
    except (TypeError, ValueError) as err:
        raise ConfigError(f"spec key {key!r} must be a list of numbers") from err


def device(value: Any) -> str:
    """``device``: auto, cpu, cuda or cuda:N (checked for form here; availability is checked
    on the worker, which may have a GPU the driver lacks)."""
    text = str(value)
    if text in ("auto", "cpu", "cuda") or (text.startswith("cuda:") and text[5:].isdigit()):
        return text
    raise ConfigError(f"spec key 'device'={value!r} must be auto, cpu, cuda or cuda:N")


def resources(value: Any) -> dict[str, float]:
    """``resources``: {cpu: c, gpu: g} per trial; c > 0, g ≥ 0 (fractions pack trials)."""
    if value is None:
        return {"cpu": 1.0}
    if not isinstance(value, Mapping) or set(value) - {"cpu", "gpu"}:
        raise ConfigError(f"spec key 'resources'={value!r} must be a mapping with keys cpu "
                          "and/or gpu, e.g. {cpu: 1, gpu: 0.25}")
    out: dict[str, float] = {}
    for key, low_ok in (("cpu", False), ("gpu", True)):
        if key not in value:
            continue
        v = value[key]
        if (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
                or v < 0 or (v == 0 and not low_ok)):
            bound = ">= 0" if low_ok else "> 0"
            raise ConfigError(f"spec key 'resources.{key}'={v!r} must be a number {bound}")
        out[key] = float(v)
    out.setdefault("cpu", 1.0)
    return out


def py_modules(value: Any) -> tuple[str, ...]:
    """``py_modules``: paths of the user's code for every worker (a ``.py`` file, a package
    directory or a ``.whl``), resolved (a spec file's relative to its directory, others to
    the current one) and checked to exist."""
    if value is None:
        return ()
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not all(isinstance(p, str) and p for p in items):
        raise ConfigError(f"spec key 'py_modules'={value!r} must be a list of paths, e.g. "
                          "[./myrobot.py, ./mypkg]")
    out: list[str] = []
    for item in items:
        path = Path(item).expanduser().resolve()
        if not path.exists():
            raise ConfigError(f"spec key 'py_modules': {item} does not exist (a spec's paths "
                              "are read from its directory, --py-modules' from the current one)")
        if not (path.is_dir() or path.suffix in (".py", ".whl")):
            raise ConfigError(f"spec key 'py_modules': {item} must be a .py file, a package "
                              "directory or a .whl")
        if str(path) not in out:
            out.append(str(path))
    return tuple(out)


def references(value: Any, envs: Sequence[str], narrowed: bool = False
                ) -> dict[str, dict[str, float]]:
    """``references:`` → {env: {random?, delay_free?}} over the spec's envs.

    ``{random: R, delay_free: D}`` (either key alone) applies to every env; ``{ENV: {...}}``
    to the envs named, each one of the spec's (with ``envs`` narrowed on the command line,
    the entries of the envs left out are dropped). Values are finite numbers, the two ends
    different. ``delay_free: measure`` is refused (no delay-free run is trained for it yet).
    """
    if value is None:
        return {}
    if not isinstance(value, Mapping) or not value:
        raise ConfigError("spec key 'references' must be a mapping: {random: R, delay_free: D} "
                          "or {ENV: {random: R, delay_free: D}, ...}")
    from adrl.sweep.scale import ENDS

    sections: dict[str, tuple[str, Any]] = {}
    if set(value) <= set(ENDS):
        sections = {env: ("references", value) for env in envs}
    else:
        flat = sorted(str(k) for k in set(value) & set(ENDS))
        if flat:
            raise ConfigError(f"spec key 'references.{flat[0]}': mixes the one-for-all form "
                              "{random, delay_free} with per-env entries; use one of the two")
        for env, section in value.items():
            if env not in envs:
                if narrowed:
                    continue
                raise ConfigError(f"spec key 'references.{env}': not one of the spec's envs "
                                  f"{list(envs)} (nor random / delay_free)")
            sections[str(env)] = (f"references.{env}", section)
    out: dict[str, dict[str, float]] = {}
    for env, (where, section) in sections.items():
        if not isinstance(section, Mapping) or not section:
            raise ConfigError(f"spec key '{where}' must be a mapping with random and/or "
                              "delay_free")
        bad = sorted(str(k) for k in set(section) - set(ENDS))
        if bad:
            raise ConfigError(f"spec key '{where}.{bad[0]}' is unknown; allowed {list(ENDS)}")
        ends: dict[str, float] = {}
        for end in ENDS:
            if end not in section:
                continue
            v = section[end]
            if end == "delay_free" and v == "measure":
                raise ConfigError(
                    f"spec key '{where}.delay_free'=measure is not supported yet: give the "
                    "delay-free return as a number (e.g. the final return of adrl train "
                    "--algo sac / dqn, which run at Δ=0), or list that algorithm under "
                    "'algos' so the report normalizes by this sweep's own runs")
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"spec key '{where}.{end}'={v!r} must be a finite number "
                                  "(a return)")
            ends[end] = float(v)
        if len(ends) == 2 and ends["random"] == ends["delay_free"]:
            raise ConfigError(f"spec key '{where}': random and delay_free are both "
                              f"{ends['random']:g}; they span no scale")
        out[env] = ends
    return out
