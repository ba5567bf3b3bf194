"""Reading a sweep spec: a YAML file and command-line overrides → a validated :class:`SweepSpec`.

:func:`parse_spec` reads the keys in one fixed order, each step a reader of
:mod:`adrl.sweep.spec.keys` or a check across keys, so a spec with several problems always
reports the same first one; then it builds one trial config per group (:func:`check_trials`)
and checks the pruner's arguments, so a bad env, hyper-parameter or pruner argument fails
before any compute (or Ray) starts.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from adrl.errors import ConfigError
from adrl.sweep.spec import keys
from adrl.sweep.spec.design import Budget, Group, SearchParam, SweepSpec, hyperparam_names


def load_spec(path: str | Path, overrides: Mapping[str, Any] | None = None,
              suggester: Suggester | None = None) -> SweepSpec:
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
    return parse_spec(raw, overrides, suggester)


Suggester = Callable[[str, int, float, str, Mapping[str, Any], Sequence[str]],
                     tuple[tuple[int, ...], tuple[str, ...]]]
"""``aux_delays: suggest``'s source: (env, Δ, p, algo, env kwargs, library dirs) → (the
candidates to race, the labels of the cells they came from); raises ConfigError where the
library has nothing for the task. The CLI passes ``adrl suggest``'s rule
(:func:`adrl.cli.sweep_suggester`): the sweep wing does not import that wing."""


def parse_spec(raw: Mapping[str, Any], overrides: Mapping[str, Any] | None = None,
               suggester: Suggester | None = None) -> SweepSpec:
    """Validate a spec mapping (as read from YAML) with optional overrides.

    Args:
        suggester: where ``aux_delays: suggest`` gets its candidates (:data:`Suggester`);
            None refuses that value.

    Raises:
        ConfigError: naming the offending key.
    """
    data = with_overrides(raw, overrides)
    _check_top_keys(data)
    py_modules = keys.py_modules(data.get("py_modules"))
    if py_modules:  # the envs below are checked on the driver: it imports them from there
        driver_sys_path(py_modules)
    algos = keys.algos(data)
    envs, delays, noises = _task_axes(data)
    budget, n_seeds = keys.budget(data)
    seeds = keys.seeds(data.get("seeds", n_seeds))
    hparams = _shared_hparams(data, budget, algos)
    algo_hparams = keys.algo_hparams(data.get("algo_hparams"), algos)
    search = _search(data, hparams, algos)
    groups = _groups(data, envs, delays, noises, algos, suggester)
    sampler, sampler_seed = _sampler(data, search)
    num_samples = _num_samples(data, groups, search)
    pruner, pruner_args = _pruner(data, raw, search)
    window = _score_window(data)
    race = _race(pruner, pruner_args, search, len(seeds), window)
    spec = SweepSpec(
        name=keys.name(data.get("name", "sweep")),
        groups=groups,
        seeds=seeds,
        budget=budget,
        hparams=hparams,
        algo_hparams=algo_hparams,
        search=search,
        num_samples=num_samples,
        sampler=sampler,
        sampler_seed=sampler_seed,
        pruner=pruner,
        pruner_args=pruner_args,
        retries=keys.as_int("retries", data.get("retries", 2), 0),
        behavior=keys.behavior(data.get("behavior")),
        checkpoint_every=keys.as_int("checkpoint_every", data.get("checkpoint_every", 1), 1),
        score_window=window,
        race=race,
        env_kwargs=keys.env_kwargs(data.get("env_kwargs")),
        train_delay=str(data.get("train_delay", "constant")),
        eval_delay=str(data.get("eval_delay", "constant")),
        action_encoding=str(data.get("action_encoding", "onehot")),
        device=keys.device(data.get("device", "cpu")),
        resources=keys.resources(data.get("resources")),
        confirm_seeds=keys.as_int("confirm_seeds", data.get("confirm_seeds", 0), 0),
        py_modules=py_modules,
        references=keys.references(data.get("references"), envs,
                                   narrowed=(overrides or {}).get("envs") is not None),
    )
    _check_confirm_seeds(spec)
    check_trials(spec)
    _check_pruner(spec)
    return spec


# ---------------------------------------------------------------------------- the steps
def with_overrides(raw: Mapping[str, Any], overrides: Mapping[str, Any] | None) -> dict[str, Any]:
    """The spec's keys with the command line's over them (None: not given)."""
    data = dict(raw)
    for key, value in (overrides or {}).items():
        if value is not None:
            if key == "pruner":
                value = merge_pruner(data, value)
            data[key] = value
            if key == "algo":  # `--algo X` narrows a several-algorithm spec to X
                data.pop("algos", None)
    return data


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


def _check_top_keys(data: Mapping[str, Any]) -> None:
    """Every key is a spec key, and the required ones are there."""
    unknown = sorted(set(data) - keys.TOP_KEYS)
    if unknown:
        raise ConfigError(f"spec key {unknown[0]!r} is unknown; allowed: "
                          f"{sorted(keys.TOP_KEYS)}")
    for key in keys.REQUIRED:
        if key not in data:
            raise ConfigError(f"spec key {key!r} is missing")


def _task_axes(data: Mapping[str, Any]) -> tuple[list[str], list[int], list[float]]:
    """``envs``, ``delays`` and ``noises``: the task grid's axes."""
    envs = keys.str_list("envs", data["envs"])
    delays = keys.int_list("delays", data["delays"], low=0)
    noises = keys.float_list("noises", data.get("noises", [0.0]))
    for p in noises:
        if not 0.0 <= p <= 1.0:
            raise ConfigError(f"spec key 'noises': {p} must be in [0, 1]")
    return envs, delays, noises


