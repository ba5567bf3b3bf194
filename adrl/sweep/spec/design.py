"""The sweep's design as frozen data: its groups, budget, seeds and the trial configs they make.

A :class:`SweepSpec` is what :func:`adrl.sweep.spec.parse.parse_spec` returns: every key
validated, nothing left to default. Its methods derive a group's facts (its trial configs,
score-scale references and race settings); :func:`adrl.sweep.spec.resolved.resolve_sweep` asks
them once per group for a running sweep.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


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
        suggested_from: with ``aux_delays: suggest``, the library cells the candidates were
            suggested from (``adrl suggest``'s rule; their labels), else ().
    """

    env: str
    delay: int
    noise: float
    algo: str
    aux_delays: tuple[int | None, ...]
    suggested_from: tuple[str, ...] = ()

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
    race: Any = None  # adrl.sweep.decide.settings.RaceSettings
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
        """The confirmation seeds: ids from :data:`CONFIRM_SEED_BASE` on, a range no raced
        seed may use, so more raced seeds never pull a confirmation seed into the race."""
        return tuple(range(CONFIRM_SEED_BASE, CONFIRM_SEED_BASE + self.confirm_seeds))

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

    def race_for(self, group: Group, references: Any = None) -> Any:
        """The race settings of one group: ε resolved from a share of its score scale.

        ``pruner.epsilon: 2%`` (and the default, 2 %) means 2 % of the group's score scale,
        |delay-free − random| return (``references``, default :meth:`references_for`); a
        group without a delay-free reference gets ε = 0 under the default (an explicit share
        was refused when the spec was read). A number is ε in return units for every group.
        """
        race = self.race
        if race is None or race.epsilon_fraction is None:
            return race
        scale = (references if references is not None else self.references_for(group)).scale
        return dataclasses.replace(
            race, epsilon=0.0 if scale is None else race.epsilon_fraction * scale)

    def identity(self) -> dict[str, Any]:
        """Everything that decides the results; a sweep directory refuses a different one."""
        out = dataclasses.asdict(self)
        for key in RUN_ONLY_FIELDS:
            out.pop(key)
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
        for g in out["groups"]:  # absent unless suggested, as in sweeps made before the key
            if not g["suggested_from"]:
                del g["suggested_from"]
        out["trial_values"] = TRIAL_VALUES
        return json.loads(json.dumps(out, default=str))


CONFIRM_SEED_BASE = 1_000_000
"""The first confirmation seed id; raced seeds stay below it (spec key ``seeds``)."""

TRIAL_VALUES = 2
"""The version of a trial's values (the trial layer: what a (candidate, seed) computes). 2:
episodes cut on the evaluation grid, AD agents' coins a schedule shared by every seed,
confirmation seeds from :data:`CONFIRM_SEED_BASE`. A directory made under another version is
refused (its trials would not be the ones this code computes)."""

RUN_ONLY_FIELDS = ("name", "checkpoint_every", "resources", "py_modules", "device")
"""The spec's fields outside its identity (docs/resume.md, "What is the design"): they say
where or how trials run, not what they compute. ``checkpoint_every`` moves when checkpoints
are taken; ``resources`` and ``device`` where a trial runs; ``py_modules`` how the code
reaches the workers (a user env's fingerprint is in the identity)."""


DECISION_FIELDS = ("seeds", "num_samples", "pruner_args", "race", "score_window",
                   "confirm_seeds", "references", "retries")
"""The identity's decision layer (with each group's ``aux_delays`` and ``suggested_from``):
what a race decides with, not what a trial computes. A race sweep's directory takes a new
decision layer (more seeds, more Δτ candidates, another confidence or ε, ...): the new design
is replayed over the stored trials and only missing work is trained (docs/resume.md,
"Extending a sweep")."""


def trial_layer(identity: Mapping[str, Any]) -> dict[str, Any]:
    """The trial layer of an identity (:meth:`SweepSpec.identity`, or one stored in a sweep
    directory): everything that decides a trial's values — the identity less
    :data:`DECISION_FIELDS` and each group's Δτ candidates."""
    out = {k: v for k, v in identity.items() if k not in DECISION_FIELDS}
    out["groups"] = [{k: v for k, v in g.items() if k not in ("aux_delays", "suggested_from")}
                     for g in identity.get("groups", [])]
    return out


def replayable(identity: Mapping[str, Any]) -> bool:
    """Whether a sweep's decisions can be replayed on its stored trials: a race over a Δτ
    grid (an Optuna search's trials are its sampler's, not a design's)."""
    return identity.get("pruner") == "race" and not identity.get("search")


def hyperparam_names(algo: str) -> frozenset[str]:
    """The fields of ``algo``'s Hyperparams (imports its module)."""
    from adrl.algos import ALGOS

    return frozenset(f.name for f in dataclasses.fields(ALGOS[algo].load().Hyperparams))
