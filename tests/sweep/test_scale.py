"""adrl.sweep.scale: one rule for a group's references, feeding the race's ε, the plan's ε
line and the report's normalized score (issue 30, item 5).

Every expected number is worked out by hand in the test: references R = −40 (random) and
D = −10 (delay-free) span |D − R| = 30, so the default 2 % share is ε = 0.6 and a return of
−25 normalizes to (−25 + 40) / 30 = 0.5.
"""

from __future__ import annotations

import json
from pathlib import Path

import pandas as pd
import pytest

from adrl.cli import build_parser
from adrl.errors import ConfigError
from adrl.results import write_table
from adrl.sweep.command import resolve
from adrl.sweep.cost.plan import epsilon_lines, make_plan
from adrl.sweep.scale import (
    REFERENCES_FILE,
    References,
    group_references,
    measured_random,
    references_table,
    write_references,
)
from adrl.sweep.spec import parse_spec, resolve_sweep

USERENVS = Path(__file__).resolve().parents[1] / "userenvs"
POINT, CHAIN = "myrobot:MyPoint-v0", "myrobot:MyChain-v0"


@pytest.fixture(autouse=True)
def _userenvs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(USERENVS))


def _spec(**kw):
    base = {"name": "u", "algo": "ad-sac", "envs": [POINT], "delays": [3], "noises": [0.1],
            "aux_delays": [0, 1], "profile": "smoke", "hparams": {"learning_starts": 100}}
    return parse_spec({**base, **kw})


def _never() -> float:
    raise AssertionError("the random end was measured although it was not needed")


# ---------------------------------------------------------------------------- the rule
def test_the_rule_on_hand_built_references():
    refs = group_references(POINT, 3, 0.1, {}, {"random": -40.0, "delay_free": -10.0}, _never)
    assert (refs.random, refs.delay_free, refs.scale, refs.source) == (-40.0, -10.0, 30.0,
                                                                        "spec")
    # Nothing given nor shipped: no delay-free end, so nothing is measured and there is no scale.
    none = group_references(POINT, 3, 0.1, {}, None, _never)
    assert none == References(None, None) and none.scale is None and none.source == "none"
    # A delay-free end alone: the random end is measured (here a stand-in returning −40).
    half = group_references(POINT, 3, 0.1, {}, {"delay_free": -10.0}, lambda: -40.0)
    assert half.scale == 30.0 and half.source == "delay-free: spec, random: measured"
    # The spec's end wins over a shipped one; the other end stays shipped (the paper's
    # HalfCheetah-v4 random return, −304.29).
    mixed = group_references("HalfCheetah-v4", 5, 0.0, {}, {"delay_free": 695.71}, _never)
    assert mixed.random == -304.29 and mixed.scale == pytest.approx(1000.0)
    assert mixed.source == "delay-free: spec, random: paper"
    # A toy keeps its exact solver, the paper env its row.
    from adrl.tabular.references import toy_references

    rand, opt = toy_references("toy-tradeoff", 5, 0.0, {})
    toy = group_references("toy-tradeoff", 5, 0.0, {}, None, _never)
    assert (toy.random, toy.delay_free, toy.source) == (rand, opt, "solver")
    assert group_references("Hopper-v4", 5, 0.0, {}).source == "paper"


def test_race_epsilon_is_the_share_of_the_spec_references():
    spec = _spec(references={"random": -40, "delay_free": -10})
    g = spec.groups[0]
    assert spec.race_for(g).epsilon == pytest.approx(0.02 * 30)  # the default 2 %
    five = _spec(references={"random": -40, "delay_free": -10},
                 pruner={"type": "race", "epsilon": "5%"})
    assert five.race_for(five.groups[0]).epsilon == pytest.approx(1.5)
    units = _spec(references={"random": -40, "delay_free": -10},
                  pruner={"type": "race", "epsilon": 4})
    assert units.race_for(units.groups[0]).epsilon == 4.0  # return units ignore the scale
    bare = _spec()
    assert bare.race_for(bare.groups[0]).epsilon == 0.0  # no reference: no scale, ε = 0
    # An explicit share needs a delay-free end; the message names the cure.
    with pytest.raises(ConfigError, match=r"'pruner\.epsilon'='2%'.*references"):
        _spec(pruner={"type": "race", "epsilon": "2%"})
    assert _spec(references={"delay_free": -10},
                 pruner={"type": "race", "epsilon": "2%"}).race is not None


