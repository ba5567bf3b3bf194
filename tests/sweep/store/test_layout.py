"""The sweep directory: spec guard, Optuna storage, Ray's temp dir, reaping a dead session.

The race's rung bookkeeping (``race_root``, ``read_failed``, ...) is tested with the race.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from adrl.errors import ConfigError
from adrl.results import journal_path
from adrl.sweep.spec import parse_spec
from adrl.sweep.store.layout import (
    SPEC_FILE,
    _alive,
    check_or_write_spec,
    open_storage,
    ray_temp_dir,
    reap_stale_ray,
)

RAW = {"name": "s", "algo": "ad-ql", "envs": ["toy-tradeoff"], "delays": [3], "noises": [0.0],
       "aux_delays": [0, 1], "profile": "smoke"}


def test_a_new_directory_records_the_spec_and_a_rerun_is_a_resume(tmp_path):
    spec = parse_spec(RAW)
    d = tmp_path / "sweep"
    assert check_or_write_spec(d, spec) is False
    meta = json.loads((d / SPEC_FILE).read_text())
    assert meta["name"] == "s" and meta["identity"] == spec.identity()
    assert {"versions", "git_commit", "created_utc"} <= set(meta["provenance"])
    assert check_or_write_spec(d, parse_spec(RAW)) is True
    # The name is not part of the design: renaming a sweep still resumes it.
    assert check_or_write_spec(d, parse_spec({**RAW, "name": "renamed"})) is True
    assert [p.name for p in d.iterdir()] == [SPEC_FILE]  # no temp file left behind


def test_a_different_design_is_refused_naming_the_keys(tmp_path):
    """Another trial layer (here the env) is refused naming its keys; a race's new decisions
    (other Δτ candidates) are taken, the design before listed under ``designs``."""
    check_or_write_spec(tmp_path, parse_spec(RAW))
    before = (tmp_path / SPEC_FILE).read_text()
    with pytest.raises(ConfigError, match=r"different design \(differs in \['groups'\]\)"):
        check_or_write_spec(tmp_path, parse_spec({**RAW, "envs": ["toy-stochastic"]}))
    assert (tmp_path / SPEC_FILE).read_text() == before
    if parse_spec(RAW).race is not None:
        assert check_or_write_spec(tmp_path, parse_spec({**RAW, "aux_delays": [0, 2]})) is True
        meta = json.loads((tmp_path / SPEC_FILE).read_text())
        assert meta["identity"] == parse_spec({**RAW, "aux_delays": [0, 2]}).identity()
        assert [d["changed"] for d in meta["designs"]] == [["groups"]]


def test_a_directory_of_older_trial_values_is_refused_in_one_line(tmp_path):
    check_or_write_spec(tmp_path, parse_spec(RAW))
    meta = json.loads((tmp_path / SPEC_FILE).read_text())
    del meta["identity"]["trial_values"]  # as written before the version existed
    (tmp_path / SPEC_FILE).write_text(json.dumps(meta))
    with pytest.raises(ConfigError, match=r"trial values v1, this adrl's v2") as err:
        check_or_write_spec(tmp_path, parse_spec(RAW))
    assert "\n" not in str(err.value) and "new --out" in str(err.value)


def test_open_storage_is_the_sweeps_journal_and_persists(tmp_path):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(study_name="g", storage=open_storage(tmp_path))
    study.optimize(lambda t: 1.5 * t.suggest_int("aux_delay", 2, 2), n_trials=1)
    assert journal_path(tmp_path).is_file()
    again = optuna.load_study(study_name="g", storage=open_storage(tmp_path))
    assert [(t.params, t.value) for t in again.trials] == [({"aux_delay": 2}, 3.0)]


def test_ray_temp_dir_is_inside_a_short_sweep_dir():
    d = Path(tempfile.mkdtemp(prefix="s", dir="/tmp"))
    try:
        temp = ray_temp_dir(d)
        assert temp == d.resolve() / "ray" and temp.is_dir()
    finally:
        shutil.rmtree(d)


def test_a_long_sweep_dir_gets_a_short_temp_dir_linked_from_it(tmp_path):
    d = tmp_path / ("long-" * 10)
    d.mkdir()
    digest = hashlib.sha1(str(d.resolve()).encode()).hexdigest()[:10]
    try:
        temp = ray_temp_dir(d)
        assert temp == Path(f"/tmp/adrl-ray-{digest}") and temp.is_dir()
        assert len(str(temp)) <= 36  # Ray's socket names must still fit in 108 characters
        assert (d / "ray").is_symlink() and (d / "ray").resolve() == temp.resolve()
        assert ray_temp_dir(d) == temp  # stable: a resume finds the same sessions
    finally:
        shutil.rmtree(f"/tmp/adrl-ray-{digest}", ignore_errors=True)


def test_a_copied_directory_gets_its_own_temp_dir_not_the_originals(tmp_path):
    """A sweep directory copied (cp -a) from another path carries a ``ray`` link to the
    original's temp dir, which may not exist here: it is replaced, not followed."""
    long = tmp_path / ("long-" * 10)
    long.mkdir()
    os.symlink("/tmp/adrl-ray-0000000000-gone", long / "ray")
    digest = hashlib.sha1(str(long.resolve()).encode()).hexdigest()[:10]
    try:
        temp = ray_temp_dir(long)
        assert temp == Path(f"/tmp/adrl-ray-{digest}")
        assert (long / "ray").resolve() == temp.resolve()
    finally:
        shutil.rmtree(f"/tmp/adrl-ray-{digest}", ignore_errors=True)
    short = Path(tempfile.mkdtemp(prefix="r", dir="/tmp"))
    try:
        os.symlink("/tmp/adrl-ray-0000000000-gone", short / "ray")
        assert ray_temp_dir(short) == short.resolve() / "ray"
        assert (short / "ray").is_dir() and not (short / "ray").is_symlink()
    finally:
        shutil.rmtree(short, ignore_errors=True)


