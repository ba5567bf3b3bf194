"""Sweep specs: a YAML study design → validated, frozen groups of trial configs.

A spec names the task grid (envs × delays × noises × algos), the Δτ candidates, seeds, a
budget profile, optional hyper-parameters to search, the sampler and the pruner::

    name: acrobot
    algo: ad-dqn
    envs: [Acrobot-v1]
    delays: [10]
    noises: [0.1]
    aux_delays: auto          # auto = 0..min(5, Δ-1); or a list [0, 2, 4]; or "0..5" (inclusive)
    profile: quick            # smoke | quick | paper (each overridable under `profiles:`)
    profiles:
      smoke: {total_steps: 3000, eval_interval: 1000, eval_episodes: 2, seeds: 2,
              hparams: {learning_starts: 500}}   # budget-tied overrides win over `hparams`
    hparams: {lr: 0.001}      # fixed overrides of the algo's Hyperparams
    env_kwargs: {q: 0.3}      # env constructor arguments (e.g. a toy's parameters)
    references: {random: -40, delay_free: -10}   # a task's score scale where adrl ships
                              # none (or {ENV: {...}} per env; a left-out random end is
                              # measured): the race's default ε and the report's normalization
    eval_delay: random        # also evaluate under random delays (constant | random)
    train_delay: constant     # act on randomly delayed observations while training
    action_encoding: index    # discrete actions in x_t: onehot (default) | index (1 slot)
    search:                   # optional: extra hyper-parameters searched by TPE
      lr: {type: loguniform, low: 1.0e-4, high: 1.0e-2}
    num_samples: 12           # candidates per group when `search` is given
    sampler: {type: auto, seed: 0}           # auto | grid | tpe | random
    score: {window: 2}        # a seed's score: mean of its last `window` evaluations
                              # (default: those in the last 10 % of the budget, >= 1)
    pruner: {type: race, rungs: [0.5, 1.0], confidence: 0.95, epsilon: 0.0,
             seeds_min: 3, seeds_step: 2}    # race (default; see adrl.sweep.decide.race) | peer
                              # | median | percentile | successive-halving | hyperband
                              # | threshold | asha | none (all but race and none depend on
                              # timing: which peers happened to report first)
    retries: 2                # re-runs of a crashed / diverged trial before it is FAILED
    confirm_seeds: 0          # after the race: Δτ_best and Δτ=0 on this many fresh seeds
                              # (the winner's curse, measured; adrl.sweep.decide.confirm)

Several algorithms (a method-comparison table, e.g. ``sweeps/mujoco-table1.yaml``) replace
``algo`` with ``algos``; each gets its own groups::

    algos: [ad-sac, a-sac, dcac, dida, bpql, sac, random]
    aux_delays: [0]           # the AD algorithms' Δτ grid; the others run once (no Δτ)
    hparams: {learning_starts: 500}      # each key applies to the algos that have it (a key
                              # none of them has is an error)
    algo_hparams:             # per-algorithm values, winning over `hparams` and the profile's
      dida: {expert_fraction: 0.5}

Every problem is reported as one :class:`~adrl.errors.ConfigError` naming the key, before any
compute (or Ray) starts. A *group* is one (env, Δ, p, algo) tuple: it gets its own Optuna study
and Δτ candidates are only ever compared inside it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from adrl.errors import ConfigError, int_at_least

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
_PROFILE_KEYS = ("total_steps", "eval_interval", "eval_episodes", "seeds")
_TOP_KEYS = {
    "name", "algo", "envs", "delays", "noises", "aux_delays", "seeds", "profile", "profiles",
    "hparams", "search", "num_samples", "sampler", "pruner", "retries", "behavior",
    "checkpoint_every", "description", "score", "env_kwargs", "train_delay", "eval_delay",
    "device", "resources", "action_encoding", "algos", "algo_hparams", "confirm_seeds",
    "py_modules", "references",
}
_REQUIRED = ("envs", "delays")


@dataclass(frozen=True)
class Budget:
    """A resolved budget profile (same for every trial of the sweep)."""

    profile: str
    total_steps: int
    eval_interval: int
    eval_episodes: int
    hparams: Mapping[str, Any] = field(default_factory=dict)  # budget-tied, e.g. learning_starts


@dataclass(frozen=True)
class SearchParam:
    """One extra hyper-parameter to search (a TPE / random dimension)."""

    name: str
    type: str
    low: float | None = None
    high: float | None = None
    values: tuple[Any, ...] = ()


@dataclass(frozen=True)
class Group:
    """One (env, Δ, p, algo) comparison: its Δτ candidates share one Optuna study.

    Attributes:
        env, delay, noise, algo: the task and algorithm.
        aux_delays: Δτ candidates, ascending ((None,) for algorithms without Δτ).
    """

    env: str
    delay: int
    noise: float
    algo: str
    aux_delays: tuple[int | None, ...]

    @property
    def key(self) -> str:
        """Study name / directory name of the group, e.g. ``Acrobot-v1_d10_p0.1_ad-dqn``."""
        from adrl.results import group_key

        return group_key(self.env, self.delay, self.noise, self.algo)


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep: groups × Δτ candidates × seeds under one budget.

    Attributes:
        name: sweep name (used for the default sweep directory).
        groups: the (env, Δ, p, algo) groups, in spec order.
        seeds: seeds every candidate is evaluated on (scores are seed means).
        budget: steps / evaluation schedule of every trial.
        hparams: fixed hyper-parameter overrides shared by the algorithms: each key applies
            to the algorithms whose Hyperparams have it (:meth:`hparams_for`).
        algo_hparams: per-algorithm overrides (algo → mapping), winning over ``hparams``.
        search: extra searched hyper-parameters (empty: the space is only Δτ × seeds).
        num_samples: candidates per group of a ``search`` (without one, a group's candidates
            are its Δτ grid: :meth:`samples`).
        sampler: resolved sampler name ("grid", "tpe" or "random") and ``sampler_seed``.
        pruner: pruner name and its keyword arguments.
        retries: re-runs of a crashed or diverged trial before it is recorded FAILED.
        behavior: TrialConfig.behavior of every trial; None (a spec without the key): each
            algorithm's own default (:attr:`adrl.algos.AlgoSpec.behavior`).
        checkpoint_every: save a trial checkpoint every this many evaluations.
        score_window: evaluations averaged into a seed's score (None: the default of
            :func:`adrl.results.default_window`).
        race: the race's settings when ``pruner`` is ``race``.
        env_kwargs: env constructor arguments of every trial (e.g. a toy's ``q``).
        train_delay, eval_delay: "constant" or "random" (TrialConfig's fields).
        action_encoding: "onehot" or "index" (TrialConfig's field).
        device: where each trial's networks live: "auto", "cpu" or "cuda[:i]" (resolved on
            the worker that runs the trial).
        resources: what one trial (a candidate's seed block) asks Ray for, e.g.
            ``{"cpu": 1, "gpu": 0.25}`` packs four trials on a GPU.
        confirm_seeds: with the race, fresh seeds (:attr:`confirm_seed_ids`) on which each
            group's answer and its reference are re-trained after the race (0: none).
        py_modules: the user's code shipped to every Ray worker (absolute paths of ``.py``
            files, package directories or wheels; :mod:`adrl.sweep.run.cluster`); on the driver
            their directories are on ``sys.path``. Not part of the identity: the env's code
            enters it through its fingerprint.
        references: the spec's score-scale references per env (``{env: {random: R,
            delay_free: D}}``, either key alone; empty: none given), read by
            :meth:`references_for` (the one rule of :mod:`adrl.sweep.scale`). In the
            identity only when set.
    """

    name: str
    groups: tuple[Group, ...]
    seeds: tuple[int, ...]
    budget: Budget
    hparams: Mapping[str, Any] = field(default_factory=dict)
    algo_hparams: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    search: tuple[SearchParam, ...] = ()
    num_samples: int = 0
    sampler: str = "grid"
    sampler_seed: int = 0
    pruner: str = "median"
    pruner_args: Mapping[str, Any] = field(default_factory=dict)
    retries: int = 2
    behavior: str | None = None
    checkpoint_every: int = 1
    score_window: int | None = None
    race: Any = None  # adrl.sweep.decide.race.RaceSettings
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    train_delay: str = "constant"
    eval_delay: str = "constant"
    action_encoding: str = "onehot"
    device: str = "cpu"
    resources: Mapping[str, float] = field(default_factory=lambda: {"cpu": 1.0})
    confirm_seeds: int = 0
    py_modules: tuple[str, ...] = ()
    references: Mapping[str, Mapping[str, float]] = field(default_factory=dict)

    @property
    def confirm_seed_ids(self) -> tuple[int, ...]:
        """The confirmation seeds: the ids right after the spec's largest seed, never raced."""
        first = max(self.seeds) + 1
        return tuple(range(first, first + self.confirm_seeds))

    @property
    def window(self) -> int:
        """Evaluations averaged into a seed's score (the one score rule, adrl.results)."""
        from adrl.results import default_window

        if self.score_window is not None:
            return self.score_window
        return default_window(self.budget.total_steps, self.budget.eval_interval)

    @property
    def algos(self) -> tuple[str, ...]:
        """The spec's algorithms, in spec order."""
        return tuple(dict.fromkeys(g.algo for g in self.groups))

    def group(self, key: str) -> Group:
        """The group named ``key`` (:attr:`Group.key`)."""
        for g in self.groups:
            if g.key == key:
                return g
        raise KeyError(f"no group {key!r} in sweep {self.name!r}")

    def samples(self, group: Group) -> int:
        """Candidates of a group: its Δτ grid, exhausted once, or ``num_samples`` of a search."""
        return self.num_samples if self.search else len(group.aux_delays)

    def hparams_for(self, algo: str) -> dict[str, Any]:
        """The hyper-parameter overrides of ``algo``'s trials: the shared keys its
        Hyperparams has (all of them for a one-algorithm spec, so a typo is refused by
        TrialConfig), then its own ``algo_hparams``."""
        shared = dict(self.hparams)
        if len(self.algos) > 1:
            names = hyperparam_names(algo)
            shared = {k: v for k, v in shared.items() if k in names}
        return {**shared, **self.algo_hparams.get(algo, {})}

    def trial_config(self, group: Group, aux_delay: int | None, seed: int,
                     extra: Mapping[str, Any] | None = None) -> Any:
        """The validated :class:`~adrl.config.TrialConfig` of one seed of one candidate."""
        from adrl.algos import ALGOS
        from adrl.config import TrialConfig

        train_delay, eval_delay = self.train_delay, self.eval_delay
        if len(self.algos) > 1 and ALGOS[group.algo].delay_free:
            # A comparison's delay-free reference has no delay to randomise: its runs keep
            # constant delays (a one-algorithm spec is refused instead, by TrialConfig).
            train_delay = eval_delay = "constant"
        return TrialConfig(
            algo=group.algo, env=group.env, delay=group.delay, aux_delay=aux_delay,
            noise=group.noise, seed=seed, total_steps=self.budget.total_steps,
            eval_interval=self.budget.eval_interval, eval_episodes=self.budget.eval_episodes,
            behavior=self.behavior, hparams={**self.hparams_for(group.algo), **(extra or {})},
            env_kwargs=dict(self.env_kwargs), train_delay=train_delay,
            eval_delay=eval_delay, action_encoding=self.action_encoding,
        )

    def references_for(self, group: Group, measure: bool = True) -> Any:
        """The group's :class:`~adrl.sweep.scale.References` (random, delay-free, sources):
        the one rule of :func:`adrl.sweep.scale.group_references`, fed the spec's
        ``references`` for the env and, where the random end is neither given nor shipped
        (and ``measure``), the random policy's return measured on the spec's seeds and
        ``eval_episodes``."""
        from adrl.sweep.scale import group_references, measured_random

        def random_return() -> float:
            return measured_random(group.env, group.delay, group.noise, self.env_kwargs,
                                   self.seeds, self.budget.eval_episodes, self.action_encoding)

        return group_references(group.env, group.delay, group.noise, self.env_kwargs,
                                self.references.get(group.env),
                                random_return if measure else None)

    def race_for(self, group: Group) -> Any:
        """The race settings of one group: ε resolved from a share of its score scale.

        ``pruner.epsilon: 2%`` (and the default, 2 %) means 2 % of the group's score scale,
        |delay-free − random| return (:meth:`references_for`); a group without a
        delay-free reference gets ε = 0 under the default (an explicit share was refused
        when the spec was read). A number is ε in return units for every group.
        """
        race = self.race
        if race is None or race.epsilon_fraction is None:
            return race
        scale = self.references_for(group).scale
        return dataclasses.replace(
            race, epsilon=0.0 if scale is None else race.epsilon_fraction * scale)

    def identity(self) -> dict[str, Any]:
        """Everything that decides the results; a sweep directory refuses a different one."""
        out = dataclasses.asdict(self)
        out.pop("name")
        out.pop("checkpoint_every")  # changes when checkpoints are taken, not the results
        out.pop("resources")  # where trials run, not what they compute
        out.pop("py_modules")  # how the code reaches the workers (its fingerprint is in)
        out.pop("device")
        if out["action_encoding"] == "onehot":  # absent, as in sweeps made before the key
            out.pop("action_encoding")
        if not out["algo_hparams"]:  # likewise
            out.pop("algo_hparams")
        if not out["confirm_seeds"]:  # likewise
            out.pop("confirm_seeds")
        if not out["references"]:  # likewise
            out.pop("references")
        if out["behavior"] is None:  # each algorithm's default, resolved (an AD-DQN or AD-QL
            # sweep made while "paper" was every algorithm's default keeps its identity)
            from adrl.algos import ALGOS

            rules = {a: ALGOS[a].behavior for a in self.algos}
            one = set(rules.values())
            out["behavior"] = one.pop() if len(one) == 1 else rules
        return json.loads(json.dumps(out, default=str))