def _shared_hparams(data: Mapping[str, Any], budget: Budget, algos: Sequence[str]
                    ) -> dict[str, Any]:
    """``hparams`` with the profile's budget-tied values over them; with several algorithms,
    each key must be a hyper-parameter of one of them."""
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
    return hparams


def _search(data: Mapping[str, Any], hparams: Mapping[str, Any], algos: Sequence[str]
            ) -> tuple[SearchParam, ...]:
    """``search``: one algorithm's extra dimensions, none of them fixed under ``hparams``,
    and never Δτ (the ``aux_delays`` grid is)."""
    search = keys.search(data.get("search") or {})
    if search and len(algos) > 1:
        raise ConfigError("spec key 'search' needs one 'algo' (the algorithms' hyper-parameters "
                          f"differ); got algos {list(algos)}")
    clash = sorted(set(hparams) & {s.name for s in search})
    if clash:
        raise ConfigError(f"spec key 'search': {clash[0]!r} is also fixed under 'hparams'")
    if "aux_delay" in {s.name for s in search}:
        raise ConfigError("spec key 'search': Δτ is searched through 'aux_delays', not 'search'")
    return search


def _groups(data: Mapping[str, Any], envs: Sequence[str], delays: Sequence[int],
            noises: Sequence[float], algos: Sequence[str],
            suggester: Suggester | None = None) -> tuple[Group, ...]:
    """envs × delays × noises × algos, in that order, each with its Δτ candidates (with
    ``aux_delays: suggest``, the suggester's per group)."""
    from adrl.algos import ALGOS

    library = keys.str_list("library", data["library"]) if data.get("library") else []
    if data.get("aux_delays") == "suggest":
        if suggester is None:
            raise ConfigError("spec key 'aux_delays': suggest needs adrl's library of finished "
                              "races: run it through `adrl sweep` (or list the candidates)")
        kwargs = keys.env_kwargs(data.get("env_kwargs"))
        groups = []
        for env in envs:
            for delay in delays:
                for noise in noises:
                    for algo in algos:
                        if not ALGOS[algo].uses_aux_delay:
                            groups.append(Group(env, delay, float(noise), algo, (None,)))
                            continue
                        sug, cells = suggester(env, delay, float(noise), algo, kwargs, library)
                        groups.append(Group(env, delay, float(noise), algo,
                                            keys.aux_delays(list(sug), delay, True),
                                            tuple(cells)))
        return tuple(groups)
    if library:
        raise ConfigError("spec key 'library' is read by aux_delays: suggest only")

    if not any(ALGOS[a].uses_aux_delay for a in algos) and data.get("aux_delays") not in (
            "auto", None):
        raise ConfigError("spec key 'aux_delays' is only used by AD algorithms")
    groups = []
    for env in envs:
        for delay in delays:
            for noise in noises:
                for algo in algos:
                    cands = keys.aux_delays(data.get("aux_delays", "auto"), delay,
                                            ALGOS[algo].uses_aux_delay)
                    groups.append(Group(env, delay, float(noise), algo, cands))
    if not groups:
        raise ConfigError("spec keys 'envs' × 'delays' × 'noises' make an empty grid")
    return tuple(groups)