def test_global_and_per_env_forms_and_the_identity():
    both = [POINT, CHAIN]
    glob = parse_spec({"name": "u", "algo": "ad-dqn", "envs": [CHAIN], "delays": [3],
                       "profile": "smoke", "hparams": {"learning_starts": 100},
                       "references": {"random": 0, "delay_free": 1}})
    assert dict(glob.references) == {CHAIN: {"random": 0.0, "delay_free": 1.0}}
    per = parse_spec({"name": "u", "algo": "ad-dqn", "envs": [CHAIN], "delays": [3],
                      "profile": "smoke", "hparams": {"learning_starts": 100},
                      "references": {CHAIN: {"random": 0, "delay_free": 1}}})
    assert per.identity() == glob.identity()  # the same references, written two ways
    plain = parse_spec({"name": "u", "algo": "ad-dqn", "envs": [CHAIN], "delays": [3],
                        "profile": "smoke", "hparams": {"learning_starts": 100}})
    assert "references" not in plain.identity()  # absent: existing identities unchanged
    assert glob.identity()["references"] == {CHAIN: {"random": 0.0, "delay_free": 1.0}}
    # Per env: each env its own, an env left out has none.
    spec = _spec(envs=both, algo="random", aux_delays="auto", hparams={},
                 references={POINT: {"random": -40, "delay_free": -10}})
    point, chain = (g for g in spec.groups)
    assert spec.references_for(point).scale == 30.0
    assert spec.references_for(chain, measure=False).scale is None
    two = _spec(envs=both, algo="random", aux_delays="auto", hparams={},
                references={"random": -40, "delay_free": -10})
    assert {two.references_for(g).scale for g in two.groups} == {30.0}
    # --env narrowing a per-env spec drops the entries of the envs it left out.
    narrowed = parse_spec({"name": "u", "algo": "random", "envs": both, "delays": [3],
                           "profile": "smoke", "references": {CHAIN: {"delay_free": 1}}},
                          {"envs": [POINT]})
    assert dict(narrowed.references) == {}


@pytest.mark.parametrize("value, key", [
    ([1, 2], r"'references' must be a mapping"),
    ({"random": "low", "delay_free": 1}, r"'references\.random'='low' must be a finite"),
    ({"random": 0, "delay_free": float("inf")}, r"'references\.delay_free'=inf must be"),
    ({"random": True, "delay_free": 1}, r"'references\.random'=True must be"),
    ({"random": 3, "delay_free": 3}, r"'references': random and delay_free are both 3"),
    ({"delay_free": "measure"}, r"'references\.delay_free'=measure is not supported"),
    ({"Ant-v4": {"random": 0, "delay_free": 1}}, r"'references\.Ant-v4': not one of the spec"),
    ({POINT: {"random": 0, "delay_fre": 1}}, rf"'references\.{POINT}\.delay_fre' is unknown"),
    ({POINT: 5}, rf"'references\.{POINT}' must be a mapping"),
    ({POINT: {"random": 0, "delay_free": 1}, "random": 0}, r"'references\.random': mixes"),
])
def test_bad_references_name_the_key(value, key):
    with pytest.raises(ConfigError, match=key):
        _spec(references=value)