# ---------------------------------------------------------------------------- loading
def merge_pruner(data: Mapping[str, Any], override: Any) -> Any:
    """A command-line pruner over the spec's (``--pruner NAME``, ``--pruner-arg K=V``).

    The spec's arguments are kept when the override names no type or the spec's type, so
    ``--pruner race`` on a racing spec changes nothing (and a later run without the flag
    resumes); a different type starts from that pruner's defaults, since the spec's arguments
    are another pruner's.
    """
    if not isinstance(override, Mapping):
        override = {"type": override}
    spec_value = data.get("pruner")
    if "pruner" in data and (isinstance(spec_value, str) or spec_value is None):
        base: dict[str, Any] = {"type": spec_value or "none"}
    else:
        base = dict(spec_value) if isinstance(spec_value, Mapping) else {}
    if "type" in override and override["type"] != base.get("type"):
        base = {}
    # An argument given as None (``--pruner-arg epsilon=null``) is unset: its default.
    return {k: v for k, v in {**base, **override}.items() if v is not None}


def load_spec(path: str | Path, overrides: Mapping[str, Any] | None = None) -> SweepSpec:
    """Read a YAML spec, apply command-line ``overrides`` (same keys as the YAML), validate.

    Raises:
        ConfigError: unreadable YAML, unknown / missing keys, or any invalid value.
    """
    import yaml

    path = Path(path)
    if not path.exists():
        raise ConfigError(f"--spec {path}: no such sweep spec (see sweeps/*.yaml)")
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as err:
        raise ConfigError(f"--spec {path}: invalid YAML: {err}".splitlines()[0]) from err
    if not isinstance(raw, dict):
        raise ConfigError(f"--spec {path}: top level must be a mapping of keys")
    raw.setdefault("name", path.stem)
    if isinstance(raw.get("py_modules"), (str, list)):  # relative to the spec file
        items = [raw["py_modules"]] if isinstance(raw["py_modules"], str) else raw["py_modules"]
        raw["py_modules"] = [str(path.resolve().parent / p) if isinstance(p, str) else p
                             for p in items]
    return parse_spec(raw, overrides)


