"""The user's code on every worker: py_modules → Ray's runtime env, the pre-flight, setup errors.

Unit: the runtime env, the pre-flight comparison on hand-built node reports, setup errors as
Tune hands them, the all-failed rule and the CLI's exit codes. Smoke (one local Ray session):
a trial that cannot import the user's module stops the sweep in one line and records no
failure; the pre-flight catches the same first. Slow: a 2-node loopback cluster sweeps a user
module that only the runtime env gives its workers, to the 1-worker table value for value.
"""

from __future__ import annotations

import argparse
import io
import json
import shutil
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from adrl.errors import ConfigError, DivergenceError
from adrl.sweep.run import cluster
from adrl.sweep.run.cluster import NodeReport, SweepPreflightError, compare
from adrl.sweep.spec import driver_sys_path

USERENVS = Path(__file__).resolve().parents[2] / "userenvs"
SPACES = {"state_dim": 5, "action_dim": 2, "discrete": True, "n_actions": 2,
          "action_low": [0.0, 0.0], "action_high": [0.0, 0.0], "action_encoding": "onehot"}
ENV = "myrobot:MyChain-v0"
DRIVER = NodeReport("driver", {"adrl": "0.1.0", "gymnasium": "1.4.0"},
                    {ENV: {"spaces": SPACES, "fingerprint": "ab" * 8, "user": True,
                           "code": "myrobot 1.0 sha256:111111111111"},
                     "toy-tradeoff": {"spaces": SPACES, "fingerprint": "cd" * 8,
                                      "user": False, "code": "adrl 0.1.0"}})


def _node(ip: str = "10.0.0.7", **changes) -> NodeReport:
    envs = {k: dict(v) for k, v in DRIVER.envs.items()}
    versions = dict(DRIVER.versions)
    for key, value in changes.items():
        if key in versions:
            versions[key] = value
        else:
            envs[ENV][key] = value
    return NodeReport(ip, versions, envs)


def user_module(tmp_path: Path, name: str = "myrobot.py") -> Path:
    """tests/userenvs/myrobot.py copied into an empty directory nothing imports from."""
    d = tmp_path / "usercode"
    d.mkdir(exist_ok=True)
    shutil.copy(USERENVS / "myrobot.py", d / name)
    return d / name


# ---------------------------------------------------------------------------- py_modules
def test_runtime_env_ships_each_py_module_and_nothing_without_them(tmp_path):
    f = user_module(tmp_path)
    pkg = tmp_path / "mypkg"
    pkg.mkdir()
    assert cluster.runtime_env(()) is None
    assert cluster.runtime_env((str(f), str(pkg))) == {"py_modules": [str(f), str(pkg)]}


def test_driver_sys_path_puts_the_modules_directories_first(tmp_path, monkeypatch):
    f = user_module(tmp_path)
    pkg = tmp_path / "deep" / "mypkg"
    pkg.mkdir(parents=True)
    monkeypatch.setattr(sys, "path", ["/elsewhere", str(f.parent)])
    driver_sys_path((str(f), str(pkg)))
    assert sys.path == [str(f.parent), str(pkg.parent), "/elsewhere"]


def test_spec_key_py_modules_is_resolved_checked_and_out_of_the_identity(tmp_path, monkeypatch):
    from adrl.sweep.spec import load_spec, parse_spec

    f = user_module(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))
    raw = {"name": "t", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
           "profile": "smoke"}
    spec_file = f.parent / "spec.yaml"  # a spec's relative paths: from its own directory
    spec_file.write_text(json.dumps({**raw, "py_modules": ["./myrobot.py"]}))
    monkeypatch.chdir(tmp_path)
    spec = load_spec(spec_file)
    assert spec.py_modules == (str(f.resolve()),)
    assert str(f.parent.resolve()) == sys.path[0]  # the driver imports it from there
    assert spec.identity() == parse_spec(raw).identity()  # where code comes from: not identity
    for bad in (["./nope.py"], "./nope.py"):
        with pytest.raises(ConfigError, match=r"spec key 'py_modules': \./nope\.py does not"):
            parse_spec({**raw, "py_modules": bad})
    with pytest.raises(ConfigError, match="spec key 'py_modules'"):
        parse_spec({**raw, "py_modules": [3]})
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(ConfigError, match=r"notes\.txt must be a \.py file"):
        parse_spec({**raw, "py_modules": ["notes.txt"]})


