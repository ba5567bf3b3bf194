"""A group's score scale: its random and delay-free references, from one rule.

The race's ε (``pruner.epsilon: 2%``, the default, is 2 % of |delay-free − random|) and the
report's normalized score ((Ret − random) / (delay-free − random)) read the same two numbers
of a group (env, Δ, p): :func:`group_references`. Each end is taken, in this order, from

1. the spec's ``references:`` for the env (``{random: R, delay_free: D}``, either key alone);
2. what adrl ships: a toy's exact solver (``adrl.tabular.references``) or the paper's 1M-step
   row of ``adrl/data/normalization_references.csv`` for the env;
3. for the random end only, and only where a delay-free end exists to pair it with: the
   random policy's mean evaluation return, measured by the sweep (:func:`measured_random`:
   the spec's seeds × ``eval_episodes`` episodes, a pure function of env, kwargs, Δ, p and
   seeds).

Without a delay-free end there is no scale: a share of it is undefined and the default ε is
0 (no comparison can end "equivalent"). The sweep writes what the rule gave every group to
``<sweep_dir>/references.json`` (:func:`write_references`), and the report normalizes a
group by that entry where the spec or the sweep's measurement supplied it, so the two never
disagree on a user's task. Nothing here imports Ray.
"""

from __future__ import annotations

import functools
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

REFERENCES_FILE = "references.json"
"""``<sweep_dir>/references.json``: group key → the rule's references (read by the report)."""

ENDS = ("random", "delay_free")


@dataclass(frozen=True)
class References:
    """The two ends of a group's score scale and where each came from.

    Attributes:
        random: the random policy's return (None: unknown).
        delay_free: the delay-free agent's return (None: unknown).
        random_source, delay_free_source: "spec", "solver", "paper" or "measured" ("" when
            the end is unknown).
    """

    random: float | None
    delay_free: float | None
    random_source: str = ""
    delay_free_source: str = ""

    @property
    def scale(self) -> float | None:
        """|delay-free − random|, or None when an end is unknown."""
        if self.random is None or self.delay_free is None:
            return None
        return abs(self.delay_free - self.random)

    @property
    def source(self) -> str:
        """One word when both ends share a source (``paper``), else ``delay-free: spec,
        random: measured``; ``none`` when neither is known."""
        a, b = self.delay_free_source, self.random_source
        if a == b:
            return a or "none"
        return ", ".join(f"{name}: {src or 'unknown'}"
                         for name, src in (("delay-free", a), ("random", b)))

    def as_json(self) -> dict[str, Any]:
        return {"random": self.random, "delay_free": self.delay_free,
                "random_source": self.random_source,
                "delay_free_source": self.delay_free_source, "source": self.source}


def shipped_references(env: str, delay: int, noise: float, env_kwargs: Mapping[str, Any]
                       ) -> tuple[float, float, str] | None:
    """(random, delay-free, source) that adrl ships for a task, or None.

    A toy's exact solver (the uniform-random and the optimal Δ-delayed evaluation return at
    action noise p, ``solver``), else the paper's row for the env (``paper``, at any noise:
    the paper publishes p = 0 only).
    """
    from adrl.envs import LOCAL_ENVS

    if env in LOCAL_ENVS:
        from adrl.tabular.references import toy_references

        ret_rand, ret_opt = toy_references(env, delay, noise, dict(env_kwargs))
        return ret_rand, ret_opt, "solver"
    row = _paper_rows().get(env)
    return None if row is None else (row[1], row[0], "paper")


def group_references(env: str, delay: int, noise: float, env_kwargs: Mapping[str, Any],
                     given: Mapping[str, float] | None = None,
                     measure: Callable[[], float] | None = None) -> References:
    """The one rule: a task's references (see the module docstring for the order).

    Args:
        env, delay, noise, env_kwargs: the task.
        given: the spec's ``references`` for this env (``random`` and/or ``delay_free``).
        measure: returns the measured random return; called only when the random end is
            neither given nor shipped and a delay-free end exists (None: leave it unknown).
    """
    given = given or {}
    shipped = shipped_references(env, delay, noise, env_kwargs)
    d, d_src = ((float(given["delay_free"]), "spec") if "delay_free" in given
                else (shipped[1], shipped[2]) if shipped else (None, ""))
    r, r_src = ((float(given["random"]), "spec") if "random" in given
                else (shipped[0], shipped[2]) if shipped else (None, ""))
    if r is None and d is not None and measure is not None:
        r, r_src = float(measure()), "measured"
    return References(r, d, r_src, d_src)


