"""``adrl sweep``'s command layer: which spec a ``--spec`` means, overrides, the sweep directory."""

from __future__ import annotations

from pathlib import Path

import pytest

from adrl.cli import build_parser
from adrl.errors import ConfigError
from adrl.sweep import command
from adrl.sweep.command import (
    SPEC_DIR,
    default_sweep_dir,
    find_spec_file,
    overrides_from,
    resolve,
    shipped_specs,
)
from adrl.sweep.store.layout import design_changes


def sweep_args(*argv: str):
    """The namespace the real parser gives ``adrl sweep ARGV``."""
    return build_parser().parse_args(["sweep", *argv])


@pytest.fixture
def elsewhere(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A current directory with its own sweeps/toy.yaml and a file named ``toy``."""
    (tmp_path / "sweeps").mkdir()
    (tmp_path / "sweeps" / "toy.yaml").write_text("name: local-toy\n")
    (tmp_path / "toy").write_text("not a spec\n")
    monkeypatch.chdir(tmp_path)
    return tmp_path


def test_a_bare_name_is_the_packaged_spec_whatever_the_current_directory_holds(elsewhere):
    assert find_spec_file("toy", None) == SPEC_DIR / "toy.yaml"
    assert find_spec_file("acrobot", None) == SPEC_DIR / "acrobot.yaml"
    assert shipped_specs() == ["acrobot", "mujoco-stochastic", "mujoco-table1", "toy"]


def test_a_path_is_read_relative_to_the_current_directory(elsewhere):
    assert find_spec_file("sweeps/toy.yaml", None) == Path("sweeps/toy.yaml")
    (elsewhere / "mine.yml").write_text("name: mine\n")
    assert find_spec_file("mine.yml", None) == Path("mine.yml")
    assert find_spec_file(str(elsewhere / "mine.yml"), None) == elsewhere / "mine.yml"


def test_missing_paths_and_unknown_names_are_config_errors(elsewhere):
    with pytest.raises(ConfigError, match="no such file"):
        find_spec_file("nope.yaml", None)
    with pytest.raises(ConfigError, match="no such file"):
        find_spec_file("sub/toy", None)
    with pytest.raises(ConfigError, match=r"not a packaged spec.*'acrobot'.*'toy'"):
        find_spec_file("toyy", None)
    with pytest.raises(ConfigError, match="--spec or --env is required"):
        find_spec_file(None, None)


@pytest.mark.parametrize(("env", "stem"), [
    ("toy-tradeoff", "toy"), ("toy-stochastic,Acrobot-v1", "toy"),  # the first env decides
    ("Acrobot-v1", "acrobot"), ("Pendulum-v1", "mujoco-stochastic"),
])
def test_without_spec_the_env_picks_a_packaged_spec(elsewhere, env, stem):
    assert find_spec_file(None, env) == SPEC_DIR / f"{stem}.yaml"


def test_overrides_split_lists_and_parse_seeds():
    out = overrides_from(sweep_args("--env", "a-v1, b-v1", "--delay", "5,10", "--seeds", "0,2",
                                    "--pruner", "none"))
    assert out["envs"] == ["a-v1", "b-v1"] and out["delays"] == ["5", "10"]
    assert out["seeds"] == [0, 2] and out["pruner"] == {"type": "none"}
    assert out["noises"] is None and out["algo"] is None  # unset: keep the YAML's value
    assert overrides_from(sweep_args("--seeds", "3"))["seeds"] == 3
    with pytest.raises(ConfigError, match="--seeds"):
        overrides_from(sweep_args("--seeds", "three"))


def test_sweep_dir_is_named_after_the_spec_or_the_overridden_task():
    spec, d = resolve(sweep_args("--spec", "toy", "--profile", "smoke"))
    assert d == Path("runs/sweeps/toy-smoke")
    spec, d = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--delay", "3,4",
                                 "--aux-delays", "0..2"))
    assert [(g.delay, g.aux_delays) for g in spec.groups] == [(3, (0, 1, 2)), (4, (0, 1, 2))]
    assert d == Path("runs/sweeps/toy-tradeoff-d3+4-p0-ad-ql-smoke")
    assert default_sweep_dir(spec, sweep_args("--out", "x/y")) == Path("x/y")


def test_set_overrides_the_specs_hyperparameters():
    spec, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--set", "epsilon=0.3"))
    assert spec.hparams["epsilon"] == 0.3
    with pytest.raises(ConfigError):
        resolve(sweep_args("--spec", "toy", "--set", "no_such_key=1"))


def test_plan_only_prints_the_plan_and_writes_nothing(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, sweep_dir = command.run(sweep_args("--spec", "toy", "--profile", "smoke",
                                             "--plan-only", "--no-probe", "--workers", "2"))
    assert (code, sweep_dir) == (0, None)
    out = capsys.readouterr().out
    assert "toy-tradeoff_d5_p0_ad-ql" in out
    assert "would write to runs/sweeps/toy-smoke" in out
    assert list(tmp_path.iterdir()) == []


def test_set_on_a_several_algorithm_spec_reaches_the_algorithms_that_have_the_key(tmp_path):
    path = tmp_path / "multi.yaml"
    path.write_text("algos: [ad-ql, random]\nenvs: [toy-tradeoff]\ndelays: [3]\n"
                    "profile: smoke\nalgo_hparams: {ad-ql: {lr: 0.2}}\n")
    spec, d = resolve(sweep_args("--spec", str(path), "--set", "epsilon=0.3",
                                 "--set", "learning_starts=5"))
    assert spec.algo_hparams == {"ad-ql": {"lr": 0.2, "epsilon": 0.3, "learning_starts": 5},
                                 "random": {"learning_starts": 5}}
    hp = {g.algo: spec.trial_config(g, g.aux_delays[0], 0).hparams for g in spec.groups}
    assert (hp["ad-ql"].epsilon, hp["ad-ql"].lr, hp["random"].learning_starts) == (0.3, 0.2, 5)
    with pytest.raises(ConfigError, match="none of the algos"):
        resolve(sweep_args("--spec", str(path), "--set", "no_such_key=1"))
    _, d = resolve(sweep_args("--spec", str(path), "--delay", "3"))
    assert d == Path("runs/sweeps/toy-tradeoff-d3-p0-ad-ql+random-smoke")


def test_behavior_overrides_the_specs_rule():
    spec, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke"))
    assert spec.behavior == "paper"  # sweeps/toy.yaml says so
    spec, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--behavior", "delayed"))
    assert spec.behavior == "delayed"
    assert spec.trial_config(spec.groups[0], 0, 0).behavior == "delayed"
    with pytest.raises(SystemExit):
        sweep_args("--spec", "toy", "--behavior", "greedy")


# ----------------------------------------------------------------------------- --pruner
def test_pruner_of_the_specs_type_keeps_the_specs_arguments():
    plain, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke"))
    flagged, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--pruner", "race"))
    assert plain.pruner == flagged.pruner == "race"
    assert flagged.pruner_args == plain.pruner_args and plain.pruner_args["epsilon"] == 2.0
    assert flagged.race == plain.race and flagged.identity() == plain.identity()


def test_pruner_arg_sets_one_argument_and_another_type_starts_from_its_defaults():
    spec, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke",
                                 "--pruner-arg", "epsilon=3", "--pruner-arg", "rungs=[0.5,1.0]"))
    assert spec.pruner == "race" and spec.race.epsilon == 3.0
    assert spec.race.confidence == 0.95 and spec.pruner_args["seeds_step"] == 1  # kept
    assert spec.pruner_args["rungs"] == [0.5, 1.0]
    median, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--pruner", "median",
                                   "--pruner-arg", "warmup=0.25"))
    assert median.pruner == "median" and median.pruner_args == {"warmup": 0.25}
    with pytest.raises(ConfigError, match=r"'pruner\.nope' is unknown for the race"):
        resolve(sweep_args("--spec", "toy", "--pruner-arg", "nope=1"))
    with pytest.raises(ConfigError, match="must look like KEY=VALUE"):
        resolve(sweep_args("--spec", "toy", "--pruner-arg", "epsilon"))
    with pytest.raises(ConfigError, match="with --pruner"):
        resolve(sweep_args("--spec", "toy", "--pruner-arg", "type=median"))


def test_a_sweep_started_with_pruner_race_resumes_without_the_flag(tmp_path):
    """The acceptance of issue 22: ``adrl sweep --spec toy --pruner race`` and the same
    command without the flag are one design, so the directory accepts the second as a
    resume; a changed argument is still refused as a different design."""
    from adrl.sweep.store.layout import check_or_write_spec

    out = str(tmp_path / "sweep")
    first, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--pruner", "race",
                                  "--out", out))
    assert check_or_write_spec(Path(out), first) is False  # a new directory
    again, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--out", out))
    assert check_or_write_spec(Path(out), again) is True  # a resume, not a refusal
    changed, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--out", out,
                                    "--pruner-arg", "epsilon=3"))
    # A changed argument is a new design of the race: taken, and listed.
    assert check_or_write_spec(Path(out), changed) is True
    assert design_changes(Path(out)) == [["pruner_args", "race"]]


def test_the_resume_check_catches_a_flag_that_drops_the_specs_arguments(tmp_path, monkeypatch):
    """A broken copy of the merge (the old ``--pruner NAME`` → ``{type: NAME}``) makes the
    acceptance above fail: the flag's run and the plain run are then different designs."""
    from adrl.sweep.spec import parse as spec_parse
    from adrl.sweep.store.layout import check_or_write_spec

    out = tmp_path / "sweep"
    plain, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke"))
    check_or_write_spec(out, plain)
    monkeypatch.setattr(spec_parse, "merge_pruner", lambda data, override: override)
    dropped, _ = resolve(sweep_args("--spec", "toy", "--profile", "smoke", "--pruner", "race"))
    assert dropped.race.epsilon == 0.0  # the race's defaults, not toy.yaml's ε = 2
    check_or_write_spec(out, dropped)  # taken as a new design of the race, and said so
    assert design_changes(out) == [["pruner_args", "race"]]


# Two local-Ray sweeps, ~50 s here (the first trains, the second finds it finished): the slow
# tier; the default tier checks the same path without Ray above.
@pytest.mark.slow
def test_the_cli_resumes_a_pruner_race_sweep_without_the_flag(tmp_path, monkeypatch, capsys):
    from adrl.cli import main

    monkeypatch.chdir(tmp_path)
    common = ["sweep", "--spec", "toy", "--profile", "smoke", "--aux-delays", "3,4",
              "--out", "s", "--no-report", "--no-probe", "--workers", "1"]
    assert main([*common, "--pruner", "race"]) == 0
    capsys.readouterr()
    assert main(common) == 0  # without the flag: the same design, a resume
    log = capsys.readouterr().err
    assert "already finished, kept" in log and "different design" not in log