def test_the_py_modules_flag_is_read_from_the_current_directory(tmp_path, monkeypatch):
    from adrl.cli import build_parser
    from adrl.sweep.command import overrides_from

    f = user_module(tmp_path)
    monkeypatch.chdir(f.parent)
    args = build_parser().parse_args(["sweep", "--spec", "toy", "--py-modules",
                                      "myrobot.py,./myrobot.py"])
    assert overrides_from(args)["py_modules"] == [str(f), str(f)]
    assert overrides_from(build_parser().parse_args(["sweep", "--spec", "toy"]))[
        "py_modules"] is None


def test_ray_session_gives_ray_the_runtime_env_locally_and_by_address(tmp_path, monkeypatch):
    import ray

    from adrl.sweep.run.runner import ray_session

    f = user_module(tmp_path)
    seen: list[dict] = []
    monkeypatch.setattr(ray, "is_initialized", lambda: False)
    monkeypatch.setattr(ray, "init", lambda **kw: seen.append(kw))
    monkeypatch.setattr(ray, "cluster_resources", lambda: {"CPU": 3.0})
    monkeypatch.setattr(ray, "shutdown", lambda: None)
    (tmp_path / "s").mkdir()
    for address in (None, "ray://head:10001"):
        with ray_session(tmp_path / "s", 1, address, py_modules=(str(f),)) as cpus:
            assert cpus == 3
    assert [kw.get("address") for kw in seen] == [None, "ray://head:10001"]
    assert all(kw["runtime_env"] == {"py_modules": [str(f)]} for kw in seen)
    with ray_session(tmp_path / "s", 1, None):
        pass
    assert "runtime_env" not in seen[-1]  # nothing to ship: no runtime env to set up


# ---------------------------------------------------------------------------- pre-flight
def test_identical_nodes_pass_the_preflight():
    assert compare(DRIVER, [_node("10.0.0.7"), _node("10.0.0.8")]) is None


@pytest.mark.parametrize("node, expected", [
    (NodeReport("10.0.0.8", error="ModuleNotFoundError: No module named 'adrl'"),
     "node 10.0.0.8 cannot run adrl's check (ModuleNotFoundError: No module named 'adrl'); "
     "install adrl 0.1.0 on every node"),
    (_node("10.0.0.8", gymnasium="1.0.0"),
     "node 10.0.0.8 runs gymnasium 1.0.0, the driver 1.4.0: install gymnasium==1.4.0 on "
     "every node"),
    (_node("10.0.0.8", adrl="0.0.9"),
     "node 10.0.0.8 runs adrl 0.0.9, the driver 0.1.0: install adrl==0.1.0"),
    (NodeReport("10.0.0.8", DRIVER.versions, {
        **DRIVER.envs, ENV: {"error": "env='myrobot:MyChain-v0': cannot import module "
                                      "'myrobot'"}}),
     "node 10.0.0.8 cannot build env 'myrobot:MyChain-v0' (env='myrobot:MyChain-v0': cannot "
     "import module 'myrobot'); ship it with py_modules: [./myrobot.py] (or --py-modules "
     "./myrobot.py) or install it on every node"),
    (_node("10.0.0.8", code="myrobot 0.9 sha256:222222222222"),
     "node 10.0.0.8 has other code for env 'myrobot:MyChain-v0' (myrobot 0.9 "
     "sha256:222222222222; the driver: myrobot 1.0 sha256:111111111111)"),
    (_node("10.0.0.8", spaces={**SPACES, "state_dim": 7}),
     "node 10.0.0.8 builds env 'myrobot:MyChain-v0' with other spaces (state_dim=7, actions "
     "Discrete(2); the driver: state_dim=5, actions Discrete(2))"),
    (_node("10.0.0.8", fingerprint="ef" * 8),
     "node 10.0.0.8 steps env 'myrobot:MyChain-v0' differently from the driver (fingerprint "
     f"{'ef' * 8}; the driver: {'ab' * 8})"),
], ids=["no-adrl", "gymnasium", "adrl", "import", "code", "spaces", "fingerprint"])
def test_a_differing_node_is_one_line_naming_it_and_the_cure(node, expected):
    line = compare(DRIVER, [_node("10.0.0.7"), node])
    assert line is not None and "\n" not in line
    assert line.startswith("pre-flight: ") and expected in line, line


