"""Frozen, validated trial configuration.

Everything a trial needs is checked once, here, at construction: a bad value raises
:class:`~adrl.errors.ConfigError` with one line naming the field and the allowed range, before
any compute starts. Code below this layer does not re-validate.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from adrl.algos import ALGOS, BEHAVIORS
from adrl.errors import ConfigError, int_at_least
from adrl.spaces import ACTION_ENCODINGS

# How the env delays observations (adrl.envs.RandomDelay: Δ with probability 0.9, else uniform
# in [1, Δ], the paper's stochastic-delay setting after BPQL).
DELAY_KINDS = ("constant", "random")


def hyperparams_for(algo: str, overrides: Mapping[str, Any]) -> Any:
    """Build the algorithm's frozen ``Hyperparams`` from defaults plus ``overrides``.

    Raises:
        ConfigError: unknown algo, unknown hyper-parameter name, or a value out of range.
    """
    spec = ALGOS.get(algo)
    if spec is None:
        raise ConfigError(f"algo={algo!r} is unknown; choose one of {sorted(ALGOS)}")
    cls = spec.load().Hyperparams
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ConfigError(
            f"hyper-parameter {unknown[0]!r} is not one of {algo}'s: {sorted(names)}"
        )
    try:
        return cls(**overrides)
    except TypeError as err:
        raise ConfigError(f"{algo} hyper-parameters: {err}") from err


def options_for(algo: str) -> Any:
    """The registry entry's variant options as its module's frozen ``Options`` (None when the
    module declares no ``Options``); see :attr:`adrl.algos.AlgoSpec.options`.

    Raises:
        ConfigError: unknown algo, an option the module does not declare, or a value its
            ``Options`` refuses (naming ``options.<field>``).
    """
    spec = ALGOS.get(algo)
    if spec is None:
        raise ConfigError(f"algo={algo!r} is unknown; choose one of {sorted(ALGOS)}")
    cls = getattr(spec.load(), "Options", None)
    if cls is None:
        if spec.options:
            raise ConfigError(f"algo={algo}: options.{sorted(spec.options)[0]} is set, but "
                              f"{spec.module} declares no Options")
        return None
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(spec.options) - names)
    if unknown:
        raise ConfigError(f"algo={algo}: options.{unknown[0]} is not one of {spec.module}'s "
                          f"Options {sorted(names)}")
    try:
        return cls(**spec.options)
    except ConfigError as err:
        raise ConfigError(f"algo={algo}: {err}") from err


def parse_overrides(algo: str, items: Sequence[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings → typed hyper-parameter overrides (types from the defaults).

    Raises:
        ConfigError: malformed item, unknown key, or a value of the wrong type.
    """
    if algo not in ALGOS:
        raise ConfigError(f"algo={algo!r} is unknown; choose one of {sorted(ALGOS)}")
    fields = {f.name: f for f in dataclasses.fields(ALGOS[algo].load().Hyperparams)}
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ConfigError(f"--set {item!r} must look like KEY=VALUE")
        if key not in fields:
            raise ConfigError(f"--set {key}: not one of {algo}'s hyper-parameters {sorted(fields)}")
        f = fields[key]
        default = f.default if f.default is not dataclasses.MISSING else None
        out[key] = _coerce(key, raw, default)
    return out


def _coerce(key: str, raw: str, default: Any) -> Any:
    try:
        if isinstance(default, bool):
            if raw.lower() not in ("true", "false", "1", "0"):
                raise ValueError(raw)
            return raw.lower() in ("true", "1")
        if isinstance(default, int):
            return int(float(raw)) if float(raw).is_integer() else int(raw)
        if isinstance(default, float):
            return float(raw)
        if isinstance(default, tuple):
            return tuple(int(v) for v in raw.split(",") if v)
    except ValueError as err:
        raise ConfigError(f"--set {key}={raw!r} must be of type {type(default).__name__}") from err
    return raw