def test_measured_random_is_a_pure_function_of_task_and_seeds():
    # The spec's seeds × eval_episodes: a block of seeds scores what each seed scores alone
    # (so no worker count or blocking can change it), and the rule calls it only when a
    # delay-free end needs it.
    both = measured_random(POINT, 3, 0.1, {}, (0, 1), 2)
    alone = [measured_random(POINT, 3, 0.1, {}, (s,), 2) for s in (0, 1)]
    assert both == (alone[0] + alone[1]) / 2
    assert both < 0.0  # MyPoint's reward is −|x| every step
    assert measured_random(POINT, 3, 0.1, {}, (1, 0), 2) == both
    spec = _spec(references={"delay_free": -10})
    refs = spec.references_for(spec.groups[0])
    assert refs.random == both and refs.source == "delay-free: spec, random: measured"
    assert spec.race_for(spec.groups[0]).epsilon == pytest.approx(0.02 * abs(-10 - both))


def test_measured_random_at_a_delay_longer_than_its_one_step_run():
    # The measuring trial runs one env step; its replay still holds the Δ+1 rows a delayed
    # step reads (it once refused Δ ≥ 4: "capacity=4 must be > max_delay=4").
    at_8 = measured_random(POINT, 8, 0.1, {}, (0, 1), 2)
    assert at_8 < 0.0 and at_8 == measured_random(POINT, 8, 0.1, {}, (1, 0), 2)


# ---------------------------------------------------------------------------- no borrowed ε
def _resolve(*argv: str):
    return resolve(build_parser().parse_args(["sweep", *argv]))[0]


def test_a_discrete_user_env_does_not_carry_acrobots_epsilon(capsys):
    spec = _resolve("--env", CHAIN, "--delay", "3", "--profile", "smoke")
    assert spec.algos == ("ad-dqn",)  # acrobot.yaml's design ...
    assert "epsilon" not in spec.pruner_args  # ... without its ε in Acrobot's return units
    assert spec.race.epsilon_fraction == 0.02 and spec.race_for(spec.groups[0]).epsilon == 0.0
    assert "borrows acrobot.yaml's design" in capsys.readouterr().err
    # An explicit --pruner-arg wins, and Acrobot itself keeps its spec's 5.
    given = _resolve("--env", CHAIN, "--delay", "3", "--profile", "smoke",
                     "--pruner-arg", "epsilon=3")
    assert given.race_for(given.groups[0]).epsilon == 3.0
    acro = _resolve("--env", "Acrobot-v1", "--delay", "3", "--profile", "smoke")
    assert acro.race_for(acro.groups[0]).epsilon == 5.0
    assert "borrows" not in capsys.readouterr().err


