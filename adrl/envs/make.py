"""``make_env``: the standard delayed stack ObservationDelay ∘ ActionNoise ∘ gymnasium env.

An env is named in one of three ways (the same string in the CLI, a spec's ``envs:`` and
``adrl train``, and the env's name in tables and reports):

- an adrl toy id (``toy-tradeoff``), built directly;
- a gymnasium id (``Ant-v4``, ``ALE/Pong-v5``) that some imported package registered;
- gymnasium's ``module:EnvId`` (``myrobot:MyPoint-v0``): ``module`` is imported first, and
  registers ``EnvId`` with ``gymnasium.register`` as it is imported.

:func:`base_env` builds the env and refuses, before any compute, what adrl cannot run: spaces
other than Box or Discrete, a Box action without finite bounds, a constructor that refuses its
arguments. Each refusal is one :class:`~adrl.errors.ConfigError` line naming the env and the
cure. A ``Discrete(n, start=s)`` action with s ≠ 0 is supported: :class:`ZeroBasedAction`
gives the agents 0..n-1 and the env s..s+n-1.
"""

from __future__ import annotations

import importlib
import re
import sys
import warnings
from collections.abc import Mapping
from functools import lru_cache
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from adrl.envs.delay import ObservationDelay, RandomDelay
from adrl.envs.noise import ActionNoise
from adrl.errors import ConfigError, EnvUnavailableError
from adrl.spaces import EnvSpaces

# adrl's own envs (the tabular toy MDPs), by id → "module:callable". They need no gymnasium
# registration; make_env resolves them first.
LOCAL_ENVS: dict[str, str] = {
    "toy-deterministic": "adrl.tabular.toys:DeterministicToy",
    "toy-stochastic": "adrl.tabular.toys:StochasticToy",
    "toy-tradeoff": "adrl.tabular.toys:TradeoffToy",
}

# What flattens each unsupported observation space into one adrl reads (a Box).
_FLATTENABLE = (spaces.Dict, spaces.Tuple, spaces.MultiBinary, spaces.MultiDiscrete)


def split_env_id(env: str) -> tuple[str | None, str]:
    """``"myrobot:MyPoint-v0"`` → ``("myrobot", "MyPoint-v0")``; a plain id → ``(None, id)``."""
    module, sep, name = env.rpartition(":")
    return (module, name) if sep else (None, env)


def import_env_module(env: str) -> None:
    """Import the module of a ``module:EnvId`` name (nothing for a plain id).

    Raises:
        ConfigError: the module cannot be imported, naming the cure (PYTHONPATH, an install,
            or ``py_modules`` for the workers of a cluster).
    """
    module, _ = split_env_id(env)
    if module is None:
        return
    try:
        importlib.import_module(module)
    except ModuleNotFoundError as err:
        if err.name and (module == err.name or module.startswith(err.name + ".")):
            raise ConfigError(
                f"env={env!r}: cannot import module {module!r}; run from the directory that "
                f"holds it with PYTHONPATH=., pip install it, or ship it with py_modules"
            ) from None
        raise ConfigError(f"env={env!r}: module {module!r} fails to import: {err}") from None
    except Exception as err:  # the module's own error at import time
        raise ConfigError(f"env={env!r}: module {module!r} raised on import: "
                          f"{type(err).__name__}: {err}") from None


def _not_registered(env: str) -> ConfigError:
    module, name = split_env_id(env)
    if module is not None:
        mine = sorted(i for i, s in gym.registry.items() if _entry_module(s) == module
                      or _entry_module(s).startswith(module + "."))
        return ConfigError(f"env={env!r}: module {module!r} registers no {name!r}"
                           + (f"; it registers {mine}" if mine else
                              " (it registers no env at all: call gymnasium.register there)"))
    where = _registering_file(name)
    hint = (f"; {where.name} registers it: write --env {where.stem}:{name}" if where else
            f"; if a module of yours registers it, write module:Id (e.g. mymodule:{name})")
    return ConfigError(f"env={env!r} is not a gymnasium id nor one of adrl's toys "
                       f"{sorted(LOCAL_ENVS)}{hint}")


def _entry_module(spec: Any) -> str:
    """The module an env spec's entry point lives in ("" when unknown)."""
    entry = spec.entry_point
    if isinstance(entry, str):
        return entry.partition(":")[0]
    return str(getattr(entry, "__module__", "") or "")


