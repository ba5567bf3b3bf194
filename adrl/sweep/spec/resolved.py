"""A running sweep's facts per group, asked of the spec once.

Running a sweep reads, for every group, its race settings with ε resolved from the group's
score scale (:meth:`SweepSpec.race_for`), that scale's two references
(:meth:`SweepSpec.references_for`: a random end neither given nor shipped is measured), the
trial config of each Δτ candidate (:meth:`SweepSpec.trial_config`), its number of candidates
and the race's seed blocks; and, once the plan is made, its block rate. :func:`resolve_sweep`
asks the spec for each of them once; the runner, its rounds, the monitor and the race's answers
(:mod:`adrl.sweep.run`, :mod:`adrl.sweep.store.answers`) read the :class:`ResolvedSweep`
instead of the spec's methods. The rates are computed a floor above (:mod:`adrl.sweep.cost`)
and come in as plain numbers (:meth:`ResolvedSweep.with_rates`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from adrl.sweep.spec.design import Group, SweepSpec

if TYPE_CHECKING:
    from adrl.config import TrialConfig
    from adrl.sweep.decide.settings import RaceSettings
    from adrl.sweep.scale import References

RateKey = tuple[str, str, int]
"""(algo, env, Δ): what a block rate is kept for (:func:`adrl.sweep.cost.model.model_rates`)."""


@dataclass(frozen=True)
class ResolvedGroup:
    """One group with everything running it reads.

    Attributes:
        group: the (env, Δ, p, algo) group.
        race: its race settings, ε in return units (None without the race).
        references: its score scale's two ends and their sources.
        configs: per Δτ candidate (in ``group.aux_delays`` order), its trial config on the
            spec's first seed, with no searched value.
        hparams: the group's algorithm's hyper-parameter overrides
            (:meth:`SweepSpec.hparams_for`), which a searched trial's values extend.
        samples: its candidates: the Δτ grid once, or ``num_samples`` of a search.
        blocks: the race's seed blocks, in racing order (() without the race).
        rate: env steps per second of one seed block, summed over its seeds, that the plan
            gives the group (:func:`adrl.sweep.cost.model.model_rates`); None before the plan
            or where neither a probe nor the reference model covers it.
    """

    group: Group
    race: RaceSettings | None
    references: References
    configs: Mapping[int | None, TrialConfig]
    hparams: Mapping[str, Any]
    samples: int
    blocks: tuple[tuple[int, ...], ...] = ()
    rate: float | None = None

    @property
    def key(self) -> str:
        return self.group.key

    @property
    def epsilon(self) -> float | None:
        """The race's ε in return units (None without the race)."""
        return None if self.race is None else self.race.epsilon

    @property
    def scale(self) -> float | None:
        """|delay-free − random| return, or None when an end is unknown."""
        return self.references.scale

    @property
    def rate_key(self) -> RateKey:
        return (self.group.algo, self.group.env, self.group.delay)

    def config(self, aux: int | None, extra: Mapping[str, Any] | None = None) -> TrialConfig:
        """The trial config of candidate ``aux`` on the spec's first seed, with a searched
        trial's values ``extra`` over the fixed hyper-parameters (what
        :meth:`SweepSpec.trial_config` builds). A Δτ outside the candidates (a stored trial of
        an earlier design of the directory) is the first candidate's config at that Δτ: the
        trial layer is the directory's, the same for every design."""
        base = self.configs.get(aux) or next(iter(self.configs.values())).replace(
            aux_delay=aux)
        return base.replace(hparams={**self.hparams, **extra}) if extra else base


@dataclass(frozen=True)
class ResolvedSweep:
    """A sweep's resolved groups and the facts its groups share.

    Attributes:
        spec: the spec (its plain fields: name, seeds, budget, pruner, resources …).
        groups: one :class:`ResolvedGroup` per group, in spec order.
        steps: every trial's evaluation steps (the budget's).
        window: evaluations averaged into a seed's score.
        confirm_seeds: the fresh seeds a race's answer is confirmed on (() for none).
    """

    spec: SweepSpec
    groups: tuple[ResolvedGroup, ...]
    steps: tuple[int, ...]
    window: int
    confirm_seeds: tuple[int, ...] = ()
    _by_key: dict[str, ResolvedGroup] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_by_key", {g.key: g for g in self.groups})

    def __getitem__(self, key: str) -> ResolvedGroup:
        """The resolved group of group key ``key`` (:attr:`Group.key`)."""
        try:
            return self._by_key[key]
        except KeyError:
            raise KeyError(f"no group {key!r} in sweep {self.spec.name!r}") from None

    @property
    def rates(self) -> dict[RateKey, float]:
        """(algo, env, Δ) → block rate, for the groups that have one."""
        return {g.rate_key: g.rate for g in self.groups if g.rate is not None}

    def with_rates(self, rates: Mapping[RateKey, float]) -> ResolvedSweep:
        """The same sweep with each group's block rate from ``rates`` (the plan's)."""
        return dataclasses.replace(self, groups=tuple(
            dataclasses.replace(g, rate=rates.get(g.rate_key)) for g in self.groups))

    def references(self) -> list[tuple[Group, References]]:
        """(group, its references) of every group: what ``references.json`` holds
        (:func:`adrl.sweep.scale.write_references`)."""
        return [(g.group, g.references) for g in self.groups]


def resolve_sweep(spec: SweepSpec) -> ResolvedSweep:
    """Ask ``spec`` once per group for what running the sweep reads (module docstring); the
    block rates are left out (:meth:`ResolvedSweep.with_rates` adds the plan's)."""
    from adrl.results import eval_steps
    from adrl.sweep.decide.settings import seed_blocks

    groups = []
    for group in spec.groups:
        references = spec.references_for(group)
        race = spec.race_for(group, references)
        groups.append(ResolvedGroup(
            group=group, race=race, references=references,
            configs={aux: spec.trial_config(group, aux, spec.seeds[0])
                     for aux in group.aux_delays},
            hparams=spec.hparams_for(group.algo), samples=spec.samples(group),
            blocks=tuple(seed_blocks(race, spec.seeds)) if race is not None else ()))
    return ResolvedSweep(
        spec=spec, groups=tuple(groups),
        steps=tuple(eval_steps(spec.budget.total_steps, spec.budget.eval_interval)),
        window=spec.window, confirm_seeds=spec.confirm_seed_ids)
