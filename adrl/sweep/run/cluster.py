"""The user's code on every worker: ``py_modules`` → Ray's runtime env, and the pre-flight.

    spec.py_modules (.py files, package dirs, wheels; absolute)
      → the driver: their directories first on ``sys.path``
        (:func:`adrl.sweep.spec.driver_sys_path`, as the spec is parsed)
      → every worker, local Ray or a cluster (by address or ``ray://``): Ray's runtime env
        ``{"py_modules": [...]}`` given to ``ray.init`` (:func:`runtime_env`)
    pre-flight, before any training (:func:`preflight`): one task per alive node
      (NodeAffinitySchedulingStrategy, soft=False) runs :func:`node_report`: for every env of
      the sweep :func:`adrl.envs.check_env` there → spaces, fingerprint, code, and the
      versions of adrl and gymnasium
      → :func:`compare` with the driver's report: the first difference, or an error, is one
        line naming the node (its IP) and the cure → :class:`SweepPreflightError`

An import or setup error inside a trial (its env cannot be built on its worker) stops the
sweep the same way (:func:`setup_line`, :class:`SetupErrorWatch`): it is the cluster's
problem, not the candidate's, so it is never recorded as a candidate's failure.

Nothing here trains; the comparison is a pure function of the reports (no Ray).
"""

from __future__ import annotations

import contextlib
import dataclasses
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["NodeReport", "SetupErrorWatch", "SweepPreflightError", "compare",
           "driver_report", "env_checks", "is_setup_error", "node_report",
           "preflight", "runtime_env", "setup_errors", "setup_line"]

# How long the pre-flight waits for its tasks (a runtime env is set up on each node first).
PREFLIGHT_TIMEOUT_S = 600.0


class SweepPreflightError(RuntimeError):
    """A node, or a trial's worker, cannot build the sweep's envs as the driver does.

    The message is one line naming the node (its IP), what differs and the cure. Nothing is
    recorded as failed: fix the cluster and re-run the same command.
    """


@dataclass(frozen=True)
class NodeReport:
    """What one node (or the driver) found for the sweep's envs.

    Attributes:
        node: the node's IP (``"driver"`` for the driver's own report).
        versions: ``{"adrl": …, "gymnasium": …}`` as installed there.
        envs: per env name, ``{"spaces": {...}, "fingerprint": …, "code": …, "user": bool}``
            or ``{"error": "<one line>"}``.
        error: the task itself could not run there (adrl not importable, the runtime env
            could not be set up, the node died), one line; else None.
    """

    node: str
    versions: Mapping[str, str] = field(default_factory=dict)
    envs: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    error: str | None = None


# ---------------------------------------------------------------------------- py_modules
def runtime_env(py_modules: Sequence[str]) -> dict[str, Any] | None:
    """Ray's runtime env shipping ``py_modules`` to every worker (None: nothing to ship).

    Ray (≥ 2.x) takes a ``.py`` file, a package directory or a ``.whl`` as a ``py_modules``
    entry, uploads it from the driver (or a ``ray://`` client) and puts it on each worker's
    import path.
    """
    return {"py_modules": [str(Path(p)) for p in py_modules]} if py_modules else None


def module_of(env: str) -> str | None:
    """The module a ``module:EnvId`` name imports (None for a plain id)."""
    module, sep, _ = env.rpartition(":")
    return module if sep else None


def cure(env: str, py_modules: Sequence[str], user: bool = True) -> str:
    """How to make ``env`` importable on every node."""
    module = module_of(env)
    if not user:
        return ("install the same packages on every node as on the driver (e.g. "
                "gymnasium[mujoco] for MuJoCo envs)")
    if py_modules:
        shipped = ", ".join(Path(p).name for p in py_modules)
        return (f"py_modules ships [{shipped}]: make sure it holds the module of {env!r}, or "
                "install it on every node")
    name = f"./{module.split('.')[0]}.py" if module else "./mymodule.py"
    return (f"ship it with py_modules: [{name}] (or --py-modules {name}) or install it on "
            "every node")


