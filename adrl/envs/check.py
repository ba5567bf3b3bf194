"""``check_env``: what adrl checks of an env before any compute, and the env's fingerprint.

A result is a pure function of (spec, seeds), so an env must be a pure function of its seed:
two fresh instances reset with the same seed and given the same actions must produce the same
trajectory, bit for bit, and a second seeded reset must start that trajectory again. An env
that draws from the global ``np.random`` (or ``random``), or that keeps state across resets,
fails, and is refused with the step and field where the two runs parted.

The same check gives the env's *fingerprint*: a hash of that trajectory and of the code that
made it (the module's version and its files' hash). It goes into a sweep's identity for a
user's env, so a resume after the env's code changed is refused instead of mixing two envs'
results in one table.

Also refused here (each in one line naming the env and the cure): everything
:func:`adrl.envs.make.base_env` refuses (spaces, bounds, constructor arguments, imports), and
an env with no episode end (no ``max_episode_steps`` and a random episode past
:data:`EPISODE_CAP` steps). Gymnasium's env-checker warnings are collected once, here, and
returned for the caller to show.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.metadata
import sys
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from adrl.envs.make import LOCAL_ENVS, _entry_module, base_env, env_spaces, split_env_id
from adrl.errors import ConfigError
from adrl.spaces import EnvSpaces

# The determinism check: seed, steps, and the steps replayed after the second seeded reset.
CHECK_SEED = 12345
CHECK_STEPS = 100
REPLAY_STEPS = 10
# The longest episode adrl runs: an env without max_episode_steps whose random episode runs
# past it is refused, and an evaluation episode is cut there (adrl.trial.loop).
EPISODE_CAP = 10_000
# Modules whose envs are not the user's: their code is pinned by the installed versions,
# which every sweep's provenance records already.
_BUILTIN = ("gymnasium.", "adrl.")
_FRESH = f"two fresh instances reset with seed={CHECK_SEED} and given the same actions"
_AGAIN = f"a second reset(seed={CHECK_SEED}) of the same instance and its first run"
_CURE = ("draw every random number from self.np_random after super().reset(seed=seed), never "
         "from np.random or random, and set all of the episode's state in reset()")


@dataclass(frozen=True)
class EnvCheck:
    """What :func:`check_env` found.

    Attributes:
        env: the env as named (``myrobot:MyPoint-v0``).
        spaces: its spaces (one-hot encoding), probed with its arguments.
        fingerprint: 16 hex digits: the hash of the check's trajectory and of ``code``.
        code: what made it: ``"myrobot 1.0 sha256:1a2b3c4d5e6f"`` (a user's module: its
            version, or ``-``, and its files' hash), ``"gymnasium 1.4.0"`` or ``"adrl 0.1.0"``.
        user: a user's env (not an adrl toy, not one of gymnasium's own).
        warnings: gymnasium's env-checker warnings, each once.
    """

    env: str
    spaces: EnvSpaces
    fingerprint: str
    code: str
    user: bool
    warnings: tuple[str, ...] = ()


def is_user_env(env: str) -> bool:
    """Whether ``env`` is a user's env: ``module:EnvId``, or an id whose entry point lives
    outside gymnasium and adrl (a plugin's, or one a user module registered)."""
    if env in LOCAL_ENVS:
        return False
    module, name = split_env_id(env)
    if module is not None:
        return True
    spec = gym.registry.get(name)
    return spec is None or not (_entry_module(spec) + ".").startswith(_BUILTIN)


def check_env(env: str, env_kwargs: Mapping[str, Any] | None = None) -> EnvCheck:
    """Check ``env`` built with ``env_kwargs`` (cached per both; see the module docs).

    Raises:
        ConfigError: one line naming the env, what failed and the cure.
    """
    return _check(env, tuple(sorted((env_kwargs or {}).items())))


@lru_cache(maxsize=64)
def _check(env: str, items: tuple[tuple[str, Any], ...]) -> EnvCheck:
    kwargs = dict(items)
    spaces = env_spaces(env, "onehot", kwargs)  # spaces, bounds, arguments, imports
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        first = base_env(env, kwargs, checker=True)
        second = base_env(env, kwargs)
        try:
            digest = _same_trajectories(env, first, second)
            _ends(env, first)
        except ConfigError:
            raise
        except Exception as err:  # the env's own error in reset or step: one line, not a trace
            raise ConfigError(f"env={env!r} raised {type(err).__name__} while adrl checked it "
                              f"(seeded resets and {CHECK_STEPS} random steps): {err}") from None
        finally:
            first.close()
            second.close()
    code = code_identity(env)
    fingerprint = hashlib.sha256(f"{digest}|{code}".encode()).hexdigest()[:16]
    return EnvCheck(env=env, spaces=spaces, fingerprint=fingerprint, code=code,
                    user=is_user_env(env), warnings=_checker_warnings(caught))


def _checker_warnings(caught: list[warnings.WarningMessage]) -> tuple[str, ...]:
    """The env checker's warnings, each once, without colour codes; gymnasium's "out of date"
    notice for the paper's -v4 ids is dropped (adrl runs them on purpose)."""
    out: dict[str, None] = {}
    for w in caught:
        text = str(w.message).replace("\x1b[33m", "").replace("\x1b[0m", "").strip()
        if "out of date" in text or not text.startswith("WARN:"):
            continue
        out[text.removeprefix("WARN:").strip()] = None
    return tuple(out)


def _actions(env: gym.Env[Any, Any], n: int) -> list[Any]:
    """``n`` actions drawn from a copy of the env's action space seeded with CHECK_SEED (the
    env's own space is left alone)."""
    import copy

    space = copy.deepcopy(env.action_space)
    space.seed(CHECK_SEED)
    return [space.sample() for _ in range(n)]


def _same_trajectories(env_id: str, a: gym.Env[Any, Any], b: gym.Env[Any, Any]) -> str:
    """Run ``a`` and ``b`` side by side from reset(seed=CHECK_SEED) on the same actions for
    CHECK_STEPS steps (unseeded resets at episode ends), then reset ``a`` with the seed again
    and replay the first steps; returns the hash of ``a``'s trajectory.

    Raises:
        ConfigError: the first step and field at which the two runs differ.
    """
    actions = _actions(a, CHECK_STEPS)
    h = hashlib.sha256()
    record: list[tuple[Any, ...]] = []
    obs_a, _ = a.reset(seed=CHECK_SEED)
    obs_b, _ = b.reset(seed=CHECK_SEED)
    _compare(env_id, "the reset observation", obs_a, obs_b, _FRESH)
    h.update(_bytes(obs_a))
    start = obs_a
    for t, action in enumerate(actions):
        out_a, out_b = a.step(action), b.step(action)
        for name, i in (("observation", 0), ("reward", 1), ("terminated", 2), ("truncated", 3)):
            _compare(env_id, f"step {t + 1} {name}", out_a[i], out_b[i], _FRESH)
            h.update(_bytes(out_a[i]))
        record.append(out_a[:4])
        if out_a[2] or out_a[3]:
            obs_a, _ = a.reset()
            obs_b, _ = b.reset()
            _compare(env_id, f"reset after step {t + 1}", obs_a, obs_b, _FRESH)
            h.update(_bytes(obs_a))
    again, _ = a.reset(seed=CHECK_SEED)
    _compare(env_id, "the reset observation", again, start, _AGAIN)
    for t, action in enumerate(actions[:REPLAY_STEPS]):
        out = a.step(action)
        for name, i in (("observation", 0), ("reward", 1), ("terminated", 2), ("truncated", 3)):
            _compare(env_id, f"step {t + 1} {name}", out[i], record[t][i], _AGAIN)
        if out[2] or out[3]:
            break
    return h.hexdigest()


def _bytes(value: Any) -> bytes:
    arr = np.asarray(value)
    return f"{arr.dtype.str}{arr.shape}".encode() + arr.tobytes()


def _compare(env_id: str, where: str, x: Any, y: Any, runs: str) -> None:
    """Bit-for-bit equality of two values of one field, or a ConfigError naming where."""
    ax, ay = np.asarray(x), np.asarray(y)
    if ax.shape == ay.shape and ax.dtype == ay.dtype and ax.tobytes() == ay.tobytes():
        return
    if ax.shape != ay.shape:
        detail = f"shapes {ax.shape} vs {ay.shape}"
    else:
        flat_x, flat_y = ax.reshape(-1), ay.reshape(-1)
        i = int(np.flatnonzero(flat_x != flat_y)[0]) if (flat_x != flat_y).any() else 0
        field = f"[{i}]" if ax.size > 1 else ""
        detail = f"{field} {flat_x[i].item()!r} vs {flat_y[i].item()!r}".strip()
    raise ConfigError(f"env={env_id!r} is not reproducible: {runs} part at {where} "
                      f"({detail}); {_CURE}")


def _ends(env_id: str, env: gym.Env[Any, Any]) -> None:
    """Refuse an env without a time limit whose random episode runs past EPISODE_CAP steps.

    Toys end by their horizon; gymnasium's TimeLimit (``max_episode_steps``) ends the rest.
    """
    if env_id in LOCAL_ENVS or getattr(env.spec, "max_episode_steps", None) is not None:
        return
    actions = _actions(env, 64)
    env.reset(seed=CHECK_SEED)
    for t in range(EPISODE_CAP):
        _, _, terminated, truncated, _ = env.step(actions[t % len(actions)])
        if terminated or truncated:
            return
    raise ConfigError(
        f"env={env_id!r} has no max_episode_steps and a random episode ran {EPISODE_CAP} steps "
        "without ending; register it with gymnasium.register(..., max_episode_steps=N), or "
        "pass --env-kwargs max_episode_steps=N (the spec's env_kwargs)")


def code_identity(env: str) -> str:
    """What made ``env``: a user module's name, version (or ``-``) and files' hash; else the
    installed gymnasium's or adrl's version."""
    if env in LOCAL_ENVS:
        return f"adrl {_version('adrl')}"
    module, name = split_env_id(env)
    spec = gym.registry.get(name)
    entry = _entry_module(spec) if spec is not None else ""
    if module is None and (entry + ".").startswith(_BUILTIN):
        return f"gymnasium {gym.__version__}"
    top = (module or entry or name).split(".")[0]
    mod = sys.modules.get(top)
    if mod is None:
        try:
            mod = importlib.import_module(top)
        except Exception:  # an entry point with no importable top module: hash nothing
            mod = None
    version = _version(top) or str(getattr(mod, "__version__", "") or "-")
    return f"{top} {version} sha256:{_files_hash(mod)}"


def _version(distribution: str) -> str:
    try:
        return importlib.metadata.version(distribution)
    except importlib.metadata.PackageNotFoundError:
        return ""


def _files_hash(module: Any) -> str:
    """12 hex digits over a module's file, or over a package's ``*.py`` files (sorted by
    relative path); "-" when it has none."""
    if module is None:
        return "-"
    paths: list[Path]
    root: Path
    if getattr(module, "__path__", None):  # a package
        root = Path(next(iter(module.__path__)))
        paths = sorted(root.rglob("*.py"))
    elif getattr(module, "__file__", None):
        root = Path(module.__file__).parent
        paths = [Path(module.__file__)]
    else:
        return "-"
    h = hashlib.sha256()
    for path in paths:
        h.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:12]
