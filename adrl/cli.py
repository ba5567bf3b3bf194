"""``adrl`` command line: argument parsing only; each subcommand is a thin call into a module."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from adrl.algos import ALGOS
from adrl.errors import ConfigError


def _train(args: argparse.Namespace) -> int:
    from adrl.config import TrialConfig, parse_env_kwargs, parse_overrides

    aux_delay = args.aux_delay  # None: 0 for the AD algorithms, absent for the others
    spec = ALGOS.get(args.algo)
    if aux_delay is None and spec is not None and spec.uses_aux_delay:
        aux_delay = 0
    seeds = _parse_seeds(args.seeds) if args.seeds is not None else None
    device = _check_device(args.device)
    config = TrialConfig(
        algo=args.algo,
        env=args.env,
        delay=args.delay,
        aux_delay=aux_delay,
        noise=args.noise,
        seed=seeds[0] if seeds else args.seed,
        total_steps=args.steps,
        eval_interval=args.eval_interval,
        eval_episodes=args.eval_episodes,
        behavior=args.behavior,
        eval_sample=args.eval_sample,
        torch_threads=args.torch_threads,
        hparams=parse_overrides(args.algo, args.set),
        env_kwargs=parse_env_kwargs(args.env_kwargs),
        train_delay=args.train_delay,
        eval_delay=args.eval_delay,
        action_encoding=args.action_encoding,
    )
    from adrl.envs import check_env

    for line in check_env(config.env, config.env_kwargs).warnings:  # checked, once, above
        print(f"[env] {config.env}: {line}", file=sys.stderr)
    # Imported late: the trial runner pulls in torch, which --help and bad flags don't need.
    from adrl.sweep.run import stop
    from adrl.trial.run_dir import Progress, train_in_dir

    out = Path(args.out)
    try:
        with stop.sigterm_as_stop():  # SIGTERM (SLURM, Kubernetes): one line, exit 143
            records = train_in_dir(config, out, seeds=seeds, device=device,
                                   progress=None if args.quiet else Progress(args.steps))
    except KeyboardInterrupt:
        if not stop.received():
            raise
        line = stop.stopped_line(f"the run in {out} is incomplete",
                                 "re-run the same command to train it again")
        print(("\n" if sys.stderr.isatty() else "") + f"adrl train: {line}", file=sys.stderr)
        return stop.EXIT_SIGTERM
    for seed, mine in zip(seeds or (config.seed,), records, strict=True):
        last = mine[-1]
        where = out if seeds is None else out / f"seed{seed}"
        print(f"seed {seed}: final eval return {last.return_mean:.2f} ± {last.return_std:.2f} "
              f"({last.return_count} episodes) at step {last.step}; results in {where}")
    return 0


def _parse_seeds(text: str) -> tuple[int, ...]:
    """``0,1,2`` or ``0..9`` → distinct seeds ≥ 0 (ConfigError naming --seeds otherwise)."""
    try:
        if ".." in text:
            lo, hi = (int(p) for p in text.split(".."))
            seeds = tuple(range(lo, hi + 1))
        else:
            seeds = tuple(int(p) for p in text.split(",") if p.strip())
    except ValueError:
        raise ConfigError(f"--seeds={text!r} must be a list like 0,1,2 or a range 0..9") from None
    if not seeds or min(seeds) < 0 or len(set(seeds)) != len(seeds):
        raise ConfigError(f"--seeds={text!r} must name distinct seeds >= 0")
    return seeds


def _check_device(name: str) -> str:
    """Refuse an unusable --device before any compute (CUDA asked for, none here)."""
    if name == "cpu":  # always usable; checking it would import torch (~1 s), which a
        return name  # tabular trial never needs
    from adrl.agents.nets import resolve_device

    try:
        resolve_device(name)
    except ValueError as err:
        raise ConfigError(f"--device: {err}") from None
    return name


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="adrl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)

    train = sub.add_parser("train", help="run one delayed-RL trial",
                           description="Train one agent on a delayed task; write config.json, "
                           "evals.csv and a final checkpoint to --out.")
    algos = ", ".join(f"{n} ({s.summary})" if s.summary else n for n, s in ALGOS.items())
    train.add_argument("--algo", required=True, help=f"algorithm: {algos}")
    train.add_argument("--env", required=True,
                       help="gymnasium id (e.g. Hopper-v4), adrl toy id, or module:EnvId "
                            "(a module of yours that registers EnvId, e.g. myrobot:MyPoint-v0)")
    train.add_argument("--delay", type=int, required=True, help="observation delay Δ >= 0")
    train.add_argument("--aux-delay", type=int, default=None,
                       help="auxiliary delay Δτ < Δ (AD algorithms; default 0 for them)")
    train.add_argument("--noise", type=float, default=0.0,
                       help="action-noise probability p in [0, 1]")
    train.add_argument("--steps", type=int, required=True, help="training env steps")
    train.add_argument("--seed", type=int, default=0)
    train.add_argument("--seeds", default=None,
                       help="train a block of seeds as one batched agent (0,1,2 or 0..9); "
                       "writes OUT/seed<s>/ per seed")
    train.add_argument("--device", default="cpu",
                       help="where the networks live: auto, cpu or cuda[:i] (default cpu)")
    train.add_argument("--out", required=True, help="output directory")
    train.add_argument("--eval-interval", type=int, default=5000)
    train.add_argument("--eval-episodes", type=int, default=5)
    train.add_argument("--behavior", choices=("paper", "delayed"), default=None,
                       help="paper: the paper's two-policy rule (uses x^τ_t); delayed: act on "
                       "x_t alone (default: the algorithm's, delayed for ad-sac, paper for "
                       "ad-dqn and ad-ql)")
    train.add_argument("--eval-sample", action="store_true",
                       help="evaluate with sampled rather than deterministic actions")
    train.add_argument("--torch-threads", type=int, default=1)
    train.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                       help="override a hyper-parameter (repeatable), e.g. --set lr=1e-3")
    train.add_argument("--quiet", action="store_true", help="no progress line")
    train.add_argument("--env-kwargs", action="append", default=[], metavar="NAME=VALUE",
                       help="env constructor argument, e.g. q=0.3 for toy-tradeoff (repeatable)")
    train.add_argument("--train-delay", choices=("constant", "random"), default="constant",
                       help="random: act on the freshest arrived state (Δ w.p. 0.9, else "
                            "uniform in [1, Δ])")
    train.add_argument("--eval-delay", choices=("constant", "random"), default="constant",
                       help="random: every evaluation also runs under random delays")
    train.add_argument("--action-encoding", choices=("onehot", "index"), default="onehot",
                       help="discrete actions in the augmented state: one-hot (n slots) or "
                            "their index (1 slot, as the AD-RL reference code; docs/dqn.md)")
    train.set_defaults(func=_train)

    report = sub.add_parser("report", help="write SWEEP_DIR/report (tables, plots, index.html)",
                            description="Build a sweep's report from its results table, or "
                            "compare the Δτ_best of two sweeps (--compare OLD NEW).")
    report.add_argument("sweep_dir", nargs="?", help="sweep directory (holds results.parquet)")
    report.add_argument("--compare", nargs=2, metavar=("OLD", "NEW"),
                        help="print which Δτ_best changed between two sweep directories")
    report.add_argument("--out", default=None, help="report directory (default SWEEP_DIR/report)")
    report.add_argument("--select", choices=("final", "auc"), default="final",
                        help="choose Δτ_best by the final evaluation or the area under the curve")
    report.add_argument("--seed", type=int, default=0, help="bootstrap seed")
    report.add_argument("--n-boot", type=int, default=2000, help="bootstrap replicates")
    report.add_argument("--no-plots", action="store_true", help="tables and pages only")
    report.set_defaults(func=_report)

    dash = sub.add_parser("dashboard", help="serve optuna-dashboard on a sweep's Optuna journal",
                          description="Start optuna-dashboard (localhost) on SWEEP_DIR's journal.")
    dash.add_argument("sweep_dir", help="sweep directory (holds optuna.journal)")
    dash.add_argument("--host", default="127.0.0.1")
    dash.add_argument("--port", type=int, default=8080)
    dash.set_defaults(func=_dashboard)

    sw = sub.add_parser("sweep", help="find the best auxiliary delay: Ray Tune + Optuna sweep",
                        description="Run (or resume) a sweep over Δτ candidates × seeds for "
                        "each (env, Δ, p, algo) group; YAML spec values can be overridden.")
    sw.add_argument("--spec", default=None,
                    help="YAML under sweeps/ (default: chosen by --env: toy/acrobot/mujoco)")
    sw.add_argument("--env", default=None,
                    help="env id(s), comma-separated: gymnasium ids, toys, or module:EnvId")
    sw.add_argument("--delay", default=None, help="delay(s) Δ, comma-separated")
    sw.add_argument("--noise", default=None, help="action-noise probability p (list ok)")
    sw.add_argument("--algo", default=None, help="algorithm (default: the spec's)")
    sw.add_argument("--aux-delays", default=None,
                    help="Δτ candidates: 0,2,4 or 0..5, auto, or suggest (adrl suggest's set "
                    "for each task ∪ {0}, from the shipped library and --library)")
    sw.add_argument("--library", action="append", default=[], metavar="DIR",
                    help="with --aux-delays suggest: finished sweep directories to learn from "
                    "too (repeatable; spec key library)")
    sw.add_argument("--seeds", default=None, help="seeds per candidate: a count or a list")
    sw.add_argument("--seeds-cap", type=int, default=None, metavar="N",
                    help="plan the race for up to N seeds (spec key pruner.seeds_cap): a run "
                    "of fewer spends less than α, and a later --seeds up to N continues the "
                    "same plan with its error rate kept (docs/race.md)")
    sw.add_argument("--profile", choices=("smoke", "quick", "paper"), default=None)
    sw.add_argument("--pruner", default=None,
                    help="the pruner's type (the spec's arguments are kept when it is the "
                    "spec's type; another type starts from its defaults)")
    sw.add_argument("--pruner-arg", action="append", default=[], metavar="KEY=VALUE",
                    help="one argument of the pruner, over the spec's (repeatable), e.g. "
                    "epsilon=2 or rungs=[0.5,1.0]")
    sw.add_argument("--confirm-seeds", type=int, default=None, metavar="N",
                    help="after the race, re-train Δτ_best and Δτ=0 on N fresh seeds and "
                    "report the out-of-sample gain next to the in-race one (spec key "
                    "confirm_seeds)")
    sw.add_argument("--env-kwargs", action="append", default=[], metavar="NAME=VALUE",
                    help="env constructor argument for every trial, e.g. q=0.3 (repeatable)")
    sw.add_argument("--behavior", choices=("paper", "delayed"), default=None,
                    help="override the spec's behaviour rule of AD agents (paper: the paper's "
                    "two-policy rule, reads x^τ_t; delayed: act on x_t alone)")
    sw.add_argument("--train-delay", choices=("constant", "random"), default=None)
    sw.add_argument("--eval-delay", choices=("constant", "random"), default=None)
    sw.add_argument("--action-encoding", choices=("onehot", "index"), default=None,
                    help="discrete actions in the augmented state: onehot or index")
    sw.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="fixed hyper-parameter override (repeatable)")
    sw.add_argument("--workers", type=int, default=None,
                    help="concurrent trials (default: all local cores / the cluster's CPUs)")
    sw.add_argument("--address", default=None,
                    help="existing Ray cluster (default: $RAY_ADDRESS, else local Ray)")
    sw.add_argument("--py-modules", default=None, metavar="PATH[,PATH]",
                    help="the user's code (.py files, package dirs, wheels) shipped to every "
                    "Ray worker, locally or on a cluster (spec key py_modules)")
    sw.add_argument("--out", default=None, help="sweep directory (default runs/sweeps/NAME)")
    sw.add_argument("--name", default=None, help="sweep name (default: the spec's)")
    sw.add_argument("--plan-only", action="store_true", help="print the plan and exit")
    sw.add_argument("--check", default=None, metavar="DIR",
                    help="check a sweep directory (table, log, journal, race.json, "
                    "checkpoints agree?), say what a resume would repair, change nothing; "
                    "exit 1 if anything needs repair")
    sw.add_argument("--no-probe", action="store_true", help="skip the throughput probe")
    sw.add_argument("--no-report", action="store_true", help="do not build the report after")
    sw.add_argument("--verbose", action="store_true", help="show Ray's own logs")
    sw.set_defaults(func=_sweep)

    sg = sub.add_parser("suggest", help="suggest Δτ and a candidate set before any compute",
                        description="Suggest an auxiliary delay Δτ and a candidate set for one "
                        "task from the published rows and finished sweeps (docs/suggest.md); "
                        "trains nothing.")
    sg.add_argument("--env", required=True,
                    help="env id: gymnasium id, adrl toy id, or module:EnvId")
    sg.add_argument("--delay", required=True, help="the task's delay Δ >= 1")
    sg.add_argument("--noise", type=float, default=0.0,
                    help="action-noise probability p in [0, 1] (default 0)")
    sg.add_argument("--algo", default=None,
                    help="AD algorithm (default: the one adrl sweep --env would race)")
    sg.add_argument("--env-kwargs", action="append", default=[], metavar="NAME=VALUE",
                    help="env constructor argument, e.g. q=0.3 (repeatable)")
    sg.add_argument("--library", nargs="+", default=[], metavar="DIR",
                    help="finished sweep directories (race.json) to learn from, beside the "
                    "published rows")
    sg.set_defaults(func=_suggest)
    return parser


def _sweep(args: argparse.Namespace) -> int:
    from adrl.sweep.command import run

    code, sweep_dir = run(args, sweep_suggester)
    # The sweep and report wings never import each other; the CLI chains them.
    if code == 0 and sweep_dir is not None and not args.no_report:
        rc = main(["report", str(sweep_dir)])
        if rc != 0:
            print(f"adrl sweep: the report failed (exit {rc}); results are in {sweep_dir}",
                  file=sys.stderr)
    return code


def sweep_suggester(env: str, delay: int, noise: float, algo: str, env_kwargs: Any,
                    library: Any) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """``aux_delays: suggest`` for one group (:data:`adrl.sweep.spec.parse.Suggester`):
    ``adrl suggest``'s candidate set (0 included) and the cells it learned from."""
    from adrl.suggest import Task, load_library, no_library_line, suggest

    task = Task(env, delay, noise, algo, env_kwargs)
    answer = suggest(task, load_library(library or ()))
    if answer is None:
        raise ConfigError(f"aux_delays: suggest: {no_library_line(task)}")
    return tuple(sorted({0, *answer.candidates})), tuple(c.label for c in answer.cells)