def parse_spec(raw: Mapping[str, Any], overrides: Mapping[str, Any] | None = None) -> SweepSpec:
    """Validate a spec mapping (as read from YAML) with optional overrides.

    Raises:
        ConfigError: naming the offending key.
    """
    data = dict(raw)
    for key, value in (overrides or {}).items():
        if value is not None:
            if key == "pruner":
                value = merge_pruner(data, value)
            data[key] = value
            if key == "algo":  # `--algo X` narrows a several-algorithm spec to X
                data.pop("algos", None)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ConfigError(f"spec key {unknown[0]!r} is unknown; allowed: {sorted(_TOP_KEYS)}")
    for key in _REQUIRED:
        if key not in data:
            raise ConfigError(f"spec key {key!r} is missing")
    py_modules = _py_modules(data.get("py_modules"))
    if py_modules:  # the envs below are checked on the driver: it imports them from there
        driver_sys_path(py_modules)

    algos = _algos(data)
    envs = _str_list("envs", data["envs"])
    delays = _int_list("delays", data["delays"], low=0)
    noises = _float_list("noises", data.get("noises", [0.0]))
    for p in noises:
        if not 0.0 <= p <= 1.0:
            raise ConfigError(f"spec key 'noises': {p} must be in [0, 1]")

    budget, n_seeds = _budget(data)
    seeds = _seeds(data.get("seeds", n_seeds))

    hparams = data.get("hparams") or {}
    if not isinstance(hparams, Mapping):
        raise ConfigError("spec key 'hparams' must be a mapping of hyper-parameter: value")
    hparams = {**hparams, **budget.hparams}  # the profile's budget-tied values win
    if len(algos) > 1:
        known = set().union(*(hyperparam_names(a) for a in algos))
        stray = sorted(set(hparams) - known)
        if stray:
            raise ConfigError(f"spec key 'hparams': {stray[0]!r} is a hyper-parameter of none "
                              f"of the algos {list(algos)}")
    algo_hparams = _algo_hparams(data.get("algo_hparams"), algos)
    search = _search(data.get("search") or {})
    if search and len(algos) > 1:
        raise ConfigError("spec key 'search' needs one 'algo' (the algorithms' hyper-parameters "
                          f"differ); got algos {list(algos)}")
    clash = sorted(set(hparams) & {s.name for s in search})
    if clash:
        raise ConfigError(f"spec key 'search': {clash[0]!r} is also fixed under 'hparams'")
    if "aux_delay" in {s.name for s in search}:
        raise ConfigError("spec key 'search': Δτ is searched through 'aux_delays', not 'search'")

    from adrl.algos import ALGOS

    if not any(ALGOS[a].uses_aux_delay for a in algos) and data.get("aux_delays") not in (
            "auto", None):
        raise ConfigError("spec key 'aux_delays' is only used by AD algorithms")
    groups = []
    for env in envs:
        for delay in delays:
            for noise in noises:
                for algo in algos:
                    cands = _aux_delays(data.get("aux_delays", "auto"), delay,
                                        ALGOS[algo].uses_aux_delay)
                    groups.append(Group(env, delay, float(noise), algo, cands))
    if not groups:
        raise ConfigError("spec keys 'envs' × 'delays' × 'noises' make an empty grid")

    sampler_cfg = data.get("sampler") or {}
    if isinstance(sampler_cfg, str):
        sampler_cfg = {"type": sampler_cfg}
    sampler = sampler_cfg.get("type", "auto")
    if sampler not in SAMPLERS:
        raise ConfigError(f"spec key 'sampler.type': {sampler!r} is unknown; choose {SAMPLERS}")
    if sampler == "auto":
        sampler = "tpe" if search else "grid"
    if sampler == "grid" and search:
        raise ConfigError("spec key 'sampler.type': grid cannot search continuous 'search' keys")
    sampler_seed = _int("sampler.seed", sampler_cfg.get("seed", 0), 0)

    n_cands = max(len(g.aux_delays) for g in groups)
    num_samples = _int("num_samples", data.get("num_samples", n_cands if not search else 8), 1)
    if not search:
        num_samples = n_cands  # the grid is exhausted exactly once (SweepSpec.samples)

    # The race is the default for a Δτ grid; it cannot rank a TPE search's continuous space.
    pruner_cfg = data.get("pruner", {"type": "median" if search else "race"})
    if isinstance(pruner_cfg, str) or pruner_cfg is None:
        pruner_cfg = {"type": pruner_cfg or "none"}
    if isinstance(pruner_cfg, Mapping) and "type" not in pruner_cfg and "pruner" not in raw:
        # only --pruner-arg given, over a spec without a pruner: the default's arguments
        pruner_cfg = {"type": "median" if search else "race", **pruner_cfg}
    if not isinstance(pruner_cfg, Mapping) or "type" not in pruner_cfg:
        raise ConfigError("spec key 'pruner' must be a name or a mapping with 'type'")
    pruner = str(pruner_cfg["type"])
    from adrl.sweep.decide.pruners import entry

    entry(pruner)  # an unknown name fails here, listing the registered ones
    pruner_args = {k: v for k, v in pruner_cfg.items() if k != "type"}

    score_cfg = data.get("score") or {}
    if not isinstance(score_cfg, Mapping) or set(score_cfg) - {"window"}:
        raise ConfigError("spec key 'score' must be a mapping with only 'window'")
    window = score_cfg.get("window")
    if window is not None:
        window = _int("score.window", window, 1)
    race = None
    if pruner == "race":
        from adrl.sweep.decide.race import parse_race

        if search:
            raise ConfigError("spec key 'pruner.type': the race compares the Δτ grid; with "
                              "'search' use another pruner (e.g. median)")
        race = parse_race(pruner_args, len(seeds), window)

    spec = SweepSpec(
        name=_name(data.get("name", "sweep")),
        groups=tuple(groups),
        seeds=seeds,
        budget=budget,
        hparams=dict(hparams),
        algo_hparams=algo_hparams,
        search=search,
        num_samples=num_samples,
        sampler=sampler,
        sampler_seed=sampler_seed,
        pruner=pruner,
        pruner_args=pruner_args,
        retries=_int("retries", data.get("retries", 2), 0),
        behavior=_behavior(data.get("behavior")),
        checkpoint_every=_int("checkpoint_every", data.get("checkpoint_every", 1), 1),
        score_window=window,
        race=race,
        env_kwargs=_env_kwargs(data.get("env_kwargs")),
        train_delay=str(data.get("train_delay", "constant")),
        eval_delay=str(data.get("eval_delay", "constant")),
        action_encoding=str(data.get("action_encoding", "onehot")),
        device=_device(data.get("device", "cpu")),
        resources=_resources(data.get("resources")),
        confirm_seeds=_int("confirm_seeds", data.get("confirm_seeds", 0), 0),
        py_modules=py_modules,
        references=_references(data.get("references"), envs,
                               narrowed=(overrides or {}).get("envs") is not None),
    )
    if spec.confirm_seeds and race is None:
        raise ConfigError(f"spec key 'confirm_seeds'={spec.confirm_seeds} confirms a race's "
                          f"answer: it needs pruner: race (this spec's pruner is {pruner})")
    check_trials(spec)
    from adrl.sweep.decide.pruners import make_pruner

    if race is not None:
        from adrl.results import eval_steps
        from adrl.sweep.decide.race import rung_steps

        rung_steps(race, eval_steps(budget.total_steps, budget.eval_interval))  # fail here
        if isinstance(pruner_args.get("epsilon"), str):  # an explicit share needs a scale
            for group in spec.groups:
                # (its random end, if not given or shipped, is measured when the sweep runs)
                if spec.references_for(group, measure=False).delay_free is None:
                    raise ConfigError(
                        f"spec key 'pruner.epsilon'={pruner_args['epsilon']!r}: {group.env} "
                        "has no known score scale (the paper's references or a toy's solver); "
                        "give ε in return units, e.g. epsilon: 5, or the task's references: "
                        "{random: R, delay_free: D}")
    else:
        make_pruner(spec.pruner, spec.pruner_args, spec.budget)  # bad arguments fail here
    return spec