# ---------------------------------------------------------------------------- reports
def env_checks(spec: Any) -> dict[str, Any]:
    """The driver's :class:`adrl.envs.EnvCheck` of every env of the spec, by name.

    Raises:
        ConfigError: an env fails its checks (one line naming it and the cure).
    """
    from adrl.envs import check_env

    return {env: check_env(env, dict(spec.env_kwargs))
            for env in dict.fromkeys(g.env for g in spec.groups)}


def versions() -> dict[str, str]:
    """The versions of adrl and gymnasium in this process."""
    import gymnasium

    import adrl

    return {"adrl": str(adrl.__version__), "gymnasium": str(gymnasium.__version__)}


def _spaces(spaces: Any) -> dict[str, Any]:
    """An :class:`adrl.spaces.EnvSpaces` as plain, comparable values."""
    out = spaces._asdict()
    out["action_low"] = [float(v) for v in out["action_low"]]
    out["action_high"] = [float(v) for v in out["action_high"]]
    return out


def _entry(check: Any) -> dict[str, Any]:
    return {"spaces": _spaces(check.spaces), "fingerprint": check.fingerprint,
            "code": check.code, "user": bool(check.user)}


def driver_report(checks: Mapping[str, Any]) -> NodeReport:
    """The driver's report, from its :func:`env_checks`."""
    return NodeReport("driver", versions(), {env: _entry(c) for env, c in checks.items()})


def node_report(envs: Sequence[str], env_kwargs: Mapping[str, Any]) -> NodeReport:
    """Run on a node: :func:`adrl.envs.check_env` of each env there (the pre-flight task)."""
    from ray.util import get_node_ip_address

    from adrl.envs import check_env

    out: dict[str, Mapping[str, Any]] = {}
    for env in envs:
        try:
            out[env] = _entry(check_env(env, dict(env_kwargs)))
        except Exception as err:
            out[env] = {"error": _first_line(err)}
    return NodeReport(get_node_ip_address(), versions(), out)