def _suggest(args: argparse.Namespace) -> int:
    from adrl.config import parse_env_kwargs
    from adrl.suggest import Task, load_library, no_library_line, suggest

    try:
        delay = int(args.delay)
    except ValueError:
        raise ConfigError(f"--delay {args.delay!r}: one delay Δ, an integer >= 1 (e.g. "
                          "--delay 50)") from None
    task = Task(args.env, delay, args.noise, args.algo or _default_algo(args.env),
                parse_env_kwargs(args.env_kwargs))
    answer = suggest(task, load_library(args.library or ()))
    if answer is None:
        print(f"adrl suggest: {no_library_line(task)}", file=sys.stderr)
        return 2
    print("\n".join(answer.lines()))
    return 0


def _default_algo(env: str) -> str:
    """The algorithm ``adrl sweep --env ENV`` would race: its default spec's ``algo``."""
    import yaml

    from adrl.sweep.command import find_spec_file

    return str(yaml.safe_load(find_spec_file(None, env).read_text())["algo"])


def _report(args: argparse.Namespace) -> int:
    from adrl.report.cli import run_report

    return run_report(args)


def _dashboard(args: argparse.Namespace) -> int:
    from adrl.report.cli import run_dashboard

    return run_dashboard(args)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``adrl`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except ConfigError as err:
        print(f"adrl: error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