@functools.lru_cache(maxsize=64)
def _measured(env: str, delay: int, noise: float, kwargs_json: str, action_encoding: str,
              seeds: tuple[int, ...], episodes: int) -> float:
    from adrl.config import TrialConfig
    from adrl.trial import Trial

    config = TrialConfig(algo="random", env=env, delay=delay, aux_delay=None, noise=noise,
                         seed=seeds[0], total_steps=1, eval_interval=1,
                         eval_episodes=episodes, env_kwargs=json.loads(kwargs_json),
                         action_encoding=action_encoding)
    trial = Trial(config, seeds)
    try:
        records = trial.run()
    finally:
        trial.close()
    return float(sum(r[-1].return_mean for r in records) / len(records))


def measured_random(env: str, delay: int, noise: float, env_kwargs: Mapping[str, Any],
                    seeds: Sequence[int], episodes: int, action_encoding: str = "onehot"
                    ) -> float:
    """The random policy's mean evaluation return on a task (cached per process).

    One ``random`` trial of one env step per seed, then its evaluation: ``episodes`` episodes
    per seed, seed s's episode j reset with (s, "eval", j) and acted on by s's own generator
    (:class:`adrl.trial.Trial`), averaged over episodes and seeds. A pure function of its
    arguments: no worker count, timing or resume enters it.
    """
    return _measured(env, int(delay), float(noise), json.dumps(dict(env_kwargs),
                                                               sort_keys=True, default=str),
                     action_encoding, tuple(int(s) for s in seeds), int(episodes))


def references_table(groups: Iterable[tuple[Any, References]]) -> dict[str, dict[str, Any]]:
    """Group key → env, delay, noise and the rule's references, for each (group, its
    references) pair (:meth:`adrl.sweep.spec.ResolvedSweep.references`)."""
    return {g.key: {"env": g.env, "delay": g.delay, "noise": g.noise, **refs.as_json()}
            for g, refs in groups}


def write_references(sweep_dir: Path, groups: Iterable[tuple[Any, References]]) -> Path:
    """Write ``<sweep_dir>/references.json`` atomically (:func:`references_table`): what the
    race's ε was resolved from, and what the report normalizes a user's task by."""
    out = references_table(groups)
    path = Path(sweep_dir) / REFERENCES_FILE
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    tmp.write_text(json.dumps(out, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)
    return path


def epsilon_text(epsilon: float, fraction: float | None, refs: References | None) -> str:
    """The plan's words for one group's ε, e.g. ``2 % of |delay-free − random| = 3.1
    (paper)``, ``5 return units (spec)``, or the ε = 0 sentence."""
    if fraction is None:
        text = f"{epsilon:g} return units (spec)"
    elif refs is None or refs.scale is None:
        text = (f"{fraction * 100:g} % of |delay-free − random|, but this task has no "
                "delay-free reference")
    else:
        text = (f"{fraction * 100:g} % of |delay-free − random| = {epsilon:.3g} "
                f"({refs.source})")
    if epsilon == 0.0 or not math.isfinite(epsilon):
        text += ("; ε = 0: no comparison can end 'equivalent' (give pruner.epsilon in return "
                 "units or references: {random: R, delay_free: D})")
    return text


@functools.lru_cache(maxsize=1)
def _paper_rows() -> dict[str, tuple[float, float]]:
    """env → (delay-free, random) return of the shipped paper references."""
    import csv
    from importlib import resources

    text = resources.files("adrl").joinpath("data/normalization_references.csv").read_text()
    return {r["env"]: (float(r["delay_free_return"]), float(r["random_return"]))
            for r in csv.DictReader(text.splitlines())}