def _first_line(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    what = text[0] if text else ""
    name = type(err).__name__
    return what if name == "ConfigError" else f"{name}: {what}".rstrip(": ")


# ---------------------------------------------------------------------------- comparison
def compare(driver: NodeReport, nodes: Sequence[NodeReport],
            py_modules: Sequence[str] = ()) -> str | None:
    """The first way a node differs from the driver, as one line naming it and the cure;
    None when every node builds every env as the driver does."""
    for node in nodes:
        where = f"node {node.node}"
        if node.error is not None:
            return (f"pre-flight: {where} cannot run adrl's check ({node.error}); install "
                    f"adrl {driver.versions.get('adrl', '')} on every node, or fix its runtime "
                    "env (py_modules)")
        for pkg, ours in driver.versions.items():
            theirs = node.versions.get(pkg)
            if theirs != ours:
                return (f"pre-flight: {where} runs {pkg} {theirs or '(none)'}, the driver "
                        f"{ours}: install {pkg}=={ours} on every node")
        for env, mine in driver.envs.items():
            got = node.envs.get(env, {"error": "not checked"})
            user = bool(mine.get("user", True))
            if "error" in got:
                return (f"pre-flight: {where} cannot build env {env!r} ({got['error']}); "
                        f"{cure(env, py_modules, user)}")
            if got.get("code") != mine.get("code"):
                return (f"pre-flight: {where} has other code for env {env!r} "
                        f"({got.get('code')}; the driver: {mine.get('code')}); ship the "
                        f"driver's with py_modules or install the same version on every node")
            if got.get("spaces") != mine.get("spaces"):
                return (f"pre-flight: {where} builds env {env!r} with other spaces "
                        f"({_short(got.get('spaces'))}; the driver: "
                        f"{_short(mine.get('spaces'))}); install the same version of it on "
                        "every node")
            if got.get("fingerprint") != mine.get("fingerprint"):
                return (f"pre-flight: {where} steps env {env!r} differently from the driver "
                        f"(fingerprint {got.get('fingerprint')}; the driver: "
                        f"{mine.get('fingerprint')}): install the same versions of its "
                        "dependencies (numpy, its simulator) on every node")
    return None


def _short(spaces: Any) -> str:
    if not isinstance(spaces, Mapping):
        return str(spaces)
    kind = f"Discrete({spaces.get('n_actions')})" if spaces.get("discrete") else (
        f"Box({spaces.get('action_dim')})")
    return f"state_dim={spaces.get('state_dim')}, actions {kind}"


# ---------------------------------------------------------------------------- on Ray
def preflight(spec: Any, checks: Mapping[str, Any],
              timeout_s: float = PREFLIGHT_TIMEOUT_S) -> list[NodeReport]:
    """Check every alive node that can run a trial against the driver (Ray is initialised).

    Returns:
        The nodes' reports.

    Raises:
        SweepPreflightError: a node differs, or cannot run the check (one line).
    """
    import ray
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    envs = list(checks)
    task = ray.remote(num_cpus=0, max_retries=0)(node_report)
    need = {k.upper(): v for k, v in dict(spec.resources).items()}
    nodes = [n for n in ray.nodes() if n.get("Alive") and all(
        (n.get("Resources") or {}).get(k, 0.0) >= v for k, v in need.items())]
    # (a node no trial can be placed on, e.g. a head with num-cpus=0, is not checked)
    ips = [str(n.get("NodeManagerAddress") or "?") for n in nodes]
    refs: list[tuple[str, Any]] = []
    for node, ip in zip(nodes, ips, strict=True):
        # nodes sharing an IP (several on one machine) are told apart by their id
        label = ip if ips.count(ip) == 1 else f"{ip} (id {str(node['NodeID'])[:8]})"
        strategy = NodeAffinitySchedulingStrategy(node_id=node["NodeID"], soft=False)
        refs.append((label, task.options(scheduling_strategy=strategy).remote(
            envs, dict(spec.env_kwargs))))
    if not refs:  # no node fits a trial yet (an autoscaler adds them): Tune waits for one
        return []
    ready, _ = ray.wait([r for _, r in refs], num_returns=len(refs), timeout=timeout_s)
    done = {id(r) for r in ready}
    reports: list[NodeReport] = []
    for ip, ref in refs:
        if id(ref) not in done:
            reports.append(NodeReport(ip, error=f"no answer within {timeout_s:.0f} s"))
            continue
        try:
            report = ray.get(ref)
            reports.append(dataclasses.replace(report, node=ip))
        except Exception as err:  # the task could not run: adrl, the runtime env, the node
            reports.append(NodeReport(ip, error=_first_line(getattr(err, "cause", None) or err)))
    line = compare(driver_report(checks), reports, spec.py_modules)
    if line is not None:
        raise SweepPreflightError(line)
    return reports


# ---------------------------------------------------------------------------- in a trial
_SETUP_NAMES = re.compile(r"\b(ModuleNotFoundError|ImportError|SweepPreflightError|ConfigError|"
                          r"EnvUnavailableError|RuntimeEnvSetupError)\b")


def setup_line(err: BaseException, env: str, py_modules: Sequence[str], where: str) -> str:
    """The one line a trial stops the sweep with when its env cannot be built on its worker."""
    user = module_of(env) is not None
    return (f"{where}: cannot build env {env!r} on this worker ({_first_line(err)}); "
            f"{cure(env, py_modules, user)}")


def _chain(err: BaseException | None) -> list[BaseException]:
    seen: list[BaseException] = []
    stack = [err]
    while stack:
        e = stack.pop()
        if e is None or any(e is s for s in seen):
            continue
        seen.append(e)
        # Not __context__: an error raised while another was handled is not caused by it.
        stack.extend([getattr(e, "cause", None), e.__cause__])
    return seen


def is_setup_error(err: BaseException | str | None) -> str | None:
    """The one line of a setup error behind a trial's error (as Tune hands it: a Ray task
    error wrapping the worker's, or only its text), or None for a candidate's own failure.

    A setup error: the env cannot be built on the worker (:class:`SweepPreflightError` raised
    by the trainable, an ImportError, a ConfigError, or Ray's RuntimeEnvSetupError).
    """
    from adrl.errors import ConfigError

    if err is None:
        return None
    if isinstance(err, str):
        m = _SETUP_NAMES.search(err)
        if m is None:
            return None
        rest = err[m.start():].splitlines()[0]
        return rest.split(": ", 1)[1] if rest.startswith("SweepPreflightError: ") else (
            f"a worker cannot set up its trial ({rest}); ship the user's code with py_modules "
            "or install it on every node")
    for e in _chain(err):
        if isinstance(e, SweepPreflightError):
            return str(e).strip().splitlines()[0] if type(e) is SweepPreflightError else (
                _cause_text(e))
    for e in _chain(err):
        if isinstance(e, (ImportError, ConfigError)) or "RuntimeEnvSetupError" in type(
                e).__name__:
            return (f"a worker cannot set up its trial ({_first_line(_innermost(e))}); ship "
                    "the user's code with py_modules or install it on every node")
    return None


def _cause_text(e: BaseException) -> str:
    """The original message of a Ray task error that is also a SweepPreflightError."""
    cause = getattr(e, "cause", None)
    if isinstance(cause, SweepPreflightError):
        return str(cause).strip().splitlines()[0]
    m = re.search(r"SweepPreflightError: (.*)", str(e))
    return m.group(1).strip() if m else str(e).strip().splitlines()[-1]


def _innermost(e: BaseException) -> BaseException:
    cause = getattr(e, "cause", None)
    return cause if isinstance(cause, BaseException) else e


@contextlib.contextmanager
def setup_errors(env: str, py_modules: Sequence[str]) -> Iterator[None]:
    """Inside a trainable: an ImportError or ConfigError while its trial is built (the env
    cannot be made on this worker) becomes a :class:`SweepPreflightError` naming the node."""
    from adrl.errors import ConfigError

    try:
        yield
    except (ImportError, ConfigError) as err:
        try:
            from ray.util import get_node_ip_address

            where = f"node {get_node_ip_address()}"
        except Exception:
            where = "a worker"
        raise SweepPreflightError(setup_line(err, env, py_modules, where)) from None


# The setup errors seen by this process's Tune runs, by key (the sweep directory).
_SEEN: dict[str, str] = {}


def seen_setup_error(key: str) -> str | None:
    """The setup error a :class:`SetupErrorWatch` of ``key`` saw, if any."""
    return _SEEN.get(key)


def clear_setup_error(key: str) -> None:
    _SEEN.pop(key, None)


def _trial_error(trial: Any) -> BaseException | str | None:
    """A Tune trial's latest error, as soon as Tune has written it: its local error files
    (Tune's ``get_pickled_error`` reads the storage copy, synced later), else the copy."""
    import cloudpickle

    for read in (lambda: _load(trial.pickled_error_file, cloudpickle.loads),
                 lambda: _load(trial.error_file, bytes.decode),
                 trial.get_pickled_error, trial.get_error):
        try:
            err = read()
        except Exception:  # unreadable: the next source
            continue
        if err:
            return err
    return None


def _load(path: str | None, decode: Any) -> Any:
    return decode(Path(path).read_bytes()) if path and Path(path).is_file() else None


def _watch_classes() -> tuple[type, type]:
    from ray.tune import Callback
    from ray.tune.stopper import Stopper

    class _Watch(Callback):
        """Tune callback: a trial's error that is a setup error stops the experiment at
        once (no retries spent on it), through the paired stopper."""

        def __init__(self, key: str):
            self.key = key

        def _look(self, trial: Any) -> None:
            if self.key in _SEEN:
                return
            line = is_setup_error(_trial_error(trial))
            if line is not None:
                _SEEN[self.key] = line

        def on_trial_recover(self, iteration: int, trials: list, trial: Any,
                             **info: Any) -> None:
            self._look(trial)

        def on_trial_error(self, iteration: int, trials: list, trial: Any,
                           **info: Any) -> None:
            self._look(trial)

    class _Stop(Stopper):
        def __init__(self, key: str):
            self.key = key

        def __call__(self, trial_id: str, result: dict[str, Any]) -> bool:
            return False

        def stop_all(self) -> bool:
            return self.key in _SEEN

    return _Watch, _Stop


def SetupErrorWatch(key: str, *, stop: bool = True) -> tuple[Any, Any]:
    """A Tune callback that notes a trial's setup error under ``key`` (see
    :func:`seen_setup_error`), and the stopper that then ends the experiment (None when
    ``stop`` is False)."""
    watch, stopper = _watch_classes()
    return watch(key), (stopper(key) if stop else None)