def _sampler(data: Mapping[str, Any], search: Sequence[SearchParam]) -> tuple[str, int]:
    """``sampler``: its resolved type (``auto``: TPE with a search, else the grid) and seed."""
    sampler_cfg = data.get("sampler") or {}
    if isinstance(sampler_cfg, str):
        sampler_cfg = {"type": sampler_cfg}
    sampler = sampler_cfg.get("type", "auto")
    if sampler not in keys.SAMPLERS:
        raise ConfigError(f"spec key 'sampler.type': {sampler!r} is unknown; choose "
                          f"{keys.SAMPLERS}")
    if sampler == "auto":
        sampler = "tpe" if search else "grid"
    if sampler == "grid" and search:
        raise ConfigError("spec key 'sampler.type': grid cannot search continuous 'search' keys")
    return sampler, keys.as_int("sampler.seed", sampler_cfg.get("seed", 0), 0)


def _num_samples(data: Mapping[str, Any], groups: Sequence[Group],
                 search: Sequence[SearchParam]) -> int:
    """``num_samples`` of a search; without one, the largest group's Δτ grid."""
    n_cands = max(len(g.aux_delays) for g in groups)
    num_samples = keys.as_int("num_samples",
                              data.get("num_samples", n_cands if not search else 8), 1)
    # The grid is exhausted exactly once (SweepSpec.samples).
    return num_samples if search else n_cands


def _pruner(data: Mapping[str, Any], raw: Mapping[str, Any], search: Sequence[SearchParam]
            ) -> tuple[str, dict[str, Any]]:
    """``pruner``: a registered name and its arguments (checked by :func:`_check_pruner`)."""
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
    return pruner, {k: v for k, v in pruner_cfg.items() if k != "type"}


def _score_window(data: Mapping[str, Any]) -> int | None:
    """``score.window``: evaluations averaged into a seed's score (None: the default)."""
    score_cfg = data.get("score") or {}
    if not isinstance(score_cfg, Mapping) or set(score_cfg) - {"window"}:
        raise ConfigError("spec key 'score' must be a mapping with only 'window'")
    window = score_cfg.get("window")
    return None if window is None else keys.as_int("score.window", window, 1)


def _race(pruner: str, pruner_args: Mapping[str, Any], search: Sequence[SearchParam],
          n_seeds: int, window: int | None) -> Any:
    """The race's settings when the pruner is ``race`` (it needs the Δτ grid), else None."""
    if pruner != "race":
        return None
    from adrl.sweep.decide.settings import parse_race

    if search:
        raise ConfigError("spec key 'pruner.type': the race compares the Δτ grid; with "
                          "'search' use another pruner (e.g. median)")
    return parse_race(pruner_args, n_seeds, window)


def _check_confirm_seeds(spec: SweepSpec) -> None:
    """``confirm_seeds`` confirms a race's answer: it needs the race."""
    if spec.confirm_seeds and spec.race is None:
        raise ConfigError(f"spec key 'confirm_seeds'={spec.confirm_seeds} confirms a race's "
                          f"answer: it needs pruner: race (this spec's pruner is {spec.pruner})")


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


def _check_pruner(spec: SweepSpec) -> None:
    """The pruner's arguments against the budget: the race's rungs and an explicit ε share
    (which needs each group's score scale), or the pruner built once."""
    from adrl.sweep.decide.pruners import make_pruner

    race, budget, pruner_args = spec.race, spec.budget, spec.pruner_args
    if race is None:
        make_pruner(spec.pruner, pruner_args, budget)  # bad arguments fail here
        return
    from adrl.results import eval_steps
    from adrl.sweep.decide.settings import rung_steps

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


# ---------------------------------------------------------------------------- the command line
def parse_aux_delays(text: str) -> list[int] | str:
    """Command-line Δτ list: ``"0,2,4"``, ``"0..5"`` (inclusive), ``"auto"`` or ``"suggest"``
    (``adrl suggest``'s set for each group, ∪ {0})."""
    text = text.strip()
    if text in ("auto", "suggest") or ".." in text:
        return text
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError as err:
        raise ConfigError(f"--aux-delays {text!r} must look like 0,1,2 or 0..5, auto or "
                          "suggest") from err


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