def test_with_py_modules_the_cure_names_what_was_shipped():
    node = NodeReport("10.0.0.9", DRIVER.versions, {**DRIVER.envs, ENV: {"error": "x"}})
    line = compare(DRIVER, [node], ["/home/u/other.py"])
    assert line is not None and "node 10.0.0.9" in line
    assert "py_modules ships [other.py]" in line


def test_the_first_node_that_differs_is_named():
    line = compare(DRIVER, [_node("10.0.0.7"), _node("10.0.0.8", fingerprint="00" * 8),
                            _node("10.0.0.9", gymnasium="0.1")])
    assert line is not None and "10.0.0.8" in line and "10.0.0.9" not in line


def test_the_driver_report_is_what_check_env_found(tmp_path, monkeypatch):
    f = user_module(tmp_path)
    monkeypatch.setattr(sys, "path", [str(f.parent), *sys.path])
    from adrl.envs import check_env

    checks = {ENV: check_env(ENV, {"n": 6}), "toy-tradeoff": check_env("toy-tradeoff")}
    report = cluster.driver_report(checks)
    assert report.envs[ENV]["fingerprint"] == checks[ENV].fingerprint
    assert report.envs[ENV]["spaces"]["state_dim"] == 6  # the kwargs' spaces
    assert report.envs[ENV]["user"] and not report.envs["toy-tradeoff"]["user"]
    assert report.envs[ENV]["code"].startswith("myrobot 1.0 sha256:")
    json.dumps(report.envs)  # plain values: what a node's report is compared with
    other = cluster.driver_report({ENV: check_env(ENV, {"n": 7})})
    assert compare(report, [other]) is not None  # other kwargs: other spaces


# ---------------------------------------------------------------------------- trial errors
def _ray_error(cause: BaseException):
    from ray.exceptions import RayTaskError

    return RayTaskError("train_segment", "Traceback ...\n", cause).as_instanceof_cause()


def test_setup_errors_are_told_from_a_candidates_own_failure():
    line = "node 10.0.0.8: cannot build env 'myrobot:MyChain-v0' on this worker (x); cure"
    assert cluster.is_setup_error(_ray_error(SweepPreflightError(line))) == line
    assert cluster.is_setup_error(SweepPreflightError(line)) == line
    assert "No module named 'myrobot'" in cluster.is_setup_error(
        _ray_error(ModuleNotFoundError("No module named 'myrobot'")))
    assert "cannot import" in cluster.is_setup_error(_ray_error(ConfigError("cannot import")))
    # Tune's text of an unpicklable error
    assert cluster.is_setup_error(f"Traceback ...\nSweepPreflightError: {line}\n") == line
    for own in (DivergenceError("loss is nan"), ValueError("bad"), OSError(28, "full")):
        assert cluster.is_setup_error(_ray_error(own)) is None
        assert cluster.is_setup_error(own) is None
    assert cluster.is_setup_error("Traceback ...\nDivergenceError: nan\n") is None
    assert cluster.is_setup_error(None) is None
    try:  # an error merely raised while an ImportError was handled is not a setup error
        try:
            raise ImportError("optional speedup missing")
        except ImportError:
            raise DivergenceError("nan") from None
    except DivergenceError as err:
        assert cluster.is_setup_error(err) is None


def test_a_trainable_turns_an_env_it_cannot_build_into_one_line_naming_the_node():
    with pytest.raises(SweepPreflightError) as info:
        with cluster.setup_errors(ENV, ()):
            raise ConfigError("env='myrobot:MyChain-v0': cannot import module 'myrobot'")
    text = str(info.value)
    assert "\n" not in text and "cannot build env 'myrobot:MyChain-v0'" in text
    assert "ship it with py_modules: [./myrobot.py]" in text
    assert text.startswith(("node ", "a worker"))
    with pytest.raises(DivergenceError):  # a candidate's own failure passes through
        with cluster.setup_errors(ENV, ()):
            raise DivergenceError("nan")