@dataclass(frozen=True)
class TrialConfig:
    """One trial: algorithm, task, delays, budget and hyper-parameters.

    Attributes:
        algo: an ``--algo`` name from :data:`adrl.algos.ALGOS`.
        env: an adrl toy id, a gymnasium id, or ``module:EnvId`` (gymnasium's syntax: the
            module is imported first and registers the id).
        delay: observation delay Δ ≥ 0 the task is defined with. Delay-free algorithms run
            with Δ forced to 0 (see :attr:`effective_delay`) but keep the task's Δ here.
        aux_delay: Δτ, required by AD algorithms (0 ≤ Δτ < Δ), None for the others.
        noise: action-noise probability p ∈ [0, 1].
        seed: seeds everything (env resets, noise, agent, replay sampling).
        total_steps: environment steps of training.
        eval_interval: env steps between evaluations (the last step is always evaluated).
        eval_episodes: episodes per evaluation.
        behavior: "paper" (act by the paper's conservative two-policy rule, using x^τ_t) or
            "delayed" (act with the Δ-delayed policy alone, as a truly delayed agent must);
            None (the default) resolves to the algorithm's own default,
            :attr:`adrl.algos.AlgoSpec.behavior` ("delayed" for ad-sac, "paper" for the
            others), so a built config always holds one of the two.
        eval_sample: evaluate with sampled instead of deterministic actions.
        torch_threads: torch intra-op threads (1: two threads per trial are 3–30× slower when
            the other core is busy).
        hparams: the algorithm's resolved ``Hyperparams`` (defaults + overrides), frozen.
        env_kwargs: keyword arguments of the env's constructor (``gym.make``), e.g. a toy's
            ``{"q": 0.3}``; checked by building the env once.
        train_delay: "constant" (every state arrives Δ steps late) or "random" (the agent
            acts on the freshest arrived state; it still learns from the replay's Δ views).
        eval_delay: "constant", or "random": every evaluation also runs under random delays
            (same start states), stored beside the constant-delay returns.
        action_encoding: how a Discrete action fills its slots of the augmented state:
            "onehot" (n slots, the default) or "index" (one slot holding the index, as the
            AD-RL reference code does; Discrete actions only). See docs/dqn.md.
        options: the algorithm's variant options (:func:`options_for`), set from the
            registry, never by the caller: an instance of its module's ``Options``, or None.
    """

    algo: str
    env: str
    delay: int
    seed: int
    total_steps: int
    aux_delay: int | None = None
    noise: float = 0.0
    eval_interval: int = 5000
    eval_episodes: int = 5
    behavior: str | None = None
    eval_sample: bool = False
    torch_threads: int = 1
    hparams: Any = field(default=None, compare=True)
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    train_delay: str = "constant"
    eval_delay: str = "constant"
    action_encoding: str = "onehot"
    options: Any = field(default=None, init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        from adrl.envs import check_env

        spec = ALGOS.get(self.algo)
        if spec is None:
            raise ConfigError(f"algo={self.algo!r} is unknown; choose one of {sorted(ALGOS)}")
        int_at_least("delay", self.delay, 0)
        int_at_least("seed", self.seed, 0)
        int_at_least("total_steps", self.total_steps, 1)
        int_at_least("eval_interval", self.eval_interval, 1)
        int_at_least("eval_episodes", self.eval_episodes, 1)
        int_at_least("torch_threads", self.torch_threads, 1)
        if not isinstance(self.noise, (int, float)) or not 0.0 <= self.noise <= 1.0:
            raise ConfigError(f"noise={self.noise} must be in [0, 1]")
        if self.behavior is None:
            object.__setattr__(self, "behavior", spec.behavior)
        if self.behavior not in BEHAVIORS:
            raise ConfigError(f"behavior={self.behavior!r} must be one of {list(BEHAVIORS)}")
        for name in ("train_delay", "eval_delay"):
            value = getattr(self, name)
            if value not in DELAY_KINDS:
                raise ConfigError(f"{name}={value!r} must be one of {list(DELAY_KINDS)}")
            if value == "random" and (spec.delay_free or self.delay < 1):
                raise ConfigError(f"{name}=random needs a delayed task (delay >= 1) and an "
                                  f"algorithm that acts with the delay; algo={self.algo}, "
                                  f"delay={self.delay}")
        if self.train_delay == "random" and spec.tabular:
            raise ConfigError(f"train_delay=random: algo={self.algo} is tabular and learns from "
                              "the views it acts on; use a torch agent (they learn from the "
                              "replay's Δ views) or evaluate with eval_delay=random")
        if spec.uses_aux_delay:
            if self.aux_delay is None:
                raise ConfigError(f"aux_delay is required by algo={self.algo}")
            int_at_least("aux_delay", self.aux_delay, 0)
            if self.aux_delay >= self.delay:
                raise ConfigError(f"aux_delay={self.aux_delay} must be < delay={self.delay}")
        elif self.aux_delay is not None:
            raise ConfigError(
                f"aux_delay={self.aux_delay} is only used by AD algorithms; "
                f"algo={self.algo} takes none"
            )
        if self.action_encoding not in ACTION_ENCODINGS:
            raise ConfigError(f"action_encoding={self.action_encoding!r} must be one of "
                              f"{list(ACTION_ENCODINGS)}")
        # The arguments first: an env's spaces may depend on them, and a constructor that
        # requires one cannot even be probed without it.
        object.__setattr__(self, "env_kwargs", check_env_kwargs(self.env, self.env_kwargs))
        # Spaces, episode end and seeding, once per (env, arguments) and process: a bad env is
        # refused here, before any compute (adrl.envs.check).
        spaces = check_env(self.env, self.env_kwargs).spaces
        if self.action_encoding == "index" and not spaces.discrete:
            raise ConfigError(f"action_encoding=index needs Discrete actions; env={self.env} "
                              "has continuous actions (use onehot, which flattens them)")
        kind = "discrete" if spaces.discrete else "continuous"
        if kind not in spec.actions:
            raise ConfigError(
                f"algo={self.algo} needs {'/'.join(sorted(spec.actions))} actions; "
                f"env={self.env} has {kind} actions"
            )
        from adrl.envs import LOCAL_ENVS

        if spec.tabular and self.env not in LOCAL_ENVS:
            raise ConfigError(
                f"algo={self.algo} is tabular; env must be one of {sorted(LOCAL_ENVS)}"
            )
        hp = self.hparams
        if hp is None or isinstance(hp, Mapping):
            hp = hyperparams_for(self.algo, dict(hp or {}))
        elif type(hp) is not spec.load().Hyperparams:
            raise ConfigError(f"hparams must be {self.algo}'s Hyperparams or a mapping")
        object.__setattr__(self, "hparams", hp)
        object.__setattr__(self, "options", options_for(self.algo))
        starts = getattr(hp, "learning_starts", 0)
        if self.total_steps <= starts:
            raise ConfigError(
                f"total_steps={self.total_steps} must be > learning_starts={starts} "
                f"(the budget would end before {self.algo} learns anything)"
            )

    @property
    def effective_delay(self) -> int:
        """The Δ the env actually runs with: 0 for delay-free algorithms, else ``delay``."""
        return 0 if ALGOS[self.algo].delay_free else self.delay

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict; ``hparams`` as a plain dict."""
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.init}
        out["hparams"] = dataclasses.asdict(self.hparams)
        if ALGOS[self.algo].options:  # a variant records what makes it one (provenance)
            out["options"] = self._registry_options()
        if not self.env_kwargs:  # absent, as in configs written before the field existed
            del out["env_kwargs"]
        else:
            out["env_kwargs"] = dict(self.env_kwargs)
        for name in ("train_delay", "eval_delay"):  # likewise for the default "constant"
            if out[name] == "constant":
                del out[name]
        if out["action_encoding"] == "onehot":  # likewise: earlier configs keep their identity
            del out["action_encoding"]
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrialConfig:
        """Inverse of :meth:`to_dict` (unknown keys are refused, and so are recorded
        ``options`` that are no longer the registry's)."""
        data = dict(data)
        recorded = data.pop("options", None)
        names = {f.name for f in dataclasses.fields(cls) if f.init}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ConfigError(f"config key {unknown[0]!r} is not a TrialConfig field")
        config = cls(**data)
        current = config._registry_options() if ALGOS[config.algo].options else None
        if recorded is not None and recorded != current:
            raise ConfigError(f"config options {recorded} are not algo={config.algo}'s "
                              f"registry options {current}")
        return config

    def _registry_options(self) -> dict[str, Any]:
        """The option fields the registry entry sets, with their values: only those, so a field
        added to the module's ``Options`` later leaves every recorded variant's identity as is."""
        return {k: getattr(self.options, k) for k in ALGOS[self.algo].options}

    def replace(self, **changes: Any) -> TrialConfig:
        """A copy with some fields changed (validated again, hparams kept unless given)."""
        return dataclasses.replace(self, **changes)


def check_env_kwargs(env: str, kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """Validate env constructor arguments: their types here, their values by building the env
    once (before any compute; :func:`adrl.envs.env_spaces`, cached per arguments).

    Returns:
        A plain dict sorted by key (so equal arguments compare and serialise equally).

    Raises:
        ConfigError: names ``env_kwargs`` and the constructor's complaint.
    """
    if not kwargs:
        return {}
    if not isinstance(kwargs, Mapping) or not all(isinstance(k, str) for k in kwargs):
        raise ConfigError(f"env_kwargs={kwargs!r} must map argument names to values")
    bad = [k for k, v in kwargs.items()
           if not isinstance(v, (bool, int, float, str)) and v is not None]
    if bad:
        raise ConfigError(f"env_kwargs.{bad[0]}={kwargs[bad[0]]!r} must be a number, string, "
                          "bool or null")
    out = {k: kwargs[k] for k in sorted(kwargs)}
    from adrl.envs import env_spaces

    env_spaces(env, "onehot", out)  # the constructor's complaint, as a ConfigError
    return out


def parse_env_kwargs(items: list[str] | str | None) -> dict[str, Any]:
    """``["q=0.3", "p=0.1"]`` or ``"q=0.3,p=0.1"`` → ``{"q": 0.3, "p": 0.1}`` (YAML scalars)."""
    import yaml

    if not items:
        return {}
    parts = items.split(",") if isinstance(items, str) else [
        p for item in items for p in item.split(",")]
    out: dict[str, Any] = {}
    for part in (p.strip() for p in parts if p.strip()):
        key, sep, value = part.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--env-kwargs {part!r} must look like NAME=VALUE")
        out[key.strip()] = yaml.safe_load(value)
    return out