def score_scale(env: str, delay: int, noise: float, env_kwargs: Mapping[str, Any]
                ) -> tuple[float, str] | None:
    """|delay-free − random| return that adrl ships for a task, and where it comes from
    (``solver`` or ``paper``); None if unknown (:func:`adrl.sweep.scale.shipped_references`;
    a spec's ``references`` go through :meth:`SweepSpec.references_for`)."""
    from adrl.sweep.scale import shipped_references

    ref = shipped_references(env, delay, noise, env_kwargs)
    return None if ref is None else (abs(ref[1] - ref[0]), ref[2])


def _references(value: Any, envs: Sequence[str], narrowed: bool = False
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


def parse_aux_delays(text: str) -> list[int] | str:
    """Command-line Δτ list: ``"0,2,4"``, ``"0..5"`` (inclusive) or ``"auto"``."""
    text = text.strip()
    if text == "auto" or ".." in text:
        return text
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError as err:
        raise ConfigError(f"--aux-delays {text!r} must look like 0,1,2 or 0..5 or auto") from err


# ---------------------------------------------------------------------------- helpers
def hyperparam_names(algo: str) -> frozenset[str]:
    """The fields of ``algo``'s Hyperparams (imports its module)."""
    from adrl.algos import ALGOS

    return frozenset(f.name for f in dataclasses.fields(ALGOS[algo].load().Hyperparams))


def _algos(data: Mapping[str, Any]) -> tuple[str, ...]:
    """``algo: X`` or ``algos: [X, Y, ...]`` (exactly one of the two), each a registry name."""
    from adrl.algos import ALGOS

    if ("algo" in data) == ("algos" in data):
        raise ConfigError("spec key 'algo' is missing (or 'algos', a list of algorithms)"
                          if "algo" not in data else
                          "spec keys 'algo' and 'algos' are both set; keep one")
    key = "algo" if "algo" in data else "algos"
    names = [data["algo"]] if key == "algo" else _str_list("algos", data["algos"])
    for name in names:
        if name not in ALGOS:
            raise ConfigError(f"spec key {key!r}: {name!r} is unknown; choose one of "
                              f"{sorted(ALGOS)}")
    if len(set(names)) != len(names):
        raise ConfigError(f"spec key 'algos' lists an algorithm twice: {names}")
    return tuple(names)


def _algo_hparams(value: Any, algos: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``algo_hparams: {algo: {key: value}}`` for algorithms of the spec (values are checked
    by each trial config, :func:`check_trials`)."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError("spec key 'algo_hparams' must map algorithm names to mappings")
    out: dict[str, dict[str, Any]] = {}
    for algo, section in value.items():
        if algo not in algos:
            raise ConfigError(f"spec key 'algo_hparams.{algo}': not one of the spec's algos "
                              f"{list(algos)}")
        if not isinstance(section, Mapping):
            raise ConfigError(f"spec key 'algo_hparams.{algo}' must be a mapping of "
                              "hyper-parameter: value")
        out[str(algo)] = dict(section)
    return out


def _aux_delays(value: Any, delay: int, uses_aux: bool) -> tuple[int | None, ...]:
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
        start, stop = _int("aux_delays.start", value.get("start", 0), 0), value.get("stop")
        if stop is None:
            raise ConfigError("spec key 'aux_delays.stop' is missing")
        step = _int("aux_delays.step", value.get("step", 1), 1)
        cands = list(range(start, _int("aux_delays.stop", stop, 0), step))
        if cands and cands[-1] >= delay:
            raise ConfigError(f"spec key 'aux_delays': Δτ={cands[-1]} must be < delay={delay}")
    else:
        cands = _int_list("aux_delays", value, low=0)
        bad = [k for k in cands if k >= delay]
        if bad:
            raise ConfigError(f"spec key 'aux_delays': Δτ={bad[0]} must be < delay={delay}")
    cands = sorted(set(cands))
    if not cands:
        raise ConfigError(f"spec key 'aux_delays' leaves no Δτ candidate for delay={delay}")
    return tuple(cands)


def _budget(data: Mapping[str, Any]) -> tuple[Budget, Any]:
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
        bad = sorted(set(section) - {*_PROFILE_KEYS, "hparams"})
        if bad:
            raise ConfigError(f"spec key 'profiles.{name}.{bad[0]}' is unknown; "
                              f"allowed {list(_PROFILE_KEYS)}")
    merged = {**DEFAULT_PROFILES[profile], **(table.get(profile) or {})}
    vals = {k: _int(f"profiles.{profile}.{k}", merged[k], 1) for k in _PROFILE_KEYS
            if k != "seeds"}
    hparams = merged.get("hparams") or {}
    if not isinstance(hparams, Mapping):
        raise ConfigError(f"spec key 'profiles.{profile}.hparams' must be a mapping")
    budget = Budget(profile, vals["total_steps"], vals["eval_interval"], vals["eval_episodes"],
                    dict(hparams))
    if budget.eval_interval > budget.total_steps:
        raise ConfigError(f"spec key 'profiles.{profile}.eval_interval'={budget.eval_interval} "
                          f"must be <= total_steps={budget.total_steps}")
    return budget, merged["seeds"]


def _seeds(value: Any) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        if value < 1:
            raise ConfigError(f"spec key 'seeds'={value} must be >= 1 (or a list of seeds)")
        return tuple(range(value))
    seeds = _int_list("seeds", value, low=0)
    if len(set(seeds)) != len(seeds):
        raise ConfigError("spec key 'seeds' lists a seed twice")
    return tuple(seeds)


def _search(raw: Any) -> tuple[SearchParam, ...]:
    if not isinstance(raw, Mapping):
        raise ConfigError("spec key 'search' must map hyper-parameter names to distributions")
    out = []
    for name, dist in raw.items():
        where = f"search.{name}"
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
            out.append(SearchParam(str(name), kind, values=tuple(values)))
            continue
        for k in ("low", "high"):
            if not isinstance(dist.get(k), (int, float)) or isinstance(dist.get(k), bool):
                raise ConfigError(f"spec key '{where}.{k}' must be a number")
        low, high = float(dist["low"]), float(dist["high"])
        if not low < high:
            raise ConfigError(f"spec key '{where}': low={low} must be < high={high}")
        if kind == "loguniform" and low <= 0:
            raise ConfigError(f"spec key '{where}.low'={low} must be > 0 for loguniform")
        out.append(SearchParam(str(name), kind, low=low, high=high))
    return tuple(out)


def check_trials(spec: SweepSpec) -> None:
    """Build one TrialConfig per group (and search corner) so bad envs/hparams fail now."""
    for group in spec.groups:
        where = f"group env={group.env} delay={group.delay} noise={group.noise}"
        if len(spec.algos) > 1:
            where += f" algo={group.algo}"
        for param in spec.search:
            probe = param.values[0] if param.type == "choice" else param.low
            if param.type == "int" and probe is not None:
                probe = int(probe)
            try:
                spec.trial_config(group, group.aux_delays[0], spec.seeds[0], {param.name: probe})
            except ConfigError as err:
                raise ConfigError(f"spec key 'search.{param.name}': {err}") from err
        try:
            spec.trial_config(group, group.aux_delays[-1], spec.seeds[0])
        except ConfigError as err:
            raise ConfigError(f"{where}: {err}") from err


def _env_kwargs(value: Any) -> dict[str, Any]:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError("spec key 'env_kwargs' must map env constructor arguments to values")
    return {str(k): value[k] for k in sorted(value)}


def _name(value: Any) -> str:
    name = str(value)
    if not re.fullmatch(r"[A-Za-z0-9_.+-]+", name):
        raise ConfigError(f"spec key 'name'={name!r} may only hold letters, digits and _.+-")
    return name


def _behavior(value: Any) -> str | None:
    """The spec's ``behavior``: absent (None) leaves each algorithm's default."""
    if value is None:
        return None
    from adrl.algos import BEHAVIORS

    if value not in BEHAVIORS:
        raise ConfigError(f"behavior={value!r} must be one of {list(BEHAVIORS)} (or absent: "
                          "each algorithm's default)")
    return str(value)


def _int(key: str, value: Any, low: int) -> int:
    return int_at_least(f"spec key '{key}'", value, low, integral_float=True)


def _as_list(key: str, value: Any) -> list[Any]:
    if isinstance(value, (str, int, float)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, Sequence) or isinstance(value, str):
        raise ConfigError(f"spec key {key!r} must be a list")
    if not value:
        raise ConfigError(f"spec key {key!r} is empty (the grid would have no trials)")
    return list(value)


def _str_list(key: str, value: Any) -> list[str]:
    items = _as_list(key, value)
    if isinstance(value, str):
        items = [v.strip() for v in value.split(",") if v.strip()]
    return [str(v) for v in items]


def _int_list(key: str, value: Any, low: int) -> list[int]:
    if isinstance(value, str):
        value = [v for v in value.split(",") if v.strip()]
    items = _as_list(key, value)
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


def _float_list(key: str, value: Any) -> list[float]:
    if isinstance(value, str):
        value = [v for v in value.split(",") if v.strip()]
    try:
        return [float(v) for v in _as_list(key, value)]
    except (TypeError, ValueError) as err:
        raise ConfigError(f"spec key {key!r} must be a list of numbers") from err


def _device(value: Any) -> str:
    """``device``: auto, cpu, cuda or cuda:N (checked for form here; availability is checked
    on the worker, which may have a GPU the driver lacks)."""
    text = str(value)
    if text in ("auto", "cpu", "cuda") or (text.startswith("cuda:") and text[5:].isdigit()):
        return text
    raise ConfigError(f"spec key 'device'={value!r} must be auto, cpu, cuda or cuda:N")


def _resources(value: Any) -> dict[str, float]:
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


def _py_modules(value: Any) -> tuple[str, ...]:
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


def driver_sys_path(py_modules: Sequence[str]) -> None:
    """Put the directories of ``py_modules`` first on the driver's ``sys.path`` (a wheel
    itself), so the driver imports what the workers get from the runtime env."""
    for entry in reversed([_import_root(p) for p in py_modules]):
        if entry in sys.path:
            sys.path.remove(entry)
        sys.path.insert(0, entry)


def _import_root(path: str) -> str:
    p = Path(path)
    return str(p) if p.suffix == ".whl" else str(p.parent)