# ---------------------------------------------------------------------------- all failed
def test_a_sweep_whose_every_candidate_failed_has_no_answer(tmp_path):
    from adrl.sweep.run.runner import all_failed
    from adrl.sweep.spec import parse_spec
    from adrl.sweep.store import layout

    spec = parse_spec({"name": "t", "algo": "ad-ql", "envs": ["toy-tradeoff"],
                       "delays": [3, 4], "aux_delays": [0, 1], "profile": "smoke"})
    empty = pd.DataFrame()
    a, b = (layout.race_root(tmp_path) / g.key for g in spec.groups)
    layout.write_failed(a, {0, 1})
    assert not all_failed(spec, tmp_path, empty)  # the second group has candidates left
    layout.write_failed(b, {0})
    assert not all_failed(spec, tmp_path, empty)
    layout.write_failed(b, {0, 1})
    assert all_failed(spec, tmp_path, empty)
    # an Optuna-pruned sweep: by its trials' states in the table
    tpe = parse_spec({"name": "t", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3],
                      "aux_delays": [0, 1], "profile": "smoke", "pruner": "median"})
    rows = pd.DataFrame({"env": ["toy-tradeoff"] * 2, "delay": [3, 3], "noise": [0.0, 0.0],
                         "algo": ["ad-ql"] * 2, "trial_state": ["FAILED", "FAILED"]})
    assert all_failed(tpe, tmp_path / "x", rows)
    rows.loc[1, "trial_state"] = "PRUNED"
    assert not all_failed(tpe, tmp_path / "x", rows)


def _args(**kw) -> argparse.Namespace:
    from adrl.cli import build_parser

    return build_parser().parse_args(["sweep", "--spec", "toy", "--no-probe", "--out",
                                      str(kw.pop("out"))])


@pytest.mark.parametrize("error, code", [
    (SweepPreflightError("pre-flight: node 10.0.0.8 cannot build env 'm:E'; cure"), 2),
    ("failed", 1)])
def test_the_cli_exits_2_on_a_preflight_error_and_1_when_everything_failed(
        tmp_path, monkeypatch, capsys, error, code):
    from adrl.sweep import command
    from adrl.sweep.run import runner

    if error == "failed":
        error = runner.SweepFailed("every candidate of every group failed; no answer")

    def fail(*a, **k):
        raise error

    monkeypatch.setattr(runner, "run_sweep", fail)
    rc, out = command.run(_args(out=tmp_path / "s"))
    assert (rc, out) == (code, None)
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].endswith(str(error)) and "Traceback" not in "".join(err)


# ---------------------------------------------------------------------------- on Ray
def _chain_spec(tmp_path: Path, **changes):
    from adrl.sweep.spec import parse_spec

    f = user_module(tmp_path)
    raw = {"name": "user", "algo": "ad-dqn", "envs": [ENV], "delays": [2],
           "aux_delays": [0, 1], "profile": "smoke", "py_modules": [str(f)],
           "pruner": {"type": "race", "epsilon": 0.1},
           "profiles": {"smoke": {"total_steps": 400, "eval_interval": 200,
                                  "eval_episodes": 1, "seeds": 2}},
           "hparams": {"learning_starts": 100, "batch_size": 16}}
    raw.update(changes)
    return parse_spec(raw)


@pytest.mark.smoke
def test_a_trial_that_cannot_import_the_users_module_stops_the_sweep_and_fails_nothing(
        ray_local, tmp_path, monkeypatch):
    # The session was started before the spec: its workers have neither the module nor a
    # runtime env shipping it. With the pre-flight out of the way, the first trial's error
    # stops the sweep at once, in one line, and no candidate is recorded as failed.
    monkeypatch.setattr(sys, "path", list(sys.path))
    spec = _chain_spec(tmp_path, retries=4)
    monkeypatch.setattr(cluster, "preflight", lambda spec, checks: [])
    out = io.StringIO()
    t0 = time.perf_counter()
    with pytest.raises(SweepPreflightError) as info:
        from adrl.sweep.run.runner import run_sweep

        run_sweep(spec, tmp_path / "s", probe=False, stream=out)
    wall = time.perf_counter() - t0
    line = str(info.value)
    assert "\n" not in line and f"cannot build env {ENV!r} on this worker" in line, line
    assert line.startswith("node "), line
    assert not list((tmp_path / "s").rglob("failed.json"))
    assert "failed after" not in out.getvalue() and "leaves the race" not in out.getvalue()
    # stopped at the first error, not after each trial's 4 retries
    tries = [f.read_text().count("Failure #") for f in (tmp_path / "s").rglob("error.txt")]
    assert tries and max(tries) == 1, tries
    assert wall < 60, wall