def test_a_user_spec_keeps_its_own_epsilon(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text(f"name: mine\nalgo: ad-dqn\nenvs: ['{CHAIN}']\ndelays: [3]\n"
                    "profile: smoke\nhparams: {learning_starts: 100}\n"
                    "pruner: {type: race, epsilon: 0.25}\n")
    spec = _resolve("--spec", str(path))
    assert spec.race_for(spec.groups[0]).epsilon == 0.25


# ---------------------------------------------------------------------------- the plan
def test_the_plan_prints_each_tasks_epsilon_and_its_source():
    spec = _spec(references={"random": -40, "delay_free": -10})
    text = make_plan(spec, 1, probe=False).describe(spec)
    assert f"ε {POINT} Δ=3 p=0.1: 2 % of |delay-free − random| = 0.6 (spec)" in text
    assert "ε = 0" not in text
    units = _spec(pruner={"type": "race", "epsilon": 5})
    assert epsilon_lines(resolve_sweep(units)) == [
        f"[sweep]   ε {POINT} Δ=3 p=0.1: 5 return units (spec)"]
    bare = _spec()
    (line,) = epsilon_lines(resolve_sweep(bare))
    assert "has no delay-free reference" in line
    assert line.endswith("ε = 0: no comparison can end 'equivalent' (give pruner.epsilon in "
                         "return units or references: {random: R, delay_free: D})")
    paper = parse_spec({"name": "p", "algo": "ad-sac", "envs": ["HalfCheetah-v4"],
                        "delays": [5], "profile": "smoke", "hparams": {"learning_starts": 100}})
    (line,) = epsilon_lines(resolve_sweep(paper))  # 2 % of 5322.74 + 304.29 = 112.5406
    assert line.endswith("2 % of |delay-free − random| = 113 (paper)")
    assert epsilon_lines(resolve_sweep(_spec(pruner="median"))) == []  # no race, no ε


# ---------------------------------------------------------------------------- the report
def _rows(env: str, aux: int, seed: int, final: float) -> list[dict]:
    tid = f"{env}-a{aux}-s{seed}"
    return [{"sweep": "u", "env": env, "delay": 3, "aux_delay": aux, "noise": 0.1,
             "algo": "ad-sac", "seed": seed, "trial_id": tid, "step": 1000 * (i + 1),
             "return_mean": final * (i + 1) / 4, "return_std": 0.0, "return_count": 2,
             "total_steps": 4000, "trial_state": "COMPLETE", "wall_s": float(i),
             "hparams": "{}", "adrl_version": "0.1.0", "git_commit": "abc"} for i in range(4)]


def _user_sweep(tmp_path: Path, spec) -> Path:
    rows = [*_rows(POINT, 0, 0, -25.0), *_rows(POINT, 0, 1, -25.0),
            *_rows(POINT, 1, 0, -19.0), *_rows(POINT, 1, 1, -19.0)]
    d = tmp_path / "sweep"
    write_table(pd.DataFrame(rows), d / "results.parquet")
    if spec is not None:
        write_references(d, resolve_sweep(spec).references())
    return d


def test_the_report_normalizes_a_user_env_by_the_references_the_race_used(tmp_path):
    from adrl.report.build import analyze_sweep

    spec = _spec(references={"random": -40, "delay_free": -10})
    d = _user_sweep(tmp_path, spec)
    stored = json.loads((d / REFERENCES_FILE).read_text())
    entry = stored[spec.groups[0].key]
    assert (entry["random"], entry["delay_free"], entry["source"]) == (-40.0, -10.0, "spec")
    _, a, refs = analyze_sweep(d, n_boot=50)
    per = a.per_aux_delay.set_index("aux_delay")
    # (−25 + 40) / 30 = 0.5 and (−19 + 40) / 30 = 0.7: the last evaluation is the score.
    assert per.loc[0, "score_mean"] == pytest.approx(0.5)
    assert per.loc[1, "score_mean"] == pytest.approx(0.7)
    assert set(per["scale"]) == {"normalized"} and set(per["reference"]) == {"spec@4000"}
    (ref,) = refs.values()
    assert (ref.ret_rand, ref.ret_df) == (-40.0, -10.0)
    # Without the sweep's file (or with a spec that gave none) the scores stay raw returns.
    raw = analyze_sweep(_user_sweep(tmp_path / "old", None), n_boot=50)[1].per_aux_delay
    assert set(raw["scale"]) == {"raw"} and raw["score_mean"].min() == pytest.approx(-25.0)
    none = analyze_sweep(_user_sweep(tmp_path / "none", _spec()), n_boot=50)[1].per_aux_delay
    assert set(none["scale"]) == {"raw"}


def test_the_report_uses_a_measured_random_end_as_stored(tmp_path):
    from adrl.report.build import analyze_sweep

    spec = _spec(references={"delay_free": -10})
    table = references_table(resolve_sweep(spec).references())
    rand = table[spec.groups[0].key]["random"]
    assert table[spec.groups[0].key]["random_source"] == "measured"
    d = _user_sweep(tmp_path, spec)
    per = analyze_sweep(d, n_boot=50)[1].per_aux_delay.set_index("aux_delay")
    assert per.loc[0, "score_mean"] == pytest.approx((-25.0 - rand) / (-10.0 - rand))
    # The report read the file, not a recomputation: an edited file changes the score.
    stored = json.loads((d / REFERENCES_FILE).read_text())
    stored[spec.groups[0].key]["random"] = -40.0
    (d / REFERENCES_FILE).write_text(json.dumps(stored))
    per = analyze_sweep(d, n_boot=50)[1].per_aux_delay.set_index("aux_delay")
    assert per.loc[0, "score_mean"] == pytest.approx(0.5)
