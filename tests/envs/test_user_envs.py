"""A user's own env (``module:EnvId``): made, checked before any compute, refused in one line.

The user modules live in ``tests/userenvs/`` (outside ``adrl/``), as a practitioner's would.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import adrl.envs.check as check_mod
import adrl.envs.make as make_mod
from adrl.config import TrialConfig
from adrl.envs import EPISODE_CAP, check_env, env_spaces, is_user_env, make_env
from adrl.errors import ConfigError
from adrl.results import group_key

USERENVS = Path(__file__).resolve().parents[1] / "userenvs"


@pytest.fixture(autouse=True)
def _user_modules(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(USERENVS))


def _clear_caches() -> None:
    check_mod._check.cache_clear()
    make_mod._env_spaces.cache_clear()


# ---------------------------------------------------------------------------- naming
def test_module_colon_id_is_made_and_its_spaces_read() -> None:
    env = make_env("myrobot:MyPoint-v0", delay=3, seed=0)
    obs, _ = env.reset(seed=1)
    assert obs.shape == (2 + 3 * 1,)
    sp = env_spaces("myrobot:MyChain-v0")
    assert (sp.state_dim, sp.action_dim, sp.discrete) == (5, 2, True)


def test_spaces_are_probed_with_the_envs_arguments() -> None:
    # MyChain's observation is Discrete(n): its one-hot width follows the constructor's n.
    assert env_spaces("myrobot:MyChain-v0", env_kwargs={"n": 7}).state_dim == 7
    assert env_spaces("myrobot:MyChain-v0").state_dim == 5  # a separate cache entry
    config = TrialConfig(algo="ad-dqn", env="myrobot:MyChain-v0", delay=2, aux_delay=0, seed=0,
                         total_steps=20000, env_kwargs={"n": 9})
    assert check_env(config.env, config.env_kwargs).spaces.state_dim == 9


def test_bare_id_that_a_local_module_registers_gets_the_module_colon_id_hint(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "mysim.py").write_text(
        'import gymnasium as gym\ngym.register("MySim-v3", entry_point="mysim:X")\n')
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"mysim\.py registers it: write --env mysim:MySim-v3"):
        env_spaces("MySim-v3")
    with pytest.raises(ConfigError, match=r"write module:Id \(e\.g\. mymodule:Other-v0\)"):
        env_spaces("Other-v0")


def test_module_errors_name_the_module_and_the_cure() -> None:
    with pytest.raises(ConfigError, match=r"cannot import module 'no_such_mod'.*PYTHONPATH=\."):
        env_spaces("no_such_mod:X-v0")
    with pytest.raises(ConfigError, match=r"registers no 'Nope-v0'; it registers "
                                          r"\['MyChain-v0', 'MyPoint-v0'\]"):
        env_spaces("myrobot:Nope-v0")


def test_group_keys_are_safe_directory_names_and_keep_old_keys() -> None:
    assert group_key("myrobot:MyPoint-v0", 3, 0.1, "ad-sac") == "myrobot_MyPoint-v0_d3_p0.1_ad-sac"
    assert group_key("ALE/Pong-v5", 4, 0.0, "ad-dqn") == "ALE_Pong-v5_d4_p0_ad-dqn"
    assert group_key("Acrobot-v1", 10, 0.1, "ad-dqn") == "Acrobot-v1_d10_p0.1_ad-dqn"


def test_user_envs_are_told_from_shipped_ones() -> None:
    env_spaces("myrobot:MyPoint-v0")  # registers MyPoint-v0 in this process
    assert is_user_env("myrobot:MyPoint-v0") and is_user_env("MyPoint-v0")
    assert not is_user_env("Pendulum-v1") and not is_user_env("toy-tradeoff")


# ---------------------------------------------------------------------------- refusals
@pytest.mark.parametrize(("env", "kwargs", "pattern"), [
    ("badenvs:Unseeded-v0", {}, r"not reproducible: two fresh instances reset with seed=12345 "
     r"and given the same actions part at step 1 observation .*self\.np_random"),
    ("badenvs:Sticky-v0", {}, r"not reproducible: a second reset\(seed=12345\) of the same "
     r"instance and its first run part at the reset observation .*set all of the episode"),
    ("badenvs:Endless-v0", {}, rf"no max_episode_steps and a random episode ran {EPISODE_CAP} "
     r"steps without ending.*max_episode_steps=N"),
    ("badenvs:InfiniteAction-v0", {}, r"non-finite bounds; declare finite low and high"),
    ("badenvs:DictObservation-v0", {}, r"observation space Dict.*FlattenObservation"),
    ("badenvs:MultiDiscreteAction-v0", {}, r"action space MultiDiscrete.*not supported"),
    ("badenvs:NeedsArgument-v0", {}, r"cannot be built without arguments \(TypeError: .*"
     r"'size'\); give them with --env-kwargs NAME=VALUE"),
    ("badenvs:NeedsArgument-v0", {"size": "x"}, r"env_kwargs \{'size': 'x'\} rejected by "
     r"its constructor \(ValueError"),
    ("myrobot:MyChain-v0", {"n": 1}, r"\(ValueError: n=1 must be >= 2\)"),
    ("badenvs:Crashing-v0", {}, r"raised RuntimeError while adrl checked it .*lost its conn"),
])
def test_bad_envs_are_refused_in_one_line_naming_env_and_cure(env: str, kwargs: dict,
                                                               pattern: str) -> None:
    with pytest.raises(ConfigError, match=pattern) as info:
        TrialConfig(algo="ad-sac", env=env, delay=2, aux_delay=0, seed=0, total_steps=5000,
                    env_kwargs=kwargs)
    message = str(info.value)
    assert "\n" not in message and f"env={env!r}" in message


def test_endless_env_is_accepted_once_given_a_time_limit() -> None:
    check = check_env("badenvs:Endless-v0", {"max_episode_steps": 40})
    assert check.spaces.state_dim == 1


def test_unseeded_env_is_caught_however_its_global_stream_was_seeded() -> None:
    np.random.seed(0)  # noqa: NPY002 (a run that seeded the global stream is still refused)
    with pytest.raises(ConfigError, match="not reproducible"):
        check_env("badenvs:Unseeded-v0")


# ---------------------------------------------------------------------------- Discrete start
def test_discrete_action_with_a_start_offset_is_run_zero_based() -> None:
    env = make_env("badenvs:OffsetChain-v0", delay=2, seed=3)
    assert env.action_space.n == 3 and int(env.action_space.start) == 0
    env.reset(seed=3)
    cell = env.unwrapped._cell  # type: ignore[attr-defined]
    x, *_ = env.step(0)  # the agent's 0 is the env's 1: one cell left
    assert env.unwrapped._cell == max(cell - 1, 0)  # type: ignore[attr-defined]
    # The newest action slot of the augmented state holds action 0's one-hot, not the last.
    assert x[-3:].tolist() == [1.0, 0.0, 0.0]
    env.step(2)  # the env's 3: one cell right
    assert env.unwrapped._cell == min(max(cell - 1, 0) + 1, 4)  # type: ignore[attr-defined]
    sp = env_spaces("badenvs:OffsetChain-v0")
    assert (sp.n_actions, sp.action_dim) == (3, 3)


def test_noise_on_an_offset_discrete_env_draws_valid_actions() -> None:
    env = make_env("badenvs:OffsetChain-v0", delay=1, noise_p=1.0, seed=0)
    for _ in range(60):  # OffsetChain raises on an action outside Discrete(3, start=1)
        env.step(0)


# ---------------------------------------------------------------------------- fingerprint
def _module_copy(tmp_path: Path, name: str, edit: tuple[str, str] | None = None) -> str:
    text = (USERENVS / "myrobot.py").read_text()
    if edit:
        assert edit[0] in text
        text = text.replace(*edit)
    text = text.replace('"MyPoint-v0"', f'"{name}Point-v0"').replace('"MyChain-v0"',
                                                                     f'"{name}Chain-v0"')
    (tmp_path / f"{name}.py").write_text(text)
    return f"{name}:{name}Point-v0"


def test_fingerprint_is_stable_and_follows_the_code_and_the_dynamics(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(tmp_path))
    a = check_env(_module_copy(tmp_path, "fpa"))
    _clear_caches()
    assert check_env("fpa:fpaPoint-v0").fingerprint == a.fingerprint  # recomputed: the same
    assert a.user and a.code.startswith("fpa 1.0 sha256:")
    # The same trajectory from other code (a comment changed): another code hash.
    b = check_env(_module_copy(tmp_path, "fpb", ("# every draw below", "# draws below")))
    assert b.code.split()[-1] != a.code.split()[-1] and b.fingerprint != a.fingerprint
    # The same code, another trajectory (the constructor's noise): another fingerprint.
    c = check_env("fpa:fpaPoint-v0", {"noise": 0.05})
    assert c.code == a.code and c.fingerprint != a.fingerprint


def test_fingerprint_of_a_shipped_env_names_the_installed_gymnasium() -> None:
    import gymnasium

    assert check_env("Pendulum-v1").code == f"gymnasium {gymnasium.__version__}"
    assert not check_env("Pendulum-v1").user


def test_checker_warnings_are_collected_once() -> None:
    warnings = check_env("badenvs:WrongDtype-v0").warnings
    assert any("reset()" in w and "float64" in w for w in warnings)
    assert len(warnings) == len(set(warnings)) and not any("\x1b" in w for w in warnings)
    assert check_env("myrobot:MyPoint-v0").warnings == ()


def test_checker_free_trial_env_gives_the_checked_trajectory() -> None:
    # Trials build without gymnasium's checker (its warnings are shown once, by check_env):
    # the trajectory must be the same as with it.
    from adrl.envs import base_env

    runs = []
    for checker in (True, False):
        env = base_env("Pendulum-v1", checker=checker)
        obs = [env.reset(seed=4)[0]] + [env.step(np.array([0.5], np.float32))[0]
                                        for _ in range(5)]
        runs.append(np.concatenate(obs))
    assert runs[0].tobytes() == runs[1].tobytes()


# ---------------------------------------------------------------------------- evaluation cap
def test_evaluation_episodes_are_cut_at_the_cap(monkeypatch: pytest.MonkeyPatch) -> None:
    import adrl.trial.loop as trial_mod  # Trial._episodes reads EPISODE_CAP there
    from adrl.trial import Trial

    config = TrialConfig(algo="random", env="myrobot:MyPoint-v0", delay=0, seed=0,
                         total_steps=20, eval_interval=20, eval_episodes=2)
    trial = Trial(config)
    trial._episodes(trial.eval_envs)
    assert trial.eval_acts == 2 * 50  # MyPoint's TimeLimit
    monkeypatch.setattr(trial_mod, "EPISODE_CAP", 7)
    returns = trial._episodes(trial.eval_envs)
    assert trial.eval_acts == 2 * 7 and returns.shape == (1, 2)


# ---------------------------------------------------------------------------- the CLI
def _adrl(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": ".", "OMP_NUM_THREADS": "1"}
    # The console script, as a user runs it (``python -m`` would put the cwd on sys.path).
    adrl = str(Path(sys.executable).with_name("adrl"))
    return subprocess.run([adrl, *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.mark.smoke
def test_adrl_train_on_a_user_module_from_an_empty_directory(tmp_path: Path) -> None:
    shutil.copy(USERENVS / "myrobot.py", tmp_path)
    out = _adrl(["train", "--algo", "ad-dqn", "--env", "myrobot:MyChain-v0", "--delay", "2",
                 "--aux-delay", "1", "--steps", "1200", "--eval-interval", "600",
                 "--eval-episodes", "2", "--set", "learning_starts=200", "--quiet",
                 "--env-kwargs", "n=4", "--out", "run"], tmp_path)
    assert out.returncode == 0, out.stderr
    assert "final eval return" in out.stdout and (tmp_path / "run" / "evals.csv").is_file()


@pytest.mark.parametrize(("env", "needle"), [
    ("badenvs:Unseeded-v0", "not reproducible"),
    ("badenvs:InfiniteAction-v0", "non-finite bounds"),
    ("badenvs:NeedsArgument-v0", "cannot be built without arguments"),
    ("MyPoint-v0", "myrobot.py registers it: write --env myrobot:MyPoint-v0"),
])
def test_adrl_train_refuses_a_bad_env_in_one_line_exit_2(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str],
        env: str, needle: str) -> None:
    # In process (the console script's main): one subprocess above shows the CLI's own path.
    from adrl.cli import main

    for name in ("myrobot.py", "badenvs.py"):
        shutil.copy(USERENVS / name, tmp_path)
    monkeypatch.chdir(tmp_path)
    if env == "MyPoint-v0":  # a fresh process has not imported myrobot: nor may this one
        monkeypatch.delitem(sys.modules, "myrobot", raising=False)
        monkeypatch.setattr(make_mod.gym, "registry", {
            k: v for k, v in make_mod.gym.registry.items() if k != "MyPoint-v0"})
        _clear_caches()
    code = main(["train", "--algo", "ad-sac", "--env", env, "--delay", "2", "--steps", "100",
                 "--out", "run"])
    _clear_caches()
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and needle in lines[0], lines
    assert not (tmp_path / "run").exists()  # refused before any compute