@pytest.mark.smoke
def test_the_preflight_names_the_node_that_cannot_import_the_users_module(
        ray_local, tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "path", list(sys.path))
    spec = _chain_spec(tmp_path)
    from adrl.sweep.run.runner import run_sweep

    with pytest.raises(SweepPreflightError) as info:
        run_sweep(spec, tmp_path / "s", probe=False, stream=io.StringIO())
    ip = ray_local.util.get_node_ip_address()
    line = str(info.value)
    assert line.startswith(f"pre-flight: node {ip} cannot build env {ENV!r}"), line
    assert "cannot import module 'myrobot'" in line and "\n" not in line
    assert not (tmp_path / "s" / "race").exists()  # nothing trained, nothing failed


@pytest.mark.smoke
def test_a_sweep_in_which_every_candidate_failed_raises_sweep_failed(ray_local, tmp_path):
    from adrl.sweep.run.runner import SweepFailed, run_sweep
    from adrl.sweep.spec import parse_spec

    # a-ql diverges at its first evaluation (q_init overflows): its one candidate fails
    spec = parse_spec({"name": "all-fail", "algo": "a-ql", "envs": ["toy-tradeoff"],
                       "delays": [3], "retries": 0, "profile": "smoke",
                       "hparams": {"q_init": 1e308, "lr": 0.5},
                       "profiles": {"smoke": {"total_steps": 400, "eval_interval": 200,
                                              "eval_episodes": 1, "seeds": 2}}})
    with pytest.raises(SweepFailed, match="every candidate of every group failed"):
        run_sweep(spec, tmp_path / "s", probe=False, stream=io.StringIO())


@pytest.mark.slow
def test_a_two_node_cluster_sweeps_a_user_module_only_the_runtime_env_ships(tmp_path,
                                                                           monkeypatch):
    # Neither node can import myrobot (its directory is on no node's path, nor the driver's
    # cwd): only py_modules' runtime env gives it to them. The table equals a 1-worker local
    # run's value for value.
    from ray.cluster_utils import Cluster

    from adrl.results import read_table
    from adrl.sweep.run.runner import run_sweep

    monkeypatch.setattr(sys, "path", list(sys.path))
    spec = _chain_spec(tmp_path, profiles={"smoke": {"total_steps": 1000, "eval_interval": 250,
                                                     "eval_episodes": 1, "seeds": 2}})
    cluster_ = Cluster(initialize_head=True, head_node_args={
        "num_cpus": 1, "include_dashboard": False})
    cluster_.add_node(num_cpus=1)
    log = io.StringIO()
    try:
        assert _importable_on_each_node(cluster_.address) == [False, False]  # the control
        run_sweep(spec, tmp_path / "cluster", address=cluster_.address, probe=False,
                  stream=log)
    finally:
        cluster_.shutdown()
    assert "pre-flight: 2 node(s) build every env as the driver does" in log.getvalue()
    run_sweep(spec, tmp_path / "one", workers=1, probe=False, stream=io.StringIO())
    not_values = ["wall_s", "git_commit"]
    on_cluster = read_table(tmp_path / "cluster").drop(columns=not_values)
    assert len(on_cluster) and set(on_cluster["env"]) == {ENV}
    pd.testing.assert_frame_equal(on_cluster,
                                  read_table(tmp_path / "one").drop(columns=not_values))


def _importable_on_each_node(address: str) -> list[bool]:
    """Whether a task without a runtime env can import myrobot, on each node."""
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    def importable() -> bool:
        import importlib.util

        return importlib.util.find_spec("myrobot") is not None

    ray.init(address=address, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=0)(importable)
        return ray.get([task.options(scheduling_strategy=NodeAffinitySchedulingStrategy(
            n["NodeID"], soft=False)).remote() for n in ray.nodes() if n["Alive"]])
    finally:
        ray.shutdown()