def _sleeper(env: dict[str, str]) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"],
                            env={**os.environ, **env})


def test_alive_sees_running_processes_only():
    assert _alive(str(os.getpid()))
    assert not _alive(None) and not _alive("") and not _alive("abc")
    child = _sleeper({})
    assert _alive(str(child.pid))
    child.kill()
    deadline = time.monotonic() + 5
    while _alive(str(child.pid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _alive(str(child.pid))  # killed, not yet waited for: a zombie is not alive
    child.wait()
    assert not _alive(str(child.pid))


def test_reap_stops_only_the_leftovers_of_a_dead_session(tmp_path):
    assert reap_stale_ray(tmp_path) == []  # no session recorded: nothing to do
    (tmp_path / "session_1").mkdir()
    (tmp_path / "session_1" / "gcs_server_port_node42").write_text("1234")
    dead = _sleeper({})
    dead.kill()
    dead.wait()  # a raylet pid that no longer exists
    orphan = _sleeper({"RAY_NODE_ID": "node42", "RAY_RAYLET_PID": str(dead.pid)})
    live_node = _sleeper({"RAY_NODE_ID": "node42", "RAY_RAYLET_PID": str(os.getpid())})
    other = _sleeper({"RAY_NODE_ID": "node7", "RAY_RAYLET_PID": str(dead.pid)})
    try:
        time.sleep(0.2)  # let the children exec so /proc shows their environment
        assert reap_stale_ray(tmp_path) == [orphan.pid]
        assert orphan.wait(timeout=5) != 0
        assert live_node.poll() is None and other.poll() is None
    finally:
        for p in (orphan, live_node, other):
            p.kill()
            p.wait()


# ---------------------------------------------------------------------------- env code
def _check(fingerprint: str, user: bool = True, code: str = "myrobot 1.0 sha256:1a2b"):
    from types import SimpleNamespace

    return SimpleNamespace(fingerprint=fingerprint, user=user, code=code)


def test_a_shipped_envs_sweep_keeps_its_identity_bit_for_bit(tmp_path):
    spec = parse_spec(RAW)
    check_or_write_spec(tmp_path, spec)  # the toy is checked as not the user's
    meta = json.loads((tmp_path / SPEC_FILE).read_text())
    assert meta["identity"] == spec.identity() and "env_code" not in meta["identity"]
    assert "env_code" not in meta["provenance"]
    # a shipped env's check (its code is pinned by the versions) adds nothing either
    other = tmp_path / "other"
    check_or_write_spec(other, spec, {"toy-tradeoff": _check("f" * 16, user=False)})
    assert json.loads((other / SPEC_FILE).read_text())["identity"] == spec.identity()


USER = {**RAW, "algo": "ad-dqn", "envs": ["myrobot:MyChain-v0"],
        "hparams": {"learning_starts": 100}}


def test_a_user_envs_fingerprint_is_in_the_identity_and_its_code_in_the_provenance(
        tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "path", list(sys.path))
    _importable_myrobot(tmp_path)
    spec = parse_spec(USER)
    checks = {"myrobot:MyChain-v0": _check("ab" * 8)}
    assert check_or_write_spec(tmp_path / "s", spec, checks) is False
    meta = json.loads((tmp_path / "s" / SPEC_FILE).read_text())
    assert meta["identity"] == {**spec.identity(),
                                "env_code": {"myrobot:MyChain-v0": "ab" * 8}}
    assert meta["provenance"]["env_code"] == {"myrobot:MyChain-v0": "myrobot 1.0 sha256:1a2b"}
    assert check_or_write_spec(tmp_path / "s", spec, checks) is True  # same code: a resume
    with pytest.raises(ConfigError) as info:
        check_or_write_spec(tmp_path / "s", spec, {"myrobot:MyChain-v0": _check("cd" * 8)})
    text = str(info.value)
    assert "\n" not in text and "the code of env 'myrobot:MyChain-v0' changed" in text
    assert f"fingerprint {'ab' * 8}, now {'cd' * 8}" in text
    assert "use a new --out directory, or restore the env's code" in text
    # another design as well: the usual refusal, naming every key that differs
    with pytest.raises(ConfigError, match=r"differs in \['env_code', 'hparams'\]"):
        check_or_write_spec(tmp_path / "s", parse_spec({**USER, "hparams": {
            "learning_starts": 50}}), {"myrobot:MyChain-v0": _check("cd" * 8)})


def _importable_myrobot(tmp_path: Path) -> None:
    """tests/userenvs/myrobot.py, importable from a copy (the spec's envs are checked)."""
    d = tmp_path / "code"
    d.mkdir()
    shutil.copy(Path(__file__).resolve().parents[2] / "userenvs" / "myrobot.py", d)
    sys.path.insert(0, str(d))


def test_by_default_the_user_envs_are_checked_for_the_identity(tmp_path, monkeypatch):
    monkeypatch.setattr(sys, "path", list(sys.path))
    _importable_myrobot(tmp_path)
    from adrl.envs import check_env

    spec = parse_spec({**USER, "env_kwargs": {"n": 6}})
    check_or_write_spec(tmp_path / "s", spec)
    meta = json.loads((tmp_path / "s" / SPEC_FILE).read_text())
    found = check_env("myrobot:MyChain-v0", {"n": 6})
    assert meta["identity"]["env_code"] == {"myrobot:MyChain-v0": found.fingerprint}
    assert meta["provenance"]["env_code"]["myrobot:MyChain-v0"] == found.code
