"""SAC family: each algorithm's own defaults (n-step as its authors define it), ``--set
n_step`` overrides, and the paper's budget rule — the same amount of gradient descent for every
method, so π in AD-SAC gets half the actor steps of a baseline's actor (docs/sac.md)."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from adrl.agents.sac_parts import SacHyperparams
from adrl.algos import ALGOS, AlgoSpec
from adrl.cli import main as cli_main
from adrl.config import TrialConfig, parse_overrides
from adrl.envs import env_spaces
from tests import registry_cases as rc
from tests.agents.sac_testing import FakeReplay, value_batch

S, A = 3, 1  # Pendulum-v1


def _sac_family(spec: AlgoSpec) -> bool:
    return spec.family == "sac"


# The SAC family from the registry, less the members whose budget and defaults are their
# authors' own, each tested in its own module.
OWN_RULES = {
    "dcac": "the authors' defaults and a Δ-step backup on V critics (tests/agents/test_dcac.py)",
    "dida": "a SAC expert, then imitation: its budget is two phases (tests/agents/test_dida.py)",
    "vdpo": "a reference SAC at its authors' n = 3 and α₀ = 1, plus a belief and KL steps "
            "(tests/agents/test_vdpo.py)",
}
SAC_ALGOS = rc.algos(_sac_family, OWN_RULES)
# The n of each algorithm's TD target in its source: the paper adds multi-step returns to
# AD-SAC only; SAC (Haarnoja et al. 2018) and BPQL (Kim et al. 2023, the authors' code) are
# 1-step. A new member of the family must say its n here (a KeyError fails until it does).
AUTHORS_N_STEP = {"ad-sac": 3, "a-sac": 1, "sac": 1, "bpql": 1}
# Which view an algorithm's critic asks the replay for besides x_t: BPQL's is s_t (Δτ = 0).
CRITIC_AUX = {"bpql": 0}


def test_every_sac_algorithm_of_the_registry_is_checked_or_excluded_by_name():
    assert rc.uncovered(SAC_ALGOS, _sac_family, OWN_RULES) == []
    assert {"ad-sac", "a-sac", "bpql", "sac"} <= set(SAC_ALGOS)
    # A broken copy: a list that lost bpql is reported, and so is a stale exclusion.
    assert rc.uncovered([a for a in SAC_ALGOS if a != "bpql"], _sac_family, OWN_RULES) == [
        "bpql"]
    with pytest.raises(ValueError, match="name no algorithm"):
        rc.algos(_sac_family, {**OWN_RULES, "a-dqn": "not a SAC"})


def _documented_defaults() -> dict[str, dict[str, float]]:
    """docs/sac.md's "Per-algorithm defaults" table: algo → {field: value} that differ from
    the shared column (every `name` followed by a number in the row's second cell)."""
    text = (Path(__file__).parents[2] / "docs" / "sac.md").read_text()
    section = text.split("### Per-algorithm defaults", 1)[1].split("\n### ", 1)[0]
    out: dict[str, dict[str, float]] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 3 or not cells[0].startswith("`"):
            continue
        values = {m[0]: float(m[1]) for m in re.findall(r"`(\w+)` ([0-9.e+-]+)", cells[1])}
        for algo in re.findall(r"`([\w-]+)`", cells[0]):
            out[algo] = values
    return out


def test_the_documented_per_algorithm_defaults_name_real_fields():
    documented = _documented_defaults()
    assert set(AUTHORS_N_STEP) <= set(documented)
    assert documented["bpql"] == {"n_step": 1, "critic_lr": 3e-4, "alpha_lr": 3e-4,
                                  "init_alpha": 1.0, "learning_starts": 10_000}
    names = {f.name for f in dataclasses.fields(SacHyperparams)}
    assert all(set(v) <= names for v in documented.values())


@pytest.mark.parametrize("algo", SAC_ALGOS)
def test_each_algorithm_has_its_documented_defaults_and_otherwise_the_shared_ones(algo):
    """Each Hyperparams() is the shared SAC defaults except exactly the fields docs/sac.md
    lists for it (its authors' n-step; BPQL's learning rates, α₀ and warm-up too)."""
    hp = ALGOS[algo].load().Hyperparams()
    own = _documented_defaults()[algo]
    assert isinstance(hp, SacHyperparams) and hp.n_step == AUTHORS_N_STEP[algo] == own["n_step"]
    shared = SacHyperparams()
    for f in dataclasses.fields(SacHyperparams):
        expected = own.get(f.name, getattr(shared, f.name))
        assert getattr(hp, f.name) == pytest.approx(expected), f.name
    config = TrialConfig(algo=algo, env="Pendulum-v1", delay=3,
                         aux_delay=0 if algo == "ad-sac" else None, seed=0,
                         total_steps=hp.learning_starts + 1000)
    assert config.hparams == hp


@pytest.mark.parametrize("algo", SAC_ALGOS)
@pytest.mark.parametrize("n", [1, 3, 5])
def test_set_n_step_overrides_the_default_and_reaches_the_replay(algo, n):
    overrides = parse_overrides(algo, [f"n_step={n}", "hidden=4", "learning_starts=10"])
    config = TrialConfig(algo=algo, env="Pendulum-v1", delay=3,
                         aux_delay=1 if algo == "ad-sac" else None, seed=0, total_steps=100,
                         hparams=overrides)
    assert config.hparams.n_step == n
    agent = ALGOS[algo].load().build(config, env_spaces("Pendulum-v1"))
    replay = FakeReplay(value_batch(S, A, agent.delay, 1 if algo == "ad-sac" else
                                    CRITIC_AUX.get(algo)))
    agent.update(replay, 10)
    assert [c["n_step"] for c in replay.calls] == [n]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_cli_set_n_step_is_recorded(tmp_path):
    out = tmp_path / "run"
    rc = cli_main(["train", "--algo", "bpql", "--env", "Pendulum-v1", "--delay", "2",
                   "--steps", "30", "--eval-interval", "30", "--eval-episodes", "1", "--quiet",
                   "--set", "n_step=3", "--set", "learning_starts=10", "--set", "batch_size=4",
                   "--set", "hidden=4", "--out", str(out)])
    assert rc == 0
    hparams = json.loads((out / "config.json").read_text())["config"]["hparams"]
    assert hparams["n_step"] == 3


N_UPDATES = 100


def _adam_steps(opt, params) -> int:
    """The Adam steps taken on ``params`` (all the same count; 0 if never stepped)."""
    steps = {int(opt.state[p]["step"]) if p in opt.state else 0 for p in params}
    assert len(steps) == 1, steps
    return steps.pop()


def _run(algo: str, **hp) -> dict[str, int]:
    """Adam steps per network (and per temperature) over N_UPDATES updates."""
    aux = 0 if ALGOS[algo].uses_aux_delay else None
    config = TrialConfig(algo=algo, env="Pendulum-v1", delay=3, aux_delay=aux, seed=0,
                         total_steps=1000,
                         hparams={"hidden": (4,), "batch_size": 3, "learning_starts": 4, **hp})
    agent = ALGOS[algo].load().build(config, env_spaces("Pendulum-v1"))
    replay = FakeReplay(value_batch(S, A, agent.delay, CRITIC_AUX.get(algo, aux)))
    for step in range(0, 4 + N_UPDATES):  # 4 warm-up steps, then N_UPDATES updates
        agent.update(replay, step)
    assert len(replay.calls) == N_UPDATES
    nets = [("critic", "critic_opt"), ("actor", "actor_opt"), ("alpha", "actor_opt"),
            ("aux_actor", "aux_actor_opt"), ("aux_alpha", "aux_actor_opt")]
    return {name: _adam_steps(getattr(agent, opt), list(getattr(agent, name).parameters()))
            for name, opt in nets if hasattr(agent, name)}


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
@pytest.mark.parametrize("actor_every", [1, 2])
def test_same_gradient_descent_for_every_method_and_half_the_actor_steps_for_pi(actor_every):
    """Per env step after the warm-up: one critic step (both twins) for every method; one
    policy step for every method — a baseline's actor takes them all, AD-SAC splits them by a
    fair coin between π and π^τ, so π gets half; each temperature steps with its actor."""
    ad = _run("ad-sac", actor_every=actor_every)
    baselines = {algo: _run(algo, actor_every=actor_every)
                 for algo in SAC_ALGOS if not ALGOS[algo].uses_aux_delay}
    assert {"a-sac", "sac", "bpql"} <= set(baselines)
    n = N_UPDATES
    for counts in baselines.values():
        assert counts == {"critic": n, "actor": n, "alpha": n}
    assert ad["critic"] == n
    assert ad["actor"] + ad["aux_actor"] == n  # the same total of policy steps
    # π: about half a baseline actor's steps (the coin's schedule is fixed; a fair coin
    # falls outside [0.3 n, 0.7 n] with probability < 1e-4 at n = 100)
    assert 0.3 * n <= ad["actor"] <= 0.7 * n
    assert ad["alpha"] == ad["actor"] and ad["aux_alpha"] == ad["aux_actor"]


@pytest.mark.smoke  # ≳ 0.5 s: `make test` runs it, the inner loop `make test-fast` does not
def test_autotune_off_takes_no_temperature_steps():
    ad = _run("ad-sac", autotune=False)
    base = _run("bpql", autotune=False)
    assert ad["alpha"] == ad["aux_alpha"] == base["alpha"] == 0
    assert ad["actor"] > 0 and base["actor"] == N_UPDATES