def _registering_file(env_id: str) -> Path | None:
    """A top-level module in the current directory (or on PYTHONPATH) whose text registers
    ``env_id``, for the hint; None when there is none. Reads at most 200 files of ≤ 1 MB."""
    pattern = re.compile(r"""["']""" + re.escape(env_id) + r"""["']""")
    dirs = [Path.cwd()] + [Path(p) for p in sys.path if p and Path(p).is_dir()
                           and "site-packages" not in p and not p.startswith(sys.prefix)]
    seen = 0
    for d in dict.fromkeys(dirs):
        for path in sorted(d.glob("*.py")):
            seen += 1
            if seen > 200:
                return None
            try:
                if path.stat().st_size < 1 << 20 and pattern.search(path.read_text("utf-8")):
                    return path
            except (OSError, UnicodeDecodeError):
                continue
    return None


def _gym_make(env_id: str, *, checker: bool = False, **kwargs: Any) -> gym.Env[Any, Any]:
    """Build the bare env (no adrl wrapper): a toy, a gymnasium id or ``module:EnvId``.

    ``checker``: keep gymnasium's passive env checker, whose warnings (on the first reset and
    step) :func:`adrl.envs.check.check_env` collects once; trials build without it.
    """
    try:
        if env_id in LOCAL_ENVS:
            module, name = LOCAL_ENVS[env_id].split(":")
            factory = getattr(importlib.import_module(module), name)
            env: gym.Env[Any, Any] = factory(**kwargs)
            return env
        import_env_module(env_id)
        _, name = split_env_id(env_id)
        if name not in gym.registry:
            raise _not_registered(env_id)
        with warnings.catch_warnings():
            if not checker:  # (check_env records the warnings itself, and keeps the checker's)
                warnings.simplefilter("ignore")  # v4 ids warn "out of date": the paper's ids
            return gym.make(name, disable_env_checker=not checker, **kwargs)
    except ConfigError:
        raise
    except ImportError as err:
        # e.g. Pusher-v4, whose XML needs mujoco<3; name the id that runs here instead.
        base = env_id.rsplit("-v", 1)[0]
        alternative = f"{base}-v5" if f"{base}-v5" in gym.registry else "another version"
        raise EnvUnavailableError(
            f"env={env_id!r} cannot run with this installation ({err}); use {alternative!r}"
        ) from err
    except Exception as err:  # the constructor's own TypeError / ValueError / assertion
        why = f"{type(err).__name__}: " + re.sub(r" was raised from the environment creator .*",
                                                  "", str(err))
        if kwargs:
            raise ConfigError(f"env={env_id!r}: env_kwargs {dict(kwargs)} rejected by its "
                              f"constructor ({why})") from None
        raise ConfigError(f"env={env_id!r} cannot be built without arguments ({why}); give "
                          "them with --env-kwargs NAME=VALUE (the spec's env_kwargs)") from None


class ZeroBasedAction(gym.ActionWrapper[Any, Any, Any]):
    """A ``Discrete(n, start=s)`` action space seen as ``Discrete(n)``: the agent's a ∈ 0..n-1
    is run as a + s, so every encoding, replay row and network output stays 0-based."""

    def __init__(self, env: gym.Env[Any, Any]):
        super().__init__(env)
        space = env.action_space
        assert isinstance(space, spaces.Discrete)
        self._start = int(space.start)
        self.action_space = spaces.Discrete(int(space.n))

    def action(self, action: Any) -> Any:
        return np.int64(int(action) + self._start)


def check_spaces(env_id: str, env: gym.Env[Any, Any]) -> None:
    """Refuse spaces adrl cannot run, in one line naming the env and the cure.

    Raises:
        ConfigError: an observation space that is not Box or Discrete (naming
            ``gymnasium.wrappers.FlattenObservation`` where it applies), an action space that
            is not Box or Discrete, or a Box action with a non-finite bound.
    """
    obs, act = env.observation_space, env.action_space
    if not isinstance(obs, (spaces.Box, spaces.Discrete)):
        cure = ("wrap it with gymnasium.wrappers.FlattenObservation (in your entry point, or "
                "gymnasium.register(..., additional_wrappers=...))"
                if isinstance(obs, _FLATTENABLE) else "encode it as a Box in your env")
        raise ConfigError(f"env={env_id!r}: observation space {obs} is not supported (adrl "
                          f"reads Box or Discrete observations); {cure}")
    if not isinstance(act, (spaces.Box, spaces.Discrete)):
        raise ConfigError(f"env={env_id!r}: action space {act} is not supported (adrl's agents "
                          "take one Box or one Discrete action); expose the action as a Box, or "
                          "as one Discrete over the combinations, in your env")
    if isinstance(act, spaces.Box) and not (np.isfinite(act.low).all()
                                            and np.isfinite(act.high).all()):
        raise ConfigError(f"env={env_id!r}: action space {act} has non-finite bounds; declare "
                          "finite low and high in your env (the agents squash their actions "
                          "into them, and the action noise draws uniformly between them)")


