"""``adrl sweep``: command-line values → spec overrides, default spec and sweep directory.

The parser lives in :mod:`adrl.cli`; this module turns its namespace into a validated
:class:`~adrl.sweep.spec.SweepSpec` and a sweep directory, then runs it.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from importlib import resources
from pathlib import Path
from typing import Any

from adrl.errors import ConfigError
from adrl.sweep.spec import SweepSpec, driver_sys_path, load_spec, parse_aux_delays

# The shipped specs are package data, so a wheel install has them too. They are copies of the
# top-level sweeps/*.yaml (the files to read and edit; `make sync-data` copies them here and
# tests/test_package_data.py fails when the two differ).
SPEC_DIR = Path(str(resources.files("adrl") / "data" / "sweeps"))


def shipped_specs() -> list[str]:
    """Names of the packaged specs (``toy``, ``acrobot``, ...), sorted."""
    return sorted(p.stem for p in SPEC_DIR.glob("*.yaml"))


def find_spec_file(name: str | None, env: str | None) -> Path:
    """The YAML to read: ``--spec`` (a path or a packaged spec's name), else one chosen by env.

    ``--spec`` is a *path* when it contains a path separator or ends in ``.yaml`` / ``.yml``
    (relative to the current directory, e.g. ``sweeps/toy.yaml``); anything else is the *name*
    of a spec shipped in the package (``toy`` → ``adrl/data/sweeps/toy.yaml``), whatever the
    current directory holds. Without ``--spec`` the packaged spec is chosen by env: toy ids →
    ``toy``, discrete-action envs → ``acrobot``, continuous-action envs → ``mujoco-stochastic``.

    Raises:
        ConfigError: a path that is not a file, or a name that is not a packaged spec.
    """
    if name:
        if "/" in name or os.sep in name or name.endswith((".yaml", ".yml")):
            path = Path(name)
            if not path.is_file():
                raise ConfigError(f"--spec {name}: no such file")
            return path
        if not (SPEC_DIR / f"{name}.yaml").is_file():
            raise ConfigError(f"--spec {name}: not a packaged spec (one of {shipped_specs()}); "
                              "give a path (e.g. ./my-spec.yaml) for any other file")
        return SPEC_DIR / f"{name}.yaml"
    if not env:
        raise ConfigError("--spec or --env is required (e.g. --env Acrobot-v1 --delay 10)")
    from adrl.envs import LOCAL_ENVS, env_spaces

    first = env.split(",")[0].strip()
    if first in LOCAL_ENVS:
        stem = "toy"
    else:
        stem = "acrobot" if env_spaces(first).discrete else "mujoco-stochastic"
    return SPEC_DIR / f"{stem}.yaml"


def overrides_from(args: argparse.Namespace) -> dict[str, Any]:
    """Spec keys set on the command line (None = keep the YAML's value)."""
    out: dict[str, Any] = {
        "envs": _split(args.env),
        "delays": _split(args.delay),
        "noises": _split(args.noise),
        "algo": args.algo,
        "profile": args.profile,
        "aux_delays": parse_aux_delays(args.aux_delays) if args.aux_delays else None,
        "library": list(getattr(args, "library", None) or []) or None,
        "seeds": _seeds(args.seeds) if args.seeds else None,
        "name": args.name,
        "behavior": getattr(args, "behavior", None),
        "train_delay": getattr(args, "train_delay", None),
        "eval_delay": getattr(args, "eval_delay", None),
        "action_encoding": getattr(args, "action_encoding", None),
        "confirm_seeds": getattr(args, "confirm_seeds", None),
        # relative to the current directory (a spec file's own are read from its directory)
        "py_modules": [str(Path(p).resolve()) for p in _split(
            getattr(args, "py_modules", None)) or []] or None,
    }
    pruner_args = parse_pruner_args(getattr(args, "pruner_arg", None) or [])
    if getattr(args, "seeds_cap", None) is not None:
        pruner_args["seeds_cap"] = args.seeds_cap
    if args.pruner or pruner_args:  # merged over the spec's pruner (spec.merge_pruner)
        out["pruner"] = {**({"type": args.pruner} if args.pruner else {}), **pruner_args}
    if getattr(args, "env_kwargs", None):
        from adrl.config import parse_env_kwargs

        out["env_kwargs"] = parse_env_kwargs(args.env_kwargs)
    return out


def parse_pruner_args(items: list[str]) -> dict[str, Any]:
    """``--pruner-arg KEY=VALUE`` items → pruner arguments, values read as YAML scalars or
    lists (``epsilon=2``, ``rungs=[0.5,1.0]``, ``futility=false``).

    Raises:
        ConfigError: an item without ``=``, or ``type`` (that is ``--pruner``).
    """
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ConfigError(f"--pruner-arg {item!r} must look like KEY=VALUE")
        if key == "type":
            raise ConfigError("--pruner-arg type=...: give the pruner's type with --pruner")
        try:
            out[key] = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"--pruner-arg {item!r}: {raw!r} is not a YAML value") from None
    return out


def default_sweep_dir(spec: SweepSpec, args: argparse.Namespace) -> Path:
    """``runs/sweeps/<spec name>-<profile>``, or named after the task when it was overridden."""
    if args.out:
        return Path(args.out)
    if args.env or args.delay or args.noise:
        envs = "+".join(sorted({g.env for g in spec.groups}))
        delays = "+".join(str(d) for d in sorted({g.delay for g in spec.groups}))
        noises = "+".join(f"{p:g}" for p in sorted({g.noise for g in spec.groups}))
        stem = f"{envs}-d{delays}-p{noises}-{'+'.join(spec.algos)}"
    else:
        stem = spec.name
    stem = re.sub(r"[^A-Za-z0-9_.+-]", "_", f"{stem}-{spec.budget.profile}")
    return Path("runs") / "sweeps" / stem


def resolve(args: argparse.Namespace, suggester: Any = None) -> tuple[SweepSpec, Path]:
    """Spec (with overrides and ``--set`` hyper-parameters) and sweep directory;
    ``suggester``: where ``aux_delays: suggest`` gets its candidates
    (:data:`adrl.sweep.spec.parse.Suggester`)."""
    if getattr(args, "py_modules", None):  # the env named below may live there
        driver_sys_path([str(Path(p).resolve()) for p in _split(args.py_modules) or []])
    path = find_spec_file(args.spec, args.env)
    overrides = overrides_from(args)
    if not args.spec:
        overrides = borrowed_epsilon(path, overrides)
    spec = load_spec(path, overrides, suggester)
    if args.set:  # command-line hyper-parameters win over the YAML's and the profile's
        import dataclasses

        from adrl.config import parse_overrides
        from adrl.sweep.spec import check_trials

        if len(spec.algos) == 1:
            hp = {**spec.hparams, **parse_overrides(spec.algos[0], args.set)}
            spec = dataclasses.replace(spec, hparams=hp)
        else:  # each KEY=VALUE goes to the algorithms that have KEY, winning over the YAML
            spec = dataclasses.replace(spec, algo_hparams=_set_per_algo(spec, args.set))
        check_trials(spec)
    return spec, default_sweep_dir(spec, args)


def borrowed_epsilon(path: Path, overrides: dict[str, Any], stream: Any = None
                     ) -> dict[str, Any]:
    """``overrides`` that unset a shipped spec's ε in return units for an env it was not
    written for.

    Without ``--spec``, an env outside adrl's toys borrows a shipped spec by its action space
    (:func:`find_spec_file`) for its algorithm and budgets; that spec's ``pruner.epsilon: 5.0``
    is in its own env's return units (Acrobot's), meaningless on another task. It is
    replaced by the default, a share of the task's own score scale (its ``references``;
    ε = 0 without them, which the plan says). ``--pruner-arg epsilon=…`` still wins, and so
    does an env the spec lists.
    """
    import yaml

    from adrl.envs import LOCAL_ENVS

    envs = overrides.get("envs") or []
    raw = yaml.safe_load(path.read_text()) or {}
    pruner = raw.get("pruner")
    own = set(raw.get("envs") or [])
    foreign = [e for e in envs if e not in own and e not in LOCAL_ENVS]
    given = overrides.get("pruner") or {}
    if not isinstance(pruner, dict):
        return overrides
    epsilon = pruner.get("epsilon")
    if (not foreign or "epsilon" in given or isinstance(epsilon, bool)
            or not isinstance(epsilon, (int, float))):
        return overrides
    if given.get("type", pruner.get("type")) == pruner.get("type"):
        print(f"[sweep] {foreign[0]} borrows {path.name}'s design, whose pruner.epsilon: "
              f"{epsilon:g} is in {' / '.join(sorted(own)) or 'its env'}'s return units: ε is the "
              "default share of this task's own score scale instead (--pruner-arg "
              "epsilon=X sets it in its return units)", file=stream or sys.stderr)
    return {**overrides, "pruner": {**given, "epsilon": None}}


def _set_per_algo(spec: SweepSpec, items: list[str]) -> dict[str, dict[str, Any]]:
    """``--set KEY=VALUE`` for a several-algorithm spec: typed per algorithm having KEY."""
    from adrl.config import parse_overrides
    from adrl.sweep.spec import hyperparam_names

    out = {algo: dict(spec.algo_hparams.get(algo, {})) for algo in spec.algos}
    for item in items:
        key = item.partition("=")[0]
        owners = [a for a in spec.algos if key in hyperparam_names(a)]
        if not owners:
            raise ConfigError(f"--set {key}: a hyper-parameter of none of the algos "
                              f"{list(spec.algos)}")
        for algo in owners:
            out[algo].update(parse_overrides(algo, [item]))
    return {algo: hp for algo, hp in out.items() if hp}


def run(args: argparse.Namespace, suggester: Any = None) -> tuple[int, Path | None]:
    """Run ``adrl sweep``; returns (exit code, sweep dir when it finished). ``suggester``: as
    :func:`resolve`'s."""
    from adrl.sweep.cost.plan import make_plan

    if getattr(args, "check", None):
        from adrl.sweep.check import run_check

        code, lines = run_check(Path(args.check))
        print("\n".join(lines))
        return code, None
    spec, sweep_dir = resolve(args, suggester)
    print_env_warnings(spec)
    for g in spec.groups:
        if g.suggested_from:
            print(f"[sweep] {g.key}: racing the suggested Δτ set {list(g.aux_delays)} (adrl "
                  f"suggest, from {len(g.suggested_from)} cell(s): "
                  f"{'; '.join(g.suggested_from)})", flush=True)
    if args.plan_only:
        plan = make_plan(spec, args.workers or _cpus(), probe=not args.no_probe)
        print(plan.describe(spec))
        from adrl.sweep.cost.simulator import plan_lines

        print("\n".join(plan_lines(spec, plan.workers, dict(plan.rates) or None)))
        print(f"[sweep] would write to {sweep_dir}")
        return 0, None
    from adrl.sweep.store.lock import check_free

    check_free(sweep_dir)  # a second sweep is refused before Ray & co. are even imported
    from adrl.sweep.run import stop
    from adrl.sweep.run.runner import (
        SweepFailed,
        SweepInterrupted,
        SweepPreflightError,
        SweepStorageError,
        run_sweep,
    )

    try:
        with stop.sigterm_as_stop():  # SIGTERM (SLURM, Kubernetes) stops it as Ctrl-C does
            run_sweep(spec, sweep_dir, workers=args.workers, address=args.address,
                      probe=not args.no_probe, verbose=args.verbose)
    except (SweepInterrupted, KeyboardInterrupt) as err:
        if stop.received():
            print(f"[sweep] {stop.stopped_line(f'state saved in {sweep_dir}')}",
                  file=sys.stderr)
            return stop.EXIT_SIGTERM, None
        print(f"[sweep] {err}" if isinstance(err, SweepInterrupted) else
              "[sweep] interrupted; re-run the same command to resume", file=sys.stderr)
        return 130, None
    except SweepStorageError as err:
        print(f"[sweep] {err}", file=sys.stderr)
        return 1, None
    except SweepPreflightError as err:  # a node cannot build the envs: nothing failed
        print(f"adrl: error: {err}", file=sys.stderr)
        return 2, None
    except SweepFailed as err:
        print(f"[sweep] {err}", file=sys.stderr)
        return 1, None
    return 0, sweep_dir


def print_env_warnings(spec: SweepSpec, stream: Any = None) -> None:
    """Gymnasium's env-checker warnings of the spec's envs, each once (adrl.envs.check_env
    collected them when the spec was read; trials build their envs without the checker)."""
    from adrl.envs import check_env

    for env in dict.fromkeys(g.env for g in spec.groups):
        for line in check_env(env, spec.env_kwargs).warnings:
            print(f"[env] {env}: {line}", file=stream or sys.stderr)


def _cpus() -> int:
    return os.cpu_count() or 1


def _split(value: str | None) -> list[str] | None:
    if value is None:
        return None
    return [v.strip() for v in str(value).split(",") if v.strip()]


def _seeds(value: str) -> Any:
    value = value.strip()
    if "," in value:
        return [int(v) for v in value.split(",") if v.strip()]
    try:
        return int(value)
    except ValueError as err:
        raise ConfigError(f"--seeds {value!r} must be a count (3) or a list (0,1,2)") from err