def base_env(env_id: str, env_kwargs: Mapping[str, Any] | None = None, *,
             checker: bool = False) -> gym.Env[Any, Any]:
    """The bare env, its spaces checked (:func:`check_spaces`), a Discrete action's start
    offset undone (:class:`ZeroBasedAction`).

    Raises:
        ConfigError: see :func:`import_env_module`, :func:`check_spaces`; an unknown id; a
            constructor that refuses ``env_kwargs``.
    """
    env = _gym_make(env_id, checker=checker, **dict(env_kwargs or {}))
    try:
        check_spaces(env_id, env)
    except ConfigError:
        env.close()
        raise
    act = env.action_space
    if isinstance(act, spaces.Discrete) and int(act.start) != 0:
        env = ZeroBasedAction(env)
    return env


def make_env(
    env_id: str,
    *,
    delay: int,
    noise_p: float = 0.0,
    seed: int | None = None,
    random_delay: bool = False,
    action_encoding: str = "onehot",
    **env_kwargs: Any,
) -> ObservationDelay:
    """Build ObservationDelay(ActionNoise(gymnasium env)) and reset it once with ``seed``.

    Args:
        env_id: an adrl toy id, a gymnasium id (MuJoCo ``-v4`` and ``-v5``, classic control,
            ...) or ``module:EnvId`` (module docs).
        delay: observation delay Δ ≥ 0 (the maximum delay when ``random_delay``).
        noise_p: probability that the executed action is replaced by a uniform one.
        seed: seeds the first reset of the env, the noise and the delay draws.
        random_delay: use :class:`RandomDelay` (Δ with prob. 0.9, else uniform in [1, Δ]).
        action_encoding: "onehot" or "index" (Discrete actions; see :mod:`adrl.envs.delay`).
        **env_kwargs: passed to the env's constructor (``gym.make``).

    Returns:
        The outermost wrapper; its observations are augmented states (S + Δ·A,) float32.
    """
    base = base_env(env_id, env_kwargs)
    noisy = ActionNoise(base, noise_p)
    env: ObservationDelay = (
        RandomDelay(noisy, delay, action_encoding=action_encoding) if random_delay
        else ObservationDelay(noisy, delay, action_encoding)
    )
    env.reset(seed=seed)
    env.action_space.seed(seed)
    return env


def env_spaces(env_id: str, action_encoding: str = "onehot",
               env_kwargs: Mapping[str, Any] | None = None) -> EnvSpaces:
    """Probe an env, built with its constructor's ``env_kwargs``, for its spaces (cached per
    (id, encoding, arguments): an env's spaces may depend on its arguments).

    Raises:
        ConfigError: the env can't be made (see :func:`base_env`), or ``action_encoding`` is
            unknown or "index" for an env without Discrete actions.
    """
    items = tuple(sorted((env_kwargs or {}).items()))
    return _env_spaces(env_id, action_encoding, items)


@lru_cache(maxsize=64)
def _env_spaces(env_id: str, action_encoding: str, kwargs: tuple[tuple[str, Any], ...]
                ) -> EnvSpaces:
    base = base_env(env_id, dict(kwargs))
    try:
        env = ObservationDelay(base, 0, action_encoding)
    except ConfigError:
        base.close()
        raise
    try:
        act = env.action_space
        discrete = isinstance(act, spaces.Discrete)
        if isinstance(act, spaces.Discrete):
            low = np.zeros(env.action_dim, np.float32)
            high = (np.full(1, int(act.n) - 1, np.float32) if action_encoding == "index"
                    else np.ones(env.action_dim, np.float32))
        else:
            assert isinstance(act, spaces.Box)
            low, high = act.low.reshape(-1), act.high.reshape(-1)
        return EnvSpaces(
            state_dim=env.state_dim,
            action_dim=env.action_dim,
            discrete=discrete,
            n_actions=int(act.n) if isinstance(act, spaces.Discrete) else 0,
            action_low=low.astype(np.float32),
            action_high=high.astype(np.float32),
            action_encoding=action_encoding,
        )
    finally:
        env.close()
